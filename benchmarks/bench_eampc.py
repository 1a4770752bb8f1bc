"""EAMPC benchmarks (Yang 2021 Ch. 4): partition builds, the explicit law against DAQP, and Table 4.2.

Part 0 — partition build time and regions, BEFORE (the partitioner of commit 669337b, loaded
from git into this process) and AFTER (today's), in the same run: poly2's whole 4-parameter
mp-QP (the same 143 regions; example and theory tightening), poly2 as two separable
blocks, twolink and pincherx (before: their scenarios' region limits, 600 and 300, partial;
after: separable, complete). Medians of ``--repeat`` builds (no cache).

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

    .venv/bin/python benchmarks/bench_eampc.py [--queries 20000] [--batch 200000] [--repeat 3] [--json out.json]

Part 3 — closed loop, explicit against online (DAQP), for pincherx_reach and poly2_eampc:
controller step median and total, solver time median and total.

The cache is a fresh temporary directory (RAMPC_CACHE_DIR), so nothing is shared with
other runs.

Timings are wall clock on a shared machine: medians are the figures to quote.
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import json
import os
import subprocess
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
from rampc_cli.solvers.explicit.blocks import build_explicit  # noqa: E402
from rampc_cli.solvers.explicit.build import BuildSettings, build_partition  # noqa: E402
from rampc_cli.solvers.explicit.mpqp import Partition  # noqa: E402

BEFORE_COMMIT = "669337b"  # the partitioner before issue 12 (geometric, HiGHS LPs, numpy location)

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


def run_case(path, out_dir, *sets, loops: int = 5) -> dict:
    """One logged run (metrics, solve times) and ``loops`` unlogged closed loops timing every
    ``controller.step``: per-step figures are medians over all steps of all loops, totals the
    median of the loops' totals."""
    scn = load_scenario(str(path), list(sets))
    outcome = execute(scn, out_dir, rerun="off")
    log = read_mcap(outcome.run_dir.mcap)
    _, st = log.series("/controller/solve_time", "solve_time")
    runs = [controller_step_times(scn) for _ in range(loops)]
    step = np.concatenate(runs)
    m = outcome.metrics
    paths = log.field("/controller/status", "path")
    return {"scenario": scn.name, "sets": list(sets), "status": outcome.status, "run": str(outcome.run_dir.path),
            "total_cost": m.get("total_cost"), "updates": m.get("updates"), "fallbacks": m.get("fallbacks"),
            "max_violation": max(v for k, v in m.items() if k.startswith("max_violation.")),
            "solve_ms_median": float(np.median(st) * 1e3), "solve_s_total": float(st.sum()),
            "step_ms_median": float(np.median(step) * 1e3), "step_ms_mean": float(step.mean() * 1e3),
            "step_s_total": float(np.median([r.sum() for r in runs])),
            "paths": {p: paths.count(p) for p in sorted(set(paths))}}


