"""Benchmark of AMPC and min-max MPC on the aircraft (issue 3), nominal MPC as the baseline.

Per scenario, the closed loop runs in this process with no sink (so logging does not
count) and every re-plan is timed twice: the solver alone (DAQP calls of the update,
as logged in ``/controller/solve_time``) and the whole ``controller.step`` of a re-plan
(set prediction, every solve incl. cutting planes, bookkeeping). Reported: median / p95 /
max in ms over all re-plans of all repeats, and the medians as ratios to nmpc's.
The estimator's cost per sample (µs) is timed on the measurements of an AMPC run, for
the exact (matrix exponential) and the RK4 propagation.

    python benchmarks/bench_ampc.py [--repeats 3] [--scenarios aircraft_ampc,...]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.controllers.estimators import PiecewiseConstantEstimator  # noqa: E402
from rampc_cli.record.sink import NullSink  # noqa: E402
from rampc_cli.runner import StopFlag, build, closed_loop  # noqa: E402
from rampc_cli.scenario import Scenario  # noqa: E402

DEFAULT = ["aircraft_nmpc", "aircraft_ampc", "aircraft_minmax", "aircraft_ampc_statedep",
           "aircraft_minmax_statedep", "aircraft_ampc_tracking", "aircraft_minmax_tracking"]


def load(name: str) -> Scenario:
    return Scenario.model_validate(yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text()))


def timed_run(scn: Scenario):
    comp = build(scn)
    ctrl = comp.controller
    solve, step_t, samples = [], [], []
    inner = ctrl.step

    def timed_step(t, y):
        t0 = time.perf_counter()
        cmd = inner(t, y)
        dt = time.perf_counter() - t0
        if "/controller/solve_time" in cmd.info:  # a re-plan
            solve.append(cmd.info["/controller/solve_time"]["solve_time"])
            step_t.append(dt)
        samples.append((t, np.array(y), np.array(cmd.u)))
        return cmd

    ctrl.step = timed_step
    closed_loop(scn, comp, NullSink(), StopFlag())
    comp.backend.close()
    return np.array(solve), np.array(step_t), samples, comp


def stats(a) -> tuple[float, float, float]:
    a = np.asarray(a) * 1e3
    return float(np.median(a)), float(np.percentile(a, 95)), float(a.max())


def estimator_cost(plant, a, T_s, samples, method: str, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        est = PiecewiseConstantEstimator(plant, a, T_s, method)
        u_prev = None
        t0 = time.perf_counter()
        for t, y, u in samples:
            est.update(t, y, u_prev)
            u_prev = u
        best = min(best, (time.perf_counter() - t0) / len(samples))
    return best * 1e6


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenarios", default=",".join(DEFAULT))
    args = ap.parse_args(argv)
    names = args.scenarios.split(",")
    rows, base, ampc_samples = [], {}, None
    for name in names:
        scn = load(name)
        solve, step_t = [], []
        for _ in range(args.repeats):
            s, st, samples, comp = timed_run(scn)
            solve.append(s)
            step_t.append(st)
            if name == "aircraft_ampc":
                ampc_samples = (comp, samples)
        solve, step_t = np.concatenate(solve), np.concatenate(step_t)
        rows.append((name, scn.controller.type, len(solve), stats(solve), stats(step_t)))
        if scn.controller.type == "nmpc":
            base = {"solve": np.median(solve), "step": np.median(step_t)}
    print(f"per re-plan (δ = 0.1 s), {args.repeats} repeat(s), no logging; times in ms")
    hdr = (f"{'scenario':<26} {'type':<7} {'n':>5}  {'solve med':>9} {'p95':>7} {'max':>7}  "
           f"{'step med':>9} {'p95':>7} {'max':>7}  {'×nmpc solve':>11} {'×nmpc step':>10}")
    print(hdr)
    print("-" * len(hdr))
    for name, typ, n, s, st in rows:
        r1 = f"{s[0] / (base['solve'] * 1e3):.1f}" if base else "—"
        r2 = f"{st[0] / (base['step'] * 1e3):.1f}" if base else "—"
        print(f"{name:<26} {typ:<7} {n:>5}  {s[0]:>9.3f} {s[1]:>7.3f} {s[2]:>7.3f}  "
              f"{st[0]:>9.3f} {st[1]:>7.3f} {st[2]:>7.3f}  {r1:>11} {r2:>10}")
    if ampc_samples is not None:
        comp, samples = ampc_samples
        c = comp.controller.cfg
        print(f"\nestimator cost per sample (T_s = {c.T_s} s, {len(samples)} samples, best of "
              f"{max(args.repeats, 3)}):")
        for method in ("exact", "rk4"):
            us = estimator_cost(comp.plant, c.a, c.T_s, samples, method, max(args.repeats, 3))
            print(f"  {method:<6} {us:8.2f} µs/sample  ({us / (c.T_s * 1e6) * 100:.3f} % of T_s)")


if __name__ == "__main__":
    main()
