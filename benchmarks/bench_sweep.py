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
- ``--dask``: the same 64 points on a Dask LocalCluster (warm worker per Dask worker);
- ``--exact``: the Monte Carlo again with ``backend.method=exact`` (the closed-form truth of
  the linear aircraft, :mod:`rampc_cli.backends.exact`, instead of DOP853);
- **CPU** (local sweeps): the CPU time of the sweep (its process and its workers) against
  the own points' CPU time, the same ratio as the walls' on an idle machine, and less
  moved by other users' load than they are;
- **in-process** (``--serial``, 16 points): one point end-to-end as a warm worker runs
  it (:func:`rampc_cli.sweep.worker.run_point`, ``--log full`` and ``summary``) against
  its own closed loop, interleaved in this process, medians and their ratios.

Per-point medians are printed too. Timings on a shared machine are noisy: compare the
ratios of one run, and note the load (``uptime``) printed at the start and end.

    python benchmarks/bench_sweep.py [--points 64] [--duration 10] [--workers 2] [--mc 1000]
                                     [--serial 16] [--dask] [--exact]
"""

from __future__ import annotations

import argparse
import os
import resource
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


def own_times(seeds, duration, cpu=False) -> list[float]:
    """Each point's build + closed loop in this process, nothing recorded (its wall time,
    or with ``cpu`` its CPU time too: ``(wall, cpu)`` pairs)."""
    out = []
    for s in seeds:
        scn = load_scenario(SCN, [*SETS, f"seed={s}"], None, duration)
        t0, c0 = time.perf_counter(), time.process_time()
        closed_loop(scn, build(scn), NullSink(), StopFlag())
        wall, used = time.perf_counter() - t0, time.process_time() - c0
        out.append((wall, used) if cpu else wall)
    return out


def _own_one(args):
    seed, duration = args
    return own_times([seed], duration, cpu=True)[0]


OWN_CPU: list[float] = []  # the CPU time of every own point measured by own_parallel


def own_parallel(seeds, duration, workers) -> list[float]:
    """The same, ``workers`` points at a time in as many processes (forked from this one,
    warm): on a shared machine the yardstick then meets the contention the sweep meets."""
    import multiprocessing

    with multiprocessing.get_context("fork").Pool(workers) as pool:
        got = pool.map(_own_one, [(s, duration) for s in seeds], chunksize=1)
    OWN_CPU.extend(c for _, c in got)
    return [w for w, _ in got]


def cpu_now() -> float:
    """CPU seconds of this process and of its children that have ended."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def swept(seeds, duration, tmp, name, workers, log, executor="local", extra=()):
    """``(wall, median point wall, CPU seconds of the sweep and its workers)``."""
    c0, t0 = cpu_now(), time.perf_counter()
    res = run_sweep(SCN, sets=[*SETS, *extra], duration=duration, seeds=seeds, executor=executor,
                    workers=workers, name=name, out=tmp, log=log)
    wall = time.perf_counter() - t0
    bad = [p for p in res.points if p["status"] != "completed"]
    assert not bad, bad[:3]
    return wall, statistics.median(p["wall_time_s"] for p in res.points), cpu_now() - c0


def serial(n, duration, tmp) -> None:
    """One point end-to-end in this process as a warm worker runs it, against its own loop:
    medians of wall and of CPU time."""
    from rampc_cli.record import rundir
    from rampc_cli.sweep.worker import run_point

    sync, rundir.SYNC = rundir.SYNC, False  # as in a warm worker
    times = {(k, c): [] for k in ("own", "full", "summary") for c in ("wall", "cpu")}
    try:
        for k in range(-2, n):  # two rounds of warming up
            seed = max(k, 0)
            row = dict(zip((("own", "wall"), ("own", "cpu")), own_times([seed], duration, cpu=True)[0]))
            for log in ("full", "summary"):
                t0, c0 = time.perf_counter(), time.process_time()
                res = run_point(SCN, [*SETS, f"seed={seed}"], duration, f"{tmp}/serial-{log}-{k}", log)
                row[log, "wall"], row[log, "cpu"] = time.perf_counter() - t0, time.process_time() - c0
                assert res["status"] == "completed", res
            if k >= 0:
                for key, v in row.items():
                    times[key].append(v)
    finally:
        rundir.SYNC = sync
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"in-process, one point at a time (medians of {n}, interleaved; load {load()}):")
    for c in ("wall", "cpu"):
        own = med["own", c]
        print(f"  {c:4s}: own {own * 1e3:.1f} ms, run_point --log full {med['full', c] * 1e3:.1f} ms "
              f"(×{med['full', c] / own:.3f}), summary {med['summary', c] * 1e3:.1f} ms "
              f"(×{med['summary', c] / own:.3f})")


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=64, help="points of the overhead ratio (0: skip)")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated s per point")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--mc", type=int, default=1000, help="points of the Monte Carlo (0: skip)")
    ap.add_argument("--serial", type=int, default=16, help="points of the in-process medians (0: skip)")
    ap.add_argument("--dask", action="store_true", help="also the 64 points on a Dask LocalCluster")
    ap.add_argument("--exact", action="store_true",
                    help="also the Monte Carlo with backend.method=exact (the closed-form truth)")
    args = ap.parse_args()
    seeds = list(range(args.points))
    w = args.workers
    print(f"load average at start: {load()}  ({os.cpu_count()} cores)")
    with tempfile.TemporaryDirectory() as tmp:
        own_times([0], 1.0)  # imports, first builds
        if args.points:
            overhead(args, seeds, w, tmp)
        if args.serial:
            serial(args.serial, args.duration, tmp)
        if args.mc:
            per = statistics.median(own_parallel(list(range(2 * w)), args.duration, w))
            mc_seeds = list(range(args.mc))
            wall, med, _ = swept(mc_seeds, args.duration, tmp, "mc", w, "summary")
            print(f"Monte Carlo {args.mc} points × {args.duration:g} s --log summary, {w} workers: "
                  f"wall {wall:.1f} s (target ≤ 60 s; floor ≈ {args.mc * per / w:.1f} s from the own "
                  f"median now, {per * 1e3:.1f} ms), median point {med * 1e3:.1f} ms in its worker")
            if args.exact:
                wall_x, med_x, _ = swept(mc_seeds, args.duration, tmp, "mc-exact", w, "summary",
                                         extra=["backend.method=exact"])
                print(f"  the same with backend.method=exact: wall {wall_x:.1f} s (×{wall_x / wall:.2f}), "
                      f"median point {med_x * 1e3:.1f} ms in its worker")
    print(f"load average at end: {load()}")


def overhead(args, seeds, w, tmp):
    """Sweep wall / (own closed-loop time / workers), --log full and summary."""
    OWN_CPU.clear()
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
    own_cpu = sum(OWN_CPU) / 2  # two passes, before and after
    for log, (wall, med, _) in walls.items():
        print(f"sweep --log {log:12s} wall {wall:7.2f} s   ratio ×{wall / (own / w):.2f} "
              f"(target ≤ 1.5)   median point {med * 1e3:.1f} ms in its worker")
    for log, (_, _, cpu) in walls.items():
        if not log.startswith("dask"):
            print(f"CPU of the sweep --log {log:8s} (its process + workers) {cpu:6.2f} s against the own "
                  f"points' {own_cpu:.2f} s: ×{cpu / own_cpu:.2f}")


if __name__ == "__main__":
    main()
