"""Benchmark of sweeps (issues 7 and 26) on this machine, in one run.

- **overhead ratio**: the wall of ``run_sweep`` (warm local workers) over 64 points of 10 s
  aircraft_nmpc (+ noise), against the sum of the points' own closed-loop times (build +
  loop into a NullSink, nothing recorded, in this process) divided by the workers (target
  ≤ 1.5×; 2.7× before the warm workers), for ``--log full`` and ``--log summary``; the own
  times are measured ``--workers`` at a time (as the sweep runs them, so both meet the same
  contention on a shared machine) before and after the sweeps, and their mean is the
  yardstick;
- **Monte Carlo**: the wall of a ``--mc``-point sweep (1 000 by default) of the same
  scenario with ``--log summary`` (target ≤ 60 s on 2 cores, the floor being the points'
  own time / 2 ≈ 40 s); ``--mc 0`` skips it;
- ``--dask``: the same 64 points on a Dask LocalCluster (warm worker per Dask worker).

Per-point medians are printed too. Timings on a shared machine are noisy: compare the
ratios of one run, and note the load (``uptime``) printed at the start and end.

    python benchmarks/bench_sweep.py [--points 64] [--duration 10] [--workers 2] [--mc 1000] [--dask]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.record.sink import NullSink  # noqa: E402
from rampc_cli.runner import StopFlag, build, closed_loop  # noqa: E402
from rampc_cli.scenario import load_scenario  # noqa: E402
from rampc_cli.sweep import run_sweep  # noqa: E402

SCN = str(ROOT / "scenarios" / "aircraft_nmpc.yaml")
SETS = ["noise.type=uniform_ball", "noise.radius=0.05"]


def own_times(seeds, duration) -> list[float]:
    """Each point's build + closed loop in this process, nothing recorded."""
    out = []
    for s in seeds:
        scn = load_scenario(SCN, [*SETS, f"seed={s}"], None, duration)
        t0 = time.perf_counter()
        closed_loop(scn, build(scn), NullSink(), StopFlag())
        out.append(time.perf_counter() - t0)
    return out


def _own_one(args):
    seed, duration = args
    return own_times([seed], duration)[0]


def own_parallel(seeds, duration, workers) -> list[float]:
    """The same, ``workers`` points at a time in as many processes (forked from this one,
    warm): on a shared machine the yardstick then meets the contention the sweep meets."""
    import multiprocessing

    with multiprocessing.get_context("fork").Pool(workers) as pool:
        return pool.map(_own_one, [(s, duration) for s in seeds], chunksize=1)


def swept(seeds, duration, tmp, name, workers, log, executor="local"):
    t0 = time.perf_counter()
    res = run_sweep(SCN, sets=SETS, duration=duration, seeds=seeds, executor=executor,
                    workers=workers, name=name, out=tmp, log=log)
    wall = time.perf_counter() - t0
    bad = [p for p in res.points if p["status"] != "completed"]
    assert not bad, bad[:3]
    return wall, statistics.median(p["wall_time_s"] for p in res.points)


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=64, help="points of the overhead ratio (0: skip)")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated s per point")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--mc", type=int, default=1000, help="points of the Monte Carlo (0: skip)")
    ap.add_argument("--dask", action="store_true", help="also the 64 points on a Dask LocalCluster")
    args = ap.parse_args()
    seeds = list(range(args.points))
    w = args.workers
    print(f"load average at start: {load()}  ({os.cpu_count()} cores)")
    with tempfile.TemporaryDirectory() as tmp:
        own_times([0], 1.0)  # imports, first builds
        if args.points:
            overhead(args, seeds, w, tmp)
        if args.mc:
            per = statistics.median(own_parallel(list(range(2 * w)), args.duration, w))
            mc_seeds = list(range(args.mc))
            wall, med = swept(mc_seeds, args.duration, tmp, "mc", w, "summary")
            print(f"Monte Carlo {args.mc} points × {args.duration:g} s --log summary, {w} workers: "
                  f"wall {wall:.1f} s (target ≤ 60 s; floor ≈ {args.mc * per / w:.1f} s from the own "
                  f"median now, {per * 1e3:.1f} ms), median point {med * 1e3:.1f} ms in its worker")
    print(f"load average at end: {load()}")


def overhead(args, seeds, w, tmp):
    """Sweep wall / (own closed-loop time / workers), --log full and summary."""
    before = own_parallel(seeds, args.duration, w)
    walls = {}
    for log in ("full", "summary"):
        walls[log] = swept(seeds, args.duration, tmp, f"s-{log}", w, log)
    if args.dask:
        walls["dask summary"] = swept(seeds, args.duration, tmp, "s-dask", w, "summary", "dask")
    after = own_parallel(seeds, args.duration, w)
    serial = own_times(seeds[:16], args.duration)
    own = (sum(before) + sum(after)) / 2
    print(f"{args.points} points × {args.duration:g} s aircraft_nmpc (+ noise), {w} workers")
    print(f"own closed loops (build + loop, nothing recorded): sum {own:.2f} s "
          f"(before {sum(before):.2f}, after {sum(after):.2f}), median "
          f"{statistics.median(before + after) * 1e3:.1f} ms/point ({w} at a time; one at a "
          f"time {statistics.median(serial) * 1e3:.1f} ms); / {w} workers = {own / w:.2f} s")
    for log, (wall, med) in walls.items():
        print(f"sweep --log {log:12s} wall {wall:7.2f} s   ratio ×{wall / (own / w):.2f} "
              f"(target ≤ 1.5)   median point {med * 1e3:.1f} ms in its worker")


if __name__ == "__main__":
    main()
