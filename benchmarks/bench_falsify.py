"""Benchmark of ``rampc falsify`` (issue 23 item 5): falsification throughput, candidates per
minute, on ``--workers`` cores (2 by default), in one run.

For each scenario: the wall of :func:`rampc_cli.falsify.run_falsify` (CMA-ES, warm local
workers, every candidate recorded to MCAP and scored from it) over ``--budget`` candidates,
against the yardstick of the same candidates' own closed loops (build + loop into a
NullSink, nothing recorded, in this process, one at a time) divided by the workers. The
ratio is the search's overhead (recording, reading back, scoring, CMA-ES, idle workers at a
generation's end); the throughput is what a user gets. Timings on a shared machine are
noisy: compare the ratios of one run, and note the load (``uptime``) printed at the start
and end.

    python benchmarks/bench_falsify.py [--budget 24] [--workers 2] [--scenarios poly2_eampc,aircraft_tube]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.falsify import run_falsify  # noqa: E402
from rampc_cli.record.sink import NullSink  # noqa: E402
from rampc_cli.runner import StopFlag, build, closed_loop  # noqa: E402
from rampc_cli.scenario import load_scenario  # noqa: E402


def own_time(path: str, sets: list[str]) -> float:
    """One candidate's build + closed loop in this process, nothing recorded."""
    scn = load_scenario(path, sets)
    t0 = time.perf_counter()
    closed_loop(scn, build(scn), NullSink(), StopFlag())
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=int, default=24)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scenarios", default="poly2_eampc,aircraft_tube")
    args = ap.parse_args()
    print("load at start:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    for name in args.scenarios.split(","):
        path = str(ROOT / "scenarios" / f"{name}.yaml")
        with tempfile.TemporaryDirectory() as tmp:
            res = run_falsify(path, budget=args.budget, workers=args.workers, out=tmp, seed=0)
            n = len(res.candidates)
            own = [own_time(path, c["sets"]) for c in res.candidates
                   if c["score"]["status"] == "completed"]
            floor = sum(own) / args.workers * n / max(len(own), 1)
            out = {"scenario": name, "candidates": n, "wall_s": round(res.wall_time, 2),
                   "candidates_per_minute": round(60.0 * n / res.wall_time, 1),
                   "own_median_s": round(sorted(own)[len(own) // 2], 3) if own else None,
                   "overhead_ratio": round(res.wall_time / floor, 2) if floor else None,
                   "broken": res.broken}
            print(json.dumps(out))
    print("load at end:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())


if __name__ == "__main__":
    main()
