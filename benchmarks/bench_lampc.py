"""Benchmark: LAMPC's SQP fast path against IPOPT and a plain IPOPT script (issues 4, 13).

For each configuration — the shipped ``scenarios/crane_lampc.yaml`` (N = 15, ε_s = 0.05)
and the same scenario at the plain script's settings (N = 10, ε_s = 1e-4) — it:

1. runs the closed loop with ``solver: sqp`` (default, compiled: ``jit``), the same SQP
   interpreted (``jit: false``) and ``solver: ipopt`` (reference),
   seeds 0..repeats−1, through the real runner (MCAP written, metrics read back): total
   cost, final ‖x‖, fallbacks (paths not from a solve) and IPOPT rescues of the SQP;
2. replays the measured states ``y_k`` of the SQP run (seed 0) through three solvers, each
   warm-started from its own previous plan, **interleaved state by state** so machine
   load hits all alike (first step left out of the statistics):
   - ``rampc sqp``: ``controller.step`` (warm start (3.11), SQP compiled, bookkeeping),
   - ``sqp interp.``: the same with ``jit: false`` (CasADi's interpreted functions),
   - ``rampc ipopt``: ``controller.step`` with ``solver: ipopt``,
   - ``plain``: a plain CasADi + IPOPT single-shooting LAM NLP written out here by hand
     (N = 10, smooth norms ε = 1e-4, IPOPT defaults silenced, previous solution shifted
     as the initial guess): the simplest script a user would write (issue 13);
   and reports step medians (wall, and CPU time: steadier on a loaded machine), p95, p99, the share of steps inside their own interval
   ``Δt_0*``, p99 of step/``Δt_0*``, and the ratios of medians measured in this run.

Targets (issue 13, issue 26 item 4): median(rampc sqp) ≤ 0.35 × median(plain); p99 ≤ 25 % of the interval;
closed-loop cost within 1 % of the IPOPT path; fallbacks no more than IPOPT's.

    python benchmarks/bench_lampc.py [--repeats 2] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.record.mcap_read import read_mcap  # noqa: E402
from rampc_cli.runner import build, execute  # noqa: E402
from rampc_cli.scenario import Scenario  # noqa: E402

SCENARIO = ROOT / "scenarios" / "crane_lampc.yaml"
CONFIGS = {"shipped (N=15, eps_s=0.05)": {},
           "plain's settings (N=10, eps_s=1e-4)": {"N": 10, "smoothing": 1e-4}}


def scenario(base: dict, changes: dict, seed: int = 0) -> Scenario:
    return Scenario.model_validate({**base, "seed": seed, "controller": {**base["controller"], **changes}})


def plain_solver(plant, ctrl_cfg, N=10, eps=1e-4):
    """A plain single-shooting LAM NLP for the crane (3.3)-(3.4), (3.14): L = ‖f‖(‖x‖+‖u‖+1),
    V_f = w‖x‖, Δt = log(max(ρ(‖x‖+‖u‖+1), δ) + 1)/L_f, smooth norms and max, IPOPT."""
    n, m = plant.n, plant.m
    L_f, rho, floor = plant.constants["L_f"], ctrl_cfg.rho, ctrl_cfg.threshold_floor
    w = ctrl_cfg.cost.terminal_weight

    def nrm(z):
        return ca.sqrt(ca.sumsqr(z) + eps ** 2) - eps

    U, x0 = ca.SX.sym("U", m, N), ca.SX.sym("x0", n)
    x, J, g = x0, 0, []
    for i in range(N):
        u = U[:, i]
        fx = plant.f(x, u)
        a = rho * (nrm(x) + nrm(u) + 1)
        dt = ca.log(0.5 * (a + floor + ca.sqrt((a - floor) ** 2 + eps ** 2)) + 1) / L_f
        J += nrm(fx) * (nrm(x) + nrm(u) + 1) * dt
        x = x + fx * dt
        g.append(x)
    J += w * nrm(x)
    S = ca.nlpsol("plain", "ipopt", {"x": ca.vec(U), "p": x0, "f": J, "g": ca.vertcat(*g)},
                  {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"})
    bounds = dict(lbx=np.tile(plant.U.lower, N), ubx=np.tile(plant.U.upper, N),
                  lbg=np.tile(plant.X.lower, N), ubg=np.tile(plant.X.upper, N))
    state = {"U": np.zeros(N * m)}

    def solve(y):
        Uw = np.concatenate([state["U"][m:], state["U"][-m:]])
        sol = S(x0=Uw, p=y, **bounds)
        state["U"] = np.asarray(sol["x"]).reshape(-1)
        return bool(S.stats()["success"])

    return solve


def closed_loop_metrics(base, changes, repeats, tmp: Path) -> dict:
    out = {}
    for solver, extra in (("sqp", {}), ("sqp interp.", {"solver": "sqp", "jit": False}),
                          ("ipopt", {"solver": "ipopt"})):
        rows = []
        for seed in range(repeats):
            res = execute(scenario(base, {**changes, "solver": "sqp", **extra}, seed),
                          tmp / f"{solver.replace(' ', '_')}{seed}", rerun="off")
            m = res.metrics
            paths = read_mcap(res.run_dir.mcap).field("/controller/status", "path")
            rows.append({"total_cost": m["total_cost"], "final_state_norm": m["final_state_norm"],
                         "fallbacks": m["fallbacks"], "rescues": paths.count("ipopt_rescue"),
                         "updates": m["updates"], "run_dir": res.run_dir})
        out[solver] = rows
    return out


def replay(base, changes) -> dict:
    scn = scenario(base, changes)
    comp = build(scn)
    ys, ts = [], []
    step = comp.controller.step

    def rec(t, y):
        ys.append(np.array(y, float))
        ts.append(t)
        return step(t, y)

    comp.controller.step = rec
    from rampc_cli.record.sink import NullSink
    from rampc_cli.runner import StopFlag, closed_loop

    closed_loop(scn, comp, NullSink(), StopFlag())
    comp.backend.close()
    plant = comp.plant
    fast = build(scn).controller
    assert fast.nlp.jit or fast.nlp.jit_note, "jit neither on nor explained"
    interp = build(scenario(base, {**changes, "jit": False})).controller
    ref = build(scenario(base, {**changes, "solver": "ipopt"})).controller
    plain = plain_solver(plant, scn.controller)
    names = ("rampc sqp", "sqp interp.", "rampc ipopt", "plain")
    times = {k: [] for k in names}
    cpu = {k: [] for k in names}
    dt0, plain_ok = [], 0

    def timed(name, call, *args):
        c0, t0 = time.process_time(), time.perf_counter()
        out = call(*args)
        times[name].append(time.perf_counter() - t0)
        cpu[name].append(time.process_time() - c0)
        return out

    for t, y in zip(ts, ys):
        cmd = timed("rampc sqp", fast.step, t, y)
        dt0.append(cmd.t_next - t)
        timed("sqp interp.", interp.step, t, y)
        timed("rampc ipopt", ref.step, t, y)
        plain_ok += timed("plain", plain, y)
    dt0 = np.asarray(dt0[1:])
    out = {"steps": len(ts) - 1, "plain_success": plain_ok, "interval_min_ms": float(dt0.min() * 1e3),
           "jit": bool(fast.nlp.jit), "jit_note": fast.nlp.jit_note}
    for k, v in times.items():
        v = np.asarray(v[1:])
        out[k] = {"median_ms": float(np.median(v) * 1e3), "cpu_median_ms": float(np.median(cpu[k][1:]) * 1e3),
                  "p95_ms": float(np.percentile(v, 95) * 1e3),
                  "p99_ms": float(np.percentile(v, 99) * 1e3), "max_ms": float(v.max() * 1e3),
                  "fits_interval": float(np.mean(v < dt0)),
                  "p99_share_of_interval": float(np.percentile(v / dt0, 99))}
    med = {k: out[k]["median_ms"] for k in times}
    out["ratio_sqp_vs_plain"] = med["rampc sqp"] / med["plain"]
    out["ratio_sqp_vs_ipopt"] = med["rampc sqp"] / med["rampc ipopt"]
    out["ratio_ipopt_vs_plain"] = med["rampc ipopt"] / med["plain"]
    out["ratio_interp_vs_plain"] = med["sqp interp."] / med["plain"]
    cmed = {k: out[k]["cpu_median_ms"] for k in times}
    out["cpu_ratio_sqp_vs_plain"] = cmed["rampc sqp"] / cmed["plain"]
    out["cpu_ratio_interp_vs_plain"] = cmed["sqp interp."] / cmed["plain"]
    return out


def build_times(base) -> dict:
    """Controller build (s) on a fresh machine (the SQP compiled), from the cache (the library
    loaded after its hash check) and interpreted (``jit: false``), in a private temporary
    cache, the in-process memos emptied before each."""
    import os

    from rampc_cli.solvers import compiled, memo

    old = os.environ.get("RAMPC_CACHE_DIR")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["RAMPC_CACHE_DIR"] = tmp
        try:
            for name, changes in (("compile", {}), ("from cache", {}), ("interpreted", {"jit": False})):
                compiled._LOADED.clear()
                memo._MEMO.clear()
                t0 = time.perf_counter()
                build(scenario(base, changes))
                out[name] = time.perf_counter() - t0
        finally:
            if old is None:
                os.environ.pop("RAMPC_CACHE_DIR", None)
            else:
                os.environ["RAMPC_CACHE_DIR"] = old
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2, help="closed-loop seeds per solver")
    ap.add_argument("--json", action="store_true", help="print the result as JSON only")
    args = ap.parse_args(argv)
    base = yaml.safe_load(SCENARIO.read_text())
    result = {"build_s": build_times(base)}
    with tempfile.TemporaryDirectory() as tmp:
        for name, changes in CONFIGS.items():
            cl = closed_loop_metrics(base, changes, args.repeats, Path(tmp) / str(len(result)))
            for rows in cl.values():
                for r in rows:
                    r.pop("run_dir")
            result[name] = {"closed_loop": cl, "replay": replay(base, changes)}
    if args.json:
        print(json.dumps(result, indent=2))
        return result
    import os

    print(f"crane LAMPC, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}; closed loop: seeds 0..{args.repeats - 1}; "
          "replay: the SQP run's states (seed 0), solvers interleaved per state")
    b = result["build_s"]
    print(f"controller build (shipped): {b['compile']:.2f} s compiling the SQP (once per machine), "
          f"{b['from cache']:.2f} s from the cache, {b['interpreted']:.2f} s interpreted")
    for name, r in result.items():
        if name == "build_s":
            continue
        print(f"\n== {name}")
        for solver, rows in r["closed_loop"].items():
            c = np.array([x["total_cost"] for x in rows])
            fx = np.array([x["final_state_norm"] for x in rows])
            print(f"  closed loop {solver:5s}: total cost {', '.join(f'{v:.6f}' for v in c)}; final ‖x‖ "
                  f"{', '.join(f'{v:.5f}' for v in fx)}; fallbacks {sum(x['fallbacks'] for x in rows)}, "
                  f"IPOPT rescues {sum(x['rescues'] for x in rows)}, updates {sum(x['updates'] for x in rows)}")
        cs = np.array([x["total_cost"] for x in r["closed_loop"]["sqp"]])
        cn = np.array([x["total_cost"] for x in r["closed_loop"]["sqp interp."]])
        ci = np.array([x["total_cost"] for x in r["closed_loop"]["ipopt"]])
        print(f"  cost sqp/ipopt − 1: {', '.join(f'{v:+.2e}' for v in cs / ci - 1)}   (target |·| ≤ 1e-2); "
              f"compiled/interpreted − 1: {', '.join(f'{v:+.2e}' for v in cs / cn - 1)}")
        p = r["replay"]
        print(f"  replay: {p['steps']} steps (first left out), shortest interval {p['interval_min_ms']:.1f} ms, "
              f"plain IPOPT success {p['plain_success']}/{p['steps'] + 1}")
        print(f"  rampc sqp compiled: {p['jit']}" + (f" ({p['jit_note']})" if p["jit_note"] else ""))
        for k in ("rampc sqp", "sqp interp.", "rampc ipopt", "plain"):
            s = p[k]
            print(f"    {k:12s} median {s['median_ms']:6.3f} ms (CPU {s['cpu_median_ms']:6.3f})  p95 {s['p95_ms']:6.3f}  p99 {s['p99_ms']:6.3f}  "
                  f"max {s['max_ms']:6.3f}  inside Δt_0*: {s['fits_interval']:.1%}  p99 of step/Δt_0*: "
                  f"{s['p99_share_of_interval']:.3f}")
        print(f"  ratios of medians (same run): sqp/plain {p['ratio_sqp_vs_plain']:.3f} (target ≤ 0.35; "
              f"CPU {p['cpu_ratio_sqp_vs_plain']:.3f}), interpreted sqp/plain {p['ratio_interp_vs_plain']:.3f} "
              f"(CPU {p['cpu_ratio_interp_vs_plain']:.3f}), sqp/ipopt {p['ratio_sqp_vs_ipopt']:.3f}, "
              f"rampc-ipopt/plain {p['ratio_ipopt_vs_plain']:.3f}")
    return result


if __name__ == "__main__":
    main()
