"""Benchmark: start-up of the ``rampc`` command (issue 13, item 4).

Each measurement is a fresh process (``python -m rampc_cli …``), median of ``--repeats``:

- ``rampc --help`` wall time (target ≤ 0.3 s);
- ``rampc validate scenarios/aircraft_nmpc.yaml`` wall time;
- ``rampc run scenarios/aircraft_nmpc.yaml --rerun off`` process start → first controller
  update (``startup_s`` in the run's manifest; target ≤ 0.8 s);
- the same run measured from outside, with one definition for every checkout: wall time
  from just before the parent spawns the process to the first controller update (the child
  records ``time.time()`` when the runner asks its age at the first update). It includes
  fork/exec, so it is an upper bound of process start → first update. ``startup_s`` of a
  checkout whose runner asks psutil (before this change) is too long by the fraction of a
  second ``/proc/stat`` drops from the boot time; the outside number is free of that.

The QP matrices are cached on disk (``rampc_cli.solvers.qp``): the first run of a checkout
fills the cache, so the median of ≥ 3 repeats is the warm start a user sees from the second
run on. ``--cold`` points ``RAMPC_CACHE_DIR`` at an empty directory for every run.

``--before DIR`` measures another checkout (e.g. the main branch) the same way,
interleaved with this one, so the before/after ratio comes from one run.

    python benchmarks/bench_startup.py [--repeats 5] [--before /path/to/other/checkout]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


# run the CLI; at the first update (the runner's process_age() call) record the wall clock
FIRST_UPDATE_PROBE = """
import os, sys, time
import rampc_cli.runner.run as runner  # the module whose execute() calls process_age
age = runner.process_age
def probe():
    with open(os.environ["RAMPC_BENCH_FIRST_UPDATE"], "w") as fh:
        fh.write(repr(time.time()))
    return age()
runner.process_age = probe
sys.argv = ["rampc", *sys.argv[1:]]
from rampc_cli.cli import main
main()
"""


def rampc(root: Path, *args: str, probe: Path | None = None, env: dict | None = None) -> tuple[float, str]:
    env = {**os.environ, **(env or {}), "PYTHONPATH": str(root)}
    cmd = [sys.executable, "-m", "rampc_cli", *args]
    if probe is not None:
        env["RAMPC_BENCH_FIRST_UPDATE"] = str(probe)
        cmd = [sys.executable, "-c", FIRST_UPDATE_PROBE, *args]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"rampc {' '.join(args)} failed in {root}:\n{out.stderr}")
    return wall, out.stdout


def measure(root: Path, tmp: Path, cold: bool) -> dict:
    helpt, _ = rampc(root, "--help")
    valt, _ = rampc(root, "validate", "scenarios/aircraft_nmpc.yaml")
    def env():  # cold: an empty cache for each run
        return {"RAMPC_CACHE_DIR": tempfile.mkdtemp(dir=tmp.parent)} if cold else None

    run = ("run", "scenarios/aircraft_nmpc.yaml", "--rerun", "off", "-q", "--out", str(tmp))
    _, out = rampc(root, *run, env=env())
    manifest = json.loads((Path(out.strip().splitlines()[-1]) / "manifest.json").read_text())
    stamp = tmp.parent / f"{tmp.name}.first"
    cache = env()
    t_spawn = time.time()
    rampc(root, *run, probe=stamp, env=cache)
    outside = float(stamp.read_text()) - t_spawn
    return {"help": helpt, "validate": valt, "first_update": manifest["startup_s"], "outside": outside}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--before", type=Path, help="another checkout to measure alongside")
    ap.add_argument("--cold", action="store_true", help="an empty cache for every run")
    args = ap.parse_args()
    roots = {"this": ROOT} | ({"before": args.before.resolve()} if args.before else {})
    rows = {k: [] for k in roots}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for name, root in roots.items():
                rows[name].append(measure(root, Path(tmp) / f"{name}{r}", args.cold))
    med = {name: {k: float(np.median([row[k] for row in rs])) for k in rs[0]} for name, rs in rows.items()}
    print(f"start-up, median of {args.repeats} fresh processes each, {os.cpu_count()} cores"
          f"{', cold cache' if args.cold else ''}")
    for name, m in med.items():
        print(f"  {name:6s} ({roots[name]}): --help {m['help']:.3f} s (target ≤ 0.3), validate "
              f"{m['validate']:.3f} s, run → first update: startup_s {m['first_update']:.3f} s "
              f"(target ≤ 0.8), from outside (spawn → first update) {m['outside']:.3f} s")
    if "before" in med:
        b, a = med["before"], med["this"]
        print("  after/before: " + ", ".join(f"{k} ×{a[k] / b[k]:.2f}" for k in a))


if __name__ == "__main__":
    main()