def load_before():
    """The mpqp module of :data:`BEFORE_COMMIT`, imported from ``git show`` (self-contained)."""
    src = subprocess.run(["git", "show", f"{BEFORE_COMMIT}:rampc_cli/solvers/explicit/mpqp.py"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    path = Path(tempfile.mkdtemp(prefix="rampc-bench-")) / "mpqp_before.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("mpqp_before", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["mpqp_before"] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def _qp(name, *sets):
    scn = load_scenario(str(ROOT / "scenarios" / f"{name}.yaml"), ["controller.solver=online", *sets])
    return scn.controller.build(scn.plant.build()).qp, scn.controller.explicit


def part0(args) -> dict:
    old = load_before()
    res = {}

    def median_build(fn, reps):
        times, part = [], None
        for _ in range(reps):
            t0 = time.perf_counter()
            part = fn()
            times.append(time.perf_counter() - t0)
        return float(np.median(times)), part

    cases = [("poly2 whole, example (PPOPT: 143)", "poly2_eampc", ("controller.tightening=example",), None, args.repeat),
             ("poly2 whole, theory", "poly2_eampc", (), None, args.repeat),
             ("twolink", "twolink_eampc", (), 600, 1),
             ("pincherx", "pincherx_reach", (), 300, 1)]
    for label, name, sets, old_limit, reps in cases:
        qp, ex = _qp(name, *sets)
        lim = old_limit or ex.max_regions
        old_qp = old.ParametricQP(qp.H, qp.F, qp.Y, qp.lb, qp.ub, qp.C, qp.S, qp.c_lo, qp.c_hi,
                                  qp.theta_lo, qp.theta_hi, n_out=qp.n_out)
        s_old = old.BuildSettings(max_regions=lim, time_limit=ex.time_limit, samples=ex.samples)
        t_old, p_old = median_build(lambda q=old_qp, st=s_old: old.build_partition(q, st, use_cache=False), reps)
        s_new = BuildSettings(max_regions=ex.max_regions, time_limit=ex.time_limit, samples=ex.samples)
        row = {"before_s": t_old, "before_regions": p_old.n_regions,
               "before_complete": p_old.info["complete"], "before_coverage": p_old.info["coverage"]}
        if old_limit is None:  # the same whole problem, same limits: a like-for-like ratio
            t_new, p_new = median_build(lambda q=qp, st=s_new: build_partition(q, st, use_cache=False, progress=False), reps)
            row.update(after_whole_s=t_new, after_whole_regions=p_new.n_regions,
                       after_whole_complete=p_new.info["complete"], whole_ratio=t_old / t_new)
        t_blk, p_blk = median_build(lambda q=qp, st=s_new: build_explicit(q, st, use_cache=False, progress=False), reps)
        row.update(after_separable_s=t_blk, after_separable_regions=p_blk.n_regions,
                   after_blocks=[b["n_regions"] for b in p_blk.info["blocks"]],
                   after_product_regions=p_blk.info.get("product_regions", p_blk.n_regions),
                   after_separable_complete=p_blk.info["complete"],
                   after_separable_coverage=p_blk.info["coverage"], separable_ratio=t_old / t_blk)
        res[label] = row
    return res


def print_part0(r0):
    print(f"== Part 0: partition build, before (commit {BEFORE_COMMIT}) vs after, same run, no cache")
    for label, r in r0.items():
        state = "complete" if r["before_complete"] else f"partial, coverage {r['before_coverage']:.4f}"
        print(f"{label}: before {r['before_s']:.3f} s, {r['before_regions']} regions ({state})")
        if "after_whole_s" in r:
            print(f"    after, whole problem: {r['after_whole_s']:.3f} s, {r['after_whole_regions']} regions "
                  f"-> {r['whole_ratio']:.1f}x faster")
        print(f"    after, separable: {r['after_separable_s']:.3f} s, blocks {r['after_blocks']} "
              f"(product {r['after_product_regions']}), "
              f"{'complete' if r['after_separable_complete'] else 'partial'} -> {r['separable_ratio']:.1f}x")


def part1(args) -> dict:
    scn = load_scenario(str(ROOT / "scenarios" / "poly2_eampc.yaml"), ["controller.explicit.separable=false"])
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
        cmd = ctrl.step(k * scn.controller.T, x)
        traj.append(np.r_[x, cmd.info["/estimator/sigma"]["sigma"]])
        x = x + scn.controller.T * plant.f_numpy(x, cmd.u)  # a cheap surrogate plant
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
    # the separable (blockwise) law of the shipped scenario, on the same parameters
    scn_b = load_scenario(str(ROOT / "scenarios" / "poly2_eampc.yaml"))
    bp = scn_b.controller.build(scn_b.plant.build()).partition
    [bp.evaluate(t, hint=-1) for t in thetas[:200]]
    res["blocks_cold"] = stats_us(time_each(lambda t: bp.evaluate(t, hint=-1), thetas))
    res["blocks_trajectory_hint"] = stats_us(time_each(bp.evaluate, traj))
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        bp.evaluate_batch(feas)
        best = min(best, time.perf_counter() - t0)
    res["blocks_batch"] = {"per_query_us": best / len(feas) * 1e6, "n": len(feas)}
    res["blocks"] = [b["n_regions"] for b in bp.info["blocks"]]
    # pincherx's separable law (3 blocks, θ ∈ R⁶, 30 decisions) against DAQP on the whole QP
    scn_p = load_scenario(str(ROOT / "scenarios" / "pincherx_reach.yaml"))
    cp = scn_p.controller.build(scn_p.plant.build())
    pp = cp.partition
    cand_p = rng.uniform(pp.theta_lo, pp.theta_hi, size=(3 * args.queries, pp.d))
    th_p = cand_p[pp.locate_batch(cand_p) >= 0][:args.queries]
    [pp.evaluate(t, hint=-1) for t in th_p[:200]]
    [cp.online.solve(t) for t in th_p[:200]]
    res["pincherx_blocks_cold"] = stats_us(time_each(lambda t: pp.evaluate(t, hint=-1), th_p))
    res["pincherx_daqp"] = stats_us(time_each(cp.online.solve, th_p))
    res["pincherx_max_abs_diff"] = float(max(np.max(np.abs(pp.evaluate(t, hint=-1)[1] - cp.online.solve(t).U))
                                             for t in th_p[:2000]))
    # agreement on the batch, as a sanity check of what was timed
    _, U0 = part.evaluate_batch(feas[:2000])
    err = max(np.max(np.abs(U0[i] - online.solve(t).U[:2])) for i, t in enumerate(feas[:2000]))
    res["max_abs_diff_explicit_vs_daqp"] = float(err)
    return res


def part3() -> dict:
    """Closed loop, explicit against online, for pincherx_reach and poly2_eampc."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in ("pincherx_reach", "poly2_eampc"):
            path = ROOT / "scenarios" / f"{name}.yaml"
            e = run_case(path, tmp)
            o = run_case(path, tmp, "controller.solver=online")
            out[name] = {"explicit": e, "online": o}
    return out


def print_part3(r3):
    print("\n== Part 3: closed loop, explicit vs online (DAQP), controller.step wall time")
    for name, r in r3.items():
        e, o = r["explicit"], r["online"]
        print(f"{name}: {e['updates']} updates; explicit step median {e['step_ms_median']:.4f} ms, "
              f"total {e['step_s_total'] * 1e3:.2f} ms, solver median {e['solve_ms_median'] * 1e3:.1f} µs "
              f"(paths {e['paths']}); online step median {o['step_ms_median']:.4f} ms, total "
              f"{o['step_s_total'] * 1e3:.2f} ms, solver median {o['solve_ms_median'] * 1e3:.1f} µs; "
              f"ratio online/explicit: step {o['step_ms_median'] / e['step_ms_median']:.2f}x, "
              f"solver {o['solve_ms_median'] / e['solve_ms_median']:.2f}x; same total cost: "
              f"{e['total_cost']:.6g} vs {o['total_cost']:.6g}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--queries", type=int, default=20000)
    ap.add_argument("--batch", type=int, default=200000)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--repeat", type=int, default=3, help="builds per poly2 case in part 0 (median)")
    ap.add_argument("--skip-closed-loop", action="store_true")
    ap.add_argument("--skip-builds", action="store_true")
    args = ap.parse_args(argv)
    os.environ["RAMPC_CACHE_DIR"] = tempfile.mkdtemp(prefix="rampc-bench-cache-")
    out = {}
    if not args.skip_builds:
        out["builds"] = part0(args)
        print_part0(out["builds"])
        print()

    r1 = part1(args)
    p = r1["partition"]
    print("== Part 1: poly2 mp-QP (scenarios/poly2_eampc.yaml, theory tightening): d = 4 parameters, "
          "8 decisions, 32 constraints; whole partition (separable: false) and the separable law")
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
    print(f"separable law (blocks {r1['blocks']}): random θ {r1['blocks_cold']['median_us']:.2f} µs, "
          f"closed-loop θ with hint {r1['blocks_trajectory_hint']['median_us']:.2f} µs, batched "
          f"{r1['blocks_batch']['per_query_us'] * 1e3:.0f} ns/query "
          f"(DAQP/blocks per query {d / r1['blocks_cold']['median_us']:.1f}x)")
    print(f"pincherx separable law (3 blocks of θ ∈ R², 30 decisions): random θ "
          f"{r1['pincherx_blocks_cold']['median_us']:.2f} µs vs DAQP on the whole QP "
          f"{r1['pincherx_daqp']['median_us']:.2f} µs "
          f"({r1['pincherx_daqp']['median_us'] / r1['pincherx_blocks_cold']['median_us']:.1f}x); "
          f"max |U_explicit − U_DAQP| = {r1['pincherx_max_abs_diff']:.1e}")
    out["mpqp"] = r1

    if not args.skip_closed_loop:
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            cases = [run_case(ROOT / "scenarios" / "poly2_eampc.yaml", tmp),
                     run_case(ROOT / "scenarios" / "poly2_nmpc.yaml", tmp),
                     run_case(ROOT / "scenarios" / "poly2_eampc.yaml", tmp, "controller.stage_cost=sum"),
                     run_case(ROOT / "scenarios" / "poly2_eampc.yaml", tmp, "controller.solver=online"),
                     run_case(ROOT / "scenarios" / "poly2_eampc.yaml", tmp, "controller.tightening=example"),
                     run_case(ROOT / "scenarios" / "poly2_eampc.yaml", tmp, "controller.tightening=example",
                              "controller.stage_cost=sum")]
        e, n = cases[0], cases[1]
        print("\n== Table 4.2 (Yang 2021) side by side — poly2, T = 0.05 s, N = 4, 5 s (100 steps)")
        print(f"{'':<34}{'controller time':>16}{'total cost':>12}{'steps':>7}   {'per step':>10}")
        for k, (tt, c, s) in DISSERTATION.items():
            print(f"{'dissertation ' + k:<34}{tt:>15.2f}s{c:>12.2f}{s:>7}")
        labels = ["rampc EAMPC theory (4.21), riemann", "rampc NMPC (IPOPT, true model)",
                  "rampc EAMPC theory, (4.9) as printed", "rampc EAMPC theory, online DAQP",
                  "rampc EAMPC example (§4.7), riemann", "rampc EAMPC example, (4.9) printed"]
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
        out["closed_loop"] = part3()
        print_part3(out["closed_loop"])
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
        print(f"json: {args.json}")


if __name__ == "__main__":
    main()
