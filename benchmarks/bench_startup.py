"""Benchmark: start-up of the ``rampc`` command (issue 13, item 4).

Each measurement is a fresh process (``python -m rampc_cli …``), median of ``--repeats``:

- ``rampc --help`` wall time (target ≤ 0.3 s);
- ``rampc validate scenarios/aircraft_nmpc.yaml`` wall time;
- ``rampc run scenarios/aircraft_nmpc.yaml --rerun off`` process start → first controller
  update (``startup_s`` in the run's manifest; target ≤ 0.8 s).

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


def rampc(root: Path, *args: str) -> tuple[float, str]:
    env = {**os.environ, "PYTHONPATH": str(root)}
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "rampc_cli", *args], cwd=root, env=env,
                         capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"rampc {' '.join(args)} failed in {root}:\n{out.stderr}")
    return wall, out.stdout


def measure(root: Path, tmp: Path) -> dict:
    helpt, _ = rampc(root, "--help")
    valt, _ = rampc(root, "validate", "scenarios/aircraft_nmpc.yaml")
    _, out = rampc(root, "run", "scenarios/aircraft_nmpc.yaml", "--rerun", "off", "-q", "--out", str(tmp))
    manifest = json.loads((Path(out.strip().splitlines()[-1]) / "manifest.json").read_text())
    return {"help": helpt, "validate": valt, "first_update": manifest["startup_s"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--before", type=Path, help="another checkout to measure alongside")
    args = ap.parse_args()
    roots = {"this": ROOT} | ({"before": args.before.resolve()} if args.before else {})
    rows = {k: [] for k in roots}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for name, root in roots.items():
                rows[name].append(measure(root, Path(tmp) / f"{name}{r}"))
    med = {name: {k: float(np.median([row[k] for row in rs])) for k in rs[0]} for name, rs in rows.items()}
    print(f"start-up, median of {args.repeats} fresh processes each, {os.cpu_count()} cores")
    for name, m in med.items():
        print(f"  {name:6s} ({roots[name]}): --help {m['help']:.3f} s (target ≤ 0.3), validate "
              f"{m['validate']:.3f} s, run → first update {m['first_update']:.3f} s (target ≤ 0.8)")
    if "before" in med:
        b, a = med["before"], med["this"]
        print("  after/before: " + ", ".join(f"{k} ×{a[k] / b[k]:.2f}" for k in a))


if __name__ == "__main__":
    main()
