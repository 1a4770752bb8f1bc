"""Solve time of every robust baseline (issue 15): ampc, minmax, tube, multistage and nmpc on
the aircraft cases (a) sinusoid, (b) state-dependent, (c) tracking, and (d) the nonlinear
poly2 (no tube: linear plants only), same run.

Each closed loop runs in this process with no sink (logging does not count); every update
is timed twice: the solver alone (``/controller/solve_time``: the DAQP calls of the update)
and the whole ``controller.step``. Reported: median / p95 in ms over all updates of all
repeats, and the medians as ratios to nmpc's of the same case.

    python benchmarks/bench_baselines.py [--repeats 3] [--cases a,b,c]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.record.sink import NullSink  # noqa: E402
from rampc_cli.runner import StopFlag, build, closed_loop  # noqa: E402
from rampc_cli.scenario import Scenario  # noqa: E402

METHODS = ("ampc", "minmax", "tube", "multistage", "nmpc")
CASES = {  # case -> {method: scenario}; the tube of (a) is softened (hard is refused there)
    "a": {"ampc": "aircraft_ampc", "minmax": "aircraft_minmax", "tube": "aircraft_tube_soft",
          "multistage": "aircraft_multistage", "nmpc": "aircraft_nmpc"},
    "b": {m: f"aircraft_{m}_statedep" for m in METHODS},
    "c": {m: f"aircraft_{m}_tracking" for m in METHODS},
    "d": {"ampc": "poly2_ampc", "minmax": "poly2_minmax", "multistage": "poly2_multistage",
          "nmpc": "poly2_nmpc_disturbed"},
}
CASE_NAMES = {"a": "(a) sinusoid", "b": "(b) state-dependent", "c": "(c) tracking x1 → 2",
              "d": "(d) poly2, nonlinear"}


def load(name: str) -> Scenario:
    return Scenario.model_validate(yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text()))


def timed_run(scn: Scenario):
    comp = build(scn)
    ctrl = comp.controller
    solve, step_t = [], []
    inner = ctrl.step

    def timed_step(t, y):
        t0 = time.perf_counter()
        cmd = inner(t, y)
        dt = time.perf_counter() - t0
        if "/controller/solve_time" in cmd.info:  # an update that solved
            solve.append(cmd.info["/controller/solve_time"]["solve_time"])
            step_t.append(dt)
        return cmd

    ctrl.step = timed_step
    closed_loop(scn, comp, NullSink(), StopFlag())
    comp.backend.close()
    return np.array(solve), np.array(step_t)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", default="a,b,c,d")
    args = ap.parse_args(argv)
    print(f"per update (δ = 0.1 s), {args.repeats} repeat(s), no logging; times in ms; "
          f"{os.cpu_count()} cores")
    hdr = (f"{'case':<22} {'method':<11} {'scenario':<30} {'n':>5}  {'solve med':>9} {'p95':>7}  "
           f"{'step med':>9} {'p95':>7}  {'×nmpc solve':>11} {'×nmpc step':>10}")
    print(hdr)
    print("-" * len(hdr))
    for case in args.cases.split(","):
        rows = {}
        for method, name in CASES[case].items():
            scn = load(name)
            s, st = zip(*(timed_run(scn) for _ in range(args.repeats)))
            rows[method] = (name, np.concatenate(s) * 1e3, np.concatenate(st) * 1e3)
        base_s, base_st = (np.median(rows["nmpc"][1]), np.median(rows["nmpc"][2]))
        for method in (m for m in METHODS if m in rows):
            name, s, st = rows[method]
            print(f"{CASE_NAMES[case]:<22} {method:<11} {name:<30} {len(s):>5}  "
                  f"{np.median(s):>9.3f} {np.percentile(s, 95):>7.3f}  {np.median(st):>9.3f} "
                  f"{np.percentile(st, 95):>7.3f}  {np.median(s) / base_s:>11.1f} "
                  f"{np.median(st) / base_st:>10.1f}")


if __name__ == "__main__":
    main()
