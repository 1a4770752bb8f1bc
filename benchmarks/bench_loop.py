"""Benchmark of the closed-loop skeleton on scenarios/aircraft_nmpc.yaml (issue 2).

Reports, as medians over repeats (machines here are small and noisy):
- the per-update QP solve time (median, p95) and the whole controller.step;
- controller.step against a bare DAQP solve of the same condensed QP on the same measured
  states, interleaved state by state (issue 13): (a) ``daqp.Model.update`` + ``solve``
  with the QP data precomputed, (b) the minimal script — the QP data from the state
  (``f = F p``, the node bounds) + update + solve, (c) that script plus the numbers rampc
  logs per update (cost, predicted states, clipped input, time grid) by the same formulas:
  the floor for a step whose logs stay as they are; ratios of medians from this run;
- the loop's wall time against simulated time, with MCAP logging (×real time);
- start-up time: process start → first controller update (`rampc run` in a subprocess);
- logging overhead: the same loop with no sink / MCAP / MCAP + Rerun (.rrd), as ratios
  against the no-sink loop measured in the same process.

    python benchmarks/bench_loop.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.record.logger import LoggerClient  # noqa: E402
from rampc_cli.record.mcap_sink import McapSink  # noqa: E402
from rampc_cli.record.rerun_sink import RerunSink  # noqa: E402
from rampc_cli.record.sink import Fanout, NullSink, RunMeta  # noqa: E402
from rampc_cli.runner import StopFlag, build, closed_loop  # noqa: E402
from rampc_cli.runner.sinks import signal_info  # noqa: E402
from rampc_cli.scenario import Scenario  # noqa: E402

SCENARIO = ROOT / "scenarios" / "aircraft_nmpc.yaml"


def timed_loop(scn, make_sinks, tmp: Path):
    comp = build(scn)
    steps_times = []
    step = comp.controller.step

    def timed_step(t, y):
        t0 = time.perf_counter()
        cmd = step(t, y)
        steps_times.append(time.perf_counter() - t0)
        solve_times.append(cmd.info["/controller/solve_time"]["solve_time"])
        return cmd

    solve_times: list[float] = []
    comp.controller.step = timed_step
    fan = Fanout(make_sinks(tmp))
    fan.open(RunMeta("bench", scn.name, tmp, scn.resolved(), {}, signal_info(comp.plant)))
    for s in fan.sinks:  # as the runner does: the loop starts once the logger is up
        if hasattr(s, "wait_ready"):
            s.wait_ready()
    t0 = time.perf_counter()
    closed_loop(scn, comp, fan, StopFlag())
    wall = time.perf_counter() - t0  # the loop's own time; finishing the files comes after
    fan.close()
    return wall, np.array(solve_times), np.array(steps_times)


def step_vs_bare(scn, passes: int) -> dict:
    """controller.step and bare DAQP on the states of one closed loop, interleaved."""
    import daqp

    comp = build(scn)
    ts, ys = [], []
    step = comp.controller.step

    def rec(t, y):
        ts.append(t)
        ys.append(np.array(y, float))
        return step(t, y)

    comp.controller.step = rec
    closed_loop(scn, comp, NullSink(), StopFlag())
    ctrl = build(scn).controller
    qp = ctrl.solver
    BIG = 1e30
    m = qp.m
    Er, hi_r, lo_r = qp.E[qp.constrained_rows], qp.x_hi[qp.constrained_rows], qp.x_lo[qp.constrained_rows]
    tail = np.concatenate([np.zeros(qp.N * qp.n), ctrl.x_ref, ctrl.u_ref])

    def data(y):  # the minimal script's per-state work: the QP's data from the measurement
        p = np.concatenate([y, tail])
        Ep = Er @ p
        return (qp.F @ p, np.concatenate([qp.u_hi, np.minimum(hi_r - Ep, BIG)]),
                np.concatenate([qp.u_lo, np.maximum(lo_r - Ep, -BIG)]))

    Hh, Yh, G, E = 0.5 * qp.H, 0.5 * qp.Y, np.ascontiguousarray(qp.G), np.ascontiguousarray(qp.E)
    U_lo, U_hi, grid = ctrl._u_lo, ctrl._u_hi, ctrl._t_grid

    def logged(t, y, mdl):  # (c): (b) + what rampc logs, by the same formulas
        p = np.concatenate([y, tail])
        Ep = Er @ p
        f = qp.F @ p
        mdl.update(f=f, bupper=np.concatenate([qp.u_hi, np.minimum(hi_r - Ep, BIG)]),
                   blower=np.concatenate([qp.u_lo, np.maximum(lo_r - Ep, -BIG)]))
        U = mdl.solve()[0]
        cost = float(U @ Hh @ U + f @ U + p @ Yh @ p)
        x_pred = np.vstack([y, (G @ U + E @ p).reshape(qp.N, qp.n)])
        u_seq = U.reshape(qp.N, qp.m)
        return np.clip(u_seq[0], U_lo, U_hi), cost, x_pred, t + grid

    pre = [data(y) for y in ys]
    ma, mb, mc = daqp.Model(), daqp.Model(), daqp.Model()
    for mdl in (ma, mb, mc):
        mdl.setup(qp.H, pre[0][0], qp.A_ineq, pre[0][1], pre[0][2])
    t_step, t_a, t_b, t_c, t_log = [], [], [], [], []
    clock = time.perf_counter
    for _ in range(passes):
        ctrl.reset()
        for k, (t, y) in enumerate(zip(ts, ys)):
            t0 = clock()
            cmd = ctrl.step(t, y)
            t_step_k = clock() - t0
            dict(cmd.info.items())  # what the runner logs after applying u (NmpcInfo)
            t1 = clock()
            log_time = t1 - t0
            f, bh, bl = pre[k]
            ma.update(f=f, bupper=bh, blower=bl)
            ma.solve()
            t2 = clock()
            f, bh, bl = data(y)
            mb.update(f=f, bupper=bh, blower=bl)
            x = mb.solve()[0][:m]  # noqa: F841 — the input a script would apply
            t3 = clock()
            logged(t, y, mc)
            t4 = clock()
            if k:  # the first step (cold DAQP workspace) left out
                t_step.append(t_step_k)
                t_log.append(log_time)
                t_a.append(t2 - t1)
                t_b.append(t3 - t2)
                t_c.append(t4 - t3)
    med = {k: float(np.median(v)) for k, v in (("step", t_step), ("a", t_a), ("b", t_b), ("c", t_c),
                                                 ("logged", t_log))}
    return {"n": len(t_step), **{f"{k}_us": v * 1e6 for k, v in med.items()},
            "ratio_a": med["step"] / med["a"], "ratio_b": med["step"] / med["b"],
            "ratio_c": med["logged"] / med["c"], "ratio_logged_a": med["logged"] / med["a"]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    scn = Scenario.model_validate(yaml.safe_load(SCENARIO.read_text()))
    mcap = lambda d: ("mcap", {"path": str(d / "log.mcap"), "flush_interval": 0.5,  # noqa: E731
                               "compression": "zstd"})
    variants = {
        "no sink": lambda d: [NullSink()],
        "in-process mcap": lambda d: [McapSink(d / "log.mcap")],
        "in-process mcap+rerun": lambda d: [McapSink(d / "log.mcap"), RerunSink("save", d / "r.rrd")],
        "logger mcap": lambda d: [LoggerClient([mcap(d)], 0.05)],
        "logger mcap+rerun": lambda d: [LoggerClient([mcap(d), ("rerun", {"mode": "save",
                                                     "rrd_path": str(d / "r.rrd")})], 0.05)],
    }
    walls = {k: [] for k in variants}
    solves, steps = [], []
    with tempfile.TemporaryDirectory() as tmp:
        timed_loop(scn, variants["in-process mcap"], Path(tmp))  # warm-up: imports, CasADi
        for r in range(args.repeats):
            for name, make in variants.items():  # interleaved, so drift hits all alike
                d = Path(tmp) / f"{name}-{r}".replace("+", "_").replace("(", "").replace(")", "")
                d.mkdir()
                wall, st, stp = timed_loop(scn, make, d)
                walls[name].append(wall)
                if name == "no sink":
                    solves.append(st)
                    steps.append(stp)
        startups = []
        for _ in range(args.repeats):
            out = subprocess.run([sys.executable, "-m", "rampc_cli", "run", str(SCENARIO), "--out",
                                  tmp, "--rerun", "off", "--quiet"], capture_output=True, text=True,
                                 check=True)
            manifest = json.loads((Path(out.stdout.strip().splitlines()[-1]) / "manifest.json").read_text())
            startups.append(manifest["startup_s"])
    sb = step_vs_bare(scn, args.repeats)
    solves, steps = np.concatenate(solves), np.concatenate(steps)
    base = np.median(walls["no sink"])
    print(f"scenario: {SCENARIO.name}, {scn.duration:g} s simulated, {len(solves) // args.repeats} "
          f"updates per run, {args.repeats} repeats")
    print(f"QP solve per update      median {np.median(solves) * 1e3:.4f} ms   p95 "
          f"{np.percentile(solves, 95) * 1e3:.4f} ms   (target median ≤ 0.2 ms)")
    print(f"controller.step          median {np.median(steps) * 1e3:.4f} ms   p95 "
          f"{np.percentile(steps, 95) * 1e3:.4f} ms")
    import os

    print(f"same QP, same states, interleaved ({sb['n']} steps, {os.cpu_count()} cores): controller.step "
          f"{sb['step_us']:.1f} µs; bare DAQP update+solve {sb['a_us']:.1f} µs → ×{sb['ratio_a']:.2f} "
          f"(target ≤ 2); minimal script (QP data from y + update + solve) {sb['b_us']:.1f} µs → "
          f"×{sb['ratio_b']:.2f}")
    print(f"  step + its logged signals made (cost, prediction: after u is applied) {sb['logged_us']:.1f} µs "
          f"→ ×{sb['ratio_logged_a']:.2f} bare DAQP; against the minimal script + what rampc logs by "
          f"the same formulas {sb['c_us']:.1f} µs → ×{sb['ratio_c']:.2f}")
    for name, w in walls.items():
        med = np.median(w)
        print(f"loop {name:<22}  wall median {med * 1e3:8.2f} ms   {scn.duration / med:7.1f}× real "
              f"time   overhead ×{med / base:.3f} vs no sink")
    print(f"start-up (process start → first update): median {np.median(startups):.3f} s "
          f"(min {min(startups):.3f}, max {max(startups):.3f})")
    print("targets: loop with MCAP ≥ 20× real time; logging overhead ≤ 1.1×. The runner uses the")
    print("logger process; its wall time excludes the logger finishing the files after the loop.")


if __name__ == "__main__":
    main()
