"""EAMPC benchmarks (Yang 2021 Ch. 4): the explicit law against DAQP, and Table 4.2.

Part 1 — the poly2 mp-QP of ``scenarios/poly2_eampc.yaml``, in this process:

- explicit law, one query per Python call (``Partition.evaluate``: point location + the
  affine law of the whole plan), on random feasible parameters with no hint (cold), and
  along a closed-loop trajectory with the previous region as hint (how the controller
  calls it); C kernel and the numpy fallback;
- explicit law, batched (``Partition.evaluate_batch``), time per parameter;
- DAQP's online solve of the same QP (``OnlineQP.solve``: ``f = Fθ``, bounds, workspace
  update and solve), per query; DAQP has no batch API, so its "batch" is the loop.

Part 2 — Table 4.2 side by side: ``poly2_eampc`` vs ``poly2_nmpc`` closed loops (same
cost, horizon, period, x0): total cost ``∫ℓ dt`` (run metrics, from the MCAP), the logged
solve time per step, and the whole ``controller.step`` wall time per step and in total
(measured by wrapping the controller in a second, unlogged pass). Also the dissertation's
literal cost (4.9) (``stage_cost=sum``) and the online-QP EAMPC.

    /work/venv/bin/python benchmarks/bench_eampc.py [--queries 20000] [--batch 200000] [--json out.json]

Timings are wall clock on a shared machine: medians are the figures to quote.
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.record.mcap_read import read_mcap  # noqa: E402
from rampc_cli.record.sink import NullSink  # noqa: E402
from rampc_cli.runner import StopFlag, build, closed_loop, execute  # noqa: E402
from rampc_cli.scenario import load_scenario  # noqa: E402
from rampc_cli.solvers.mpqp import Partition  # noqa: E402

DISSERTATION = {"EAMPC": (5.78, 363.96, 25), "online MPC": (52.99, 69.04, 20)}


def stats_us(ns: np.ndarray) -> dict:
    us = np.asarray(ns, float) / 1e3
    return {"median_us": float(np.median(us)), "p95_us": float(np.percentile(us, 95)),
            "mean_us": float(us.mean()), "n": int(us.size)}


def time_each(fn, items) -> np.ndarray:
    out = np.empty(len(items), np.int64)
    clock = time.perf_counter_ns
    gc.disable()
    try:
        for i, it in enumerate(items):
            t0 = clock()
            fn(it)
            out[i] = clock() - t0
    finally:
        gc.enable()
    return out


def controller_step_times(scn) -> np.ndarray:
    """Wall time of every ``controller.step`` call in an unlogged closed loop."""
    comp = build(scn)
    inner = comp.controller.step
    times = []

    def timed(t, y):
        t0 = time.perf_counter_ns()
        cmd = inner(t, y)
        times.append(time.perf_counter_ns() - t0)
        return cmd

    comp.controller.step = timed
    try:
        closed_loop(scn, comp, NullSink(), StopFlag())
    finally:
        comp.backend.close()
    return np.asarray(times, float) / 1e9


def run_case(path, out_dir, *sets) -> dict:
    scn = load_scenario(str(path), list(sets))
    outcome = execute(scn, out_dir, rerun="off")
    log = read_mcap(outcome.run_dir.mcap)
    _, st = log.series("/controller/solve_time", "solve_time")
    step = controller_step_times(scn)
    m = outcome.metrics
    paths = log.field("/controller/status", "path")
    return {"scenario": scn.name, "sets": list(sets), "status": outcome.status, "run": str(outcome.run_dir.path),
            "total_cost": m.get("total_cost"), "updates": m.get("updates"), "fallbacks": m.get("fallbacks"),
            "max_violation": max(v for k, v in m.items() if k.startswith("max_violation.")),
            "solve_ms_median": float(np.median(st) * 1e3), "solve_s_total": float(st.sum()),
            "step_ms_median": float(np.median(step) * 1e3), "step_ms_mean": float(step.mean() * 1e3),
            "step_s_total": float(step.sum()),
            "paths": {p: paths.count(p) for p in sorted(set(paths))}}


def part1(args) -> dict:
    scn = load_scenario(str(ROOT / "scenarios" / "poly2_eampc.yaml"))
    plant = scn.plant.build()
    ctrl = scn.controller.build(plant)
    part, online = ctrl.partition, ctrl.online
    info = {k: part.info.get(k) for k in ("n_regions", "offline_time_s", "feasible_share",
                                          "feasible_share_stderr", "coverage", "samples",
                                          "complete", "source", "load_time_s")}
    rng = np.random.default_rng(2024)
    cand = rng.uniform(part.theta_lo, part.theta_hi, size=(3 * args.queries, part.d))
    regions = part.locate_batch(cand)
    thetas = cand[regions >= 0][:args.queries]
    # closed-loop-like queries: the θ_k of a run, evaluated with the previous region as hint
    ctrl.reset()
    traj, x = [], np.array(scn.plant.x0, float)
    for k in range(100):
        cmd = ctrl.step(k * scn.controller.period, x)
        traj.append(np.r_[x, cmd.info["/estimator/sigma"]["sigma"]])
        x = x + scn.controller.period * plant.f_numpy(x, cmd.u)  # a cheap surrogate plant
    traj = np.array(traj * max(1, args.queries // 100))
    numpy_part = Partition(part.d, part.nu, part.n_out, part.theta_lo, part.theta_hi, part.A,
                           part.b, part.offsets, part.K, part.k, part.active, part.info,
                           kernel="numpy")
    res = {"partition": info, "kernel": part.kernel, "n_queries": len(thetas)}
    for _ in range(2):  # warm-up
        [part.evaluate(t, hint=-1) for t in thetas[:200]]
        [online.solve(t) for t in thetas[:200]]
    res["explicit_c_cold"] = stats_us(time_each(lambda t: part.evaluate(t, hint=-1), thetas))
    res["explicit_c_trajectory_hint"] = stats_us(time_each(part.evaluate, traj))
    res["explicit_numpy_cold"] = stats_us(time_each(lambda t: numpy_part.evaluate(t, hint=-1), thetas))
    res["daqp_online"] = stats_us(time_each(online.solve, thetas))
    daqp_internal = [online.solve(t).solve_time for t in thetas[:2000]]
    res["daqp_online_internal_timer_median_us"] = float(np.median(daqp_internal) * 1e6)
    big = rng.uniform(part.theta_lo, part.theta_hi, size=(args.batch, part.d))
    feas = big[part.locate_batch(big) >= 0]
    for name, p in (("explicit_c_batch", part), ("explicit_numpy_batch", numpy_part)):
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            p.evaluate_batch(feas)
            best = min(best, time.perf_counter() - t0)
        res[name] = {"per_query_us": best / len(feas) * 1e6, "n": len(feas)}
    # agreement on the batch, as a sanity check of what was timed
    _, U0 = part.evaluate_batch(feas[:2000])
    err = max(np.max(np.abs(U0[i] - online.solve(t).U[:2])) for i, t in enumerate(feas[:2000]))
    res["max_abs_diff_explicit_vs_daqp"] = float(err)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--queries", type=int, default=20000)
    ap.add_argument("--batch", type=int, default=200000)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--skip-closed-loop", action="store_true")
    args = ap.parse_args(argv)

    r1 = part1(args)
    p = r1["partition"]
    print("== poly2 mp-QP (scenarios/poly2_eampc.yaml): d = 4 parameters, 8 decisions, 32 constraints")
    print(f"partition: {p['n_regions']} regions, offline {p['offline_time_s']:.2f} s "
          f"({p['source']}{', loaded in %.1f ms' % (p['load_time_s'] * 1e3) if p.get('load_time_s') else ''}), "
          f"feasible share {p['feasible_share']:.3f} ± {p['feasible_share_stderr']:.3f} "
          f"(Monte Carlo, {p['samples']} samples), complete={p['complete']}")
    print(f"{'per query, from Python':<44} {'median µs':>10} {'p95 µs':>10}")
    for key, label in (("explicit_c_cold", "explicit (C kernel), random θ, no hint"),
                       ("explicit_c_trajectory_hint", "explicit (C kernel), closed-loop θ, hint"),
                       ("explicit_numpy_cold", "explicit (numpy fallback), random θ"),
                       ("daqp_online", "DAQP online solve of the same QP")):
        s = r1[key]
        print(f"{label:<44} {s['median_us']:>10.2f} {s['p95_us']:>10.2f}")
    print(f"{'DAQP internal solve timer (C side only)':<44} {r1['daqp_online_internal_timer_median_us']:>10.2f}")
    print(f"batched explicit: C {r1['explicit_c_batch']['per_query_us'] * 1e3:.0f} ns/query, numpy "
          f"{r1['explicit_numpy_batch']['per_query_us'] * 1e3:.0f} ns/query "
          f"({r1['explicit_c_batch']['n']} feasible θ)")
    d = r1["daqp_online"]["median_us"]
    print(f"speed-up vs DAQP (median): per query {d / r1['explicit_c_cold']['median_us']:.1f}×, "
          f"batched {d / r1['explicit_c_batch']['per_query_us']:.1f}×; "
          f"max |u_explicit − u_DAQP| = {r1['max_abs_diff_explicit_vs_daqp']:.1e}")
    out = {"mpqp": r1}

    if not args.skip_closed_loop:
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            cases = [run_case(ROOT / "scenarios" / "poly2_eampc.yaml", tmp),
                     run_case(ROOT / "scenarios" / "poly2_nmpc.yaml", tmp),
                     run_case(ROOT / "scenarios" / "poly2_eampc.yaml", tmp, "controller.stage_cost=sum"),
                     run_case(ROOT / "scenarios" / "poly2_eampc.yaml", tmp, "controller.solver=online")]
        e, n = cases[0], cases[1]
        print("\n== Table 4.2 (Yang 2021) side by side — poly2, T = 0.05 s, N = 4, 5 s (100 steps)")
        print(f"{'':<34}{'controller time':>16}{'total cost':>12}{'steps':>7}   {'per step':>10}")
        for k, (tt, c, s) in DISSERTATION.items():
            print(f"{'dissertation ' + k:<34}{tt:>15.2f}s{c:>12.2f}{s:>7}")
        labels = ["rampc EAMPC (explicit, riemann)", "rampc NMPC (IPOPT, true model)",
                  "rampc EAMPC, (4.9) as printed", "rampc EAMPC, online DAQP"]
        for lab, c in zip(labels, cases):
            print(f"{lab:<34}{c['step_s_total']:>15.4f}s{c['total_cost']:>12.4f}{c['updates']:>7}"
                  f"   {c['step_ms_median']:>7.3f} ms  (solver {c['solve_ms_median']:.4f} ms, "
                  f"paths {c['paths']}, max violation {c['max_violation']:.1e})")
        print(f"EAMPC vs NMPC: controller step {n['step_ms_median'] / e['step_ms_median']:.0f}× faster per step "
              f"(median), {n['step_s_total'] / e['step_s_total']:.0f}× in total; solver alone "
              f"{n['solve_ms_median'] / e['solve_ms_median']:.0f}×; total cost "
              f"{(e['total_cost'] / n['total_cost'] - 1) * 100:+.1f}% "
              f"(dissertation: {52.99 / 5.78:.1f}× faster at {363.96 / 69.04:.1f}× the cost)")
        out["table_4_2"] = {"dissertation": DISSERTATION, "cases": cases}
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
        print(f"json: {args.json}")


if __name__ == "__main__":
    main()
