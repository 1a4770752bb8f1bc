"""Benchmark: reading a long run back (issue 13, item 3).

Runs ``scenarios/aircraft_nmpc.yaml`` for ``--duration`` s (default 500) through the real
runner (logger process, MCAP, no Rerun) and reports:

- **status latency**: from the closed loop's end to ``execute`` returning — the logger
  finishing the file, the read-back, ``compute_metrics``, the JSON files; ``rampc run``
  prints its ``status:`` line right after (target ≤ 0.5 s);
- **read time** of that ``log.mcap``: :func:`read_mcap` (bulk, lazy per topic) against
  :func:`read_mcap_reference` (the ``mcap`` library + ``json``, record by record, which is
  what ``read_mcap`` was before), interleaved, ``--repeats`` each (target ≤ 1 s);
- **read + metrics** both ways, and that the metrics are identical.

    python benchmarks/bench_readback.py [--duration 500] [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.analysis.metrics import compute_metrics  # noqa: E402
from rampc_cli.record.mcap_read import read_mcap, read_mcap_reference  # noqa: E402
from rampc_cli.runner import run as runner  # noqa: E402 - the module whose execute() calls closed_loop
from rampc_cli.scenario import Scenario  # noqa: E402

SCENARIO = ROOT / "scenarios" / "aircraft_nmpc.yaml"


def timed_run(duration: float, out: Path) -> tuple[Path, float]:
    scn = Scenario.model_validate({**yaml.safe_load(SCENARIO.read_text()), "duration": duration})
    ended = {}
    loop = runner.closed_loop

    def closed_loop(*args, **kwargs):
        steps = loop(*args, **kwargs)
        ended["t"] = time.perf_counter()
        return steps

    runner.closed_loop = closed_loop
    try:
        res = runner.execute(scn, out, rerun="off")
    finally:
        runner.closed_loop = loop
    return res.run_dir.mcap, time.perf_counter() - ended["t"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=500.0)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        latencies = []
        for r in range(max(1, args.repeats // 2)):
            mcap, lat = timed_run(args.duration, Path(tmp) / f"run{r}")
            latencies.append(lat)
        size = mcap.stat().st_size
        t_new, t_ref, tm_new, tm_ref = [], [], [], []
        for _ in range(args.repeats):
            for reader, tr, tm in ((read_mcap, t_new, tm_new), (read_mcap_reference, t_ref, tm_ref)):
                t0 = time.perf_counter()
                log = reader(mcap)
                t1 = time.perf_counter()
                metrics = compute_metrics(log)
                t2 = time.perf_counter()
                tr.append(t1 - t0)
                tm.append(t2 - t0)
                if reader is read_mcap:
                    m_new = metrics
                else:
                    m_ref = metrics
        n_msgs = sum(len(v) for v in read_mcap_reference(mcap).times.values())
    med = {k: float(np.median(v)) for k, v in
           (("new", t_new), ("ref", t_ref), ("mnew", tm_new), ("mref", tm_ref))}
    print(f"aircraft_nmpc, {args.duration:g} s simulated: log.mcap {size / 1e6:.1f} MB, {n_msgs} messages; "
          f"{os.cpu_count()} cores")
    print(f"status latency (loop end → execute returns): median {np.median(latencies):.3f} s "
          f"over {len(latencies)} runs (target ≤ 0.5 s)")
    print(f"read_mcap            median {med['new']:.3f} s   (target ≤ 1 s)")
    print(f"read_mcap_reference  median {med['ref']:.3f} s   → ×{med['ref'] / med['new']:.1f} faster")
    print(f"read + metrics       median {med['mnew']:.3f} s   vs {med['mref']:.3f} s with the reference reader")
    print(f"metrics identical: {m_new == m_ref}")


if __name__ == "__main__":
    main()
