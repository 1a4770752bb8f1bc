"""Benchmark: the nonlinear min-max NLP of ``poly2_ampc`` / ``poly2_minmax`` (issue 15, item 4).

The closed loop of the scenario is run once to record the states and the uncertainty sets
of every re-plan; then, on those same problems, interleaved update by update:

- ``warm``: :class:`~rampc_cli.solvers.minmax_nlp.MinmaxNLP` as shipped (IPOPT warm-started
  from the shifted solution *and* its multipliers, ``scenario_nlp.WARM_OPTIONS``);
- ``primal``: the same NLP warm-started from the shifted solution only (IPOPT's default
  initialisation of the multipliers and barrier).

Reported per update: IPOPT time of all solves of the update (median, p95), IPOPT iterations
(median), solves per update, and the ratio of the medians from this run; the cost of both
(they solve the same NLPs: equal to IPOPT's tolerance). Machines here have 2 cores.

    python benchmarks/bench_minmax_nlp.py [--scenario poly2_ampc] [--repeats 1]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.record.sink import NullSink  # noqa: E402
from rampc_cli.runner import StopFlag, build, closed_loop  # noqa: E402
from rampc_cli.scenario import Scenario  # noqa: E402


def record(scn):
    """The (x̄, sets) of every re-plan of one closed loop."""
    comp = build(scn)
    solver = comp.controller.solver
    calls = []
    inner = solver.solve

    def rec(x0, **kw):
        calls.append((np.array(x0, float), kw.get("sets")))
        return inner(x0, **kw)

    solver.solve = rec
    closed_loop(scn, comp, NullSink(), StopFlag())
    comp.backend.close()
    return calls


def primal_only(solver):
    """Make ``solver`` (a MinmaxNLP) warm-start from the primal point only."""
    import casadi as ca

    core = solver.nlp
    core.solver = ca.nlpsol("primal", "ipopt", core._nlp, core._options)
    core._cold = core.solver
    forget = core.solve

    def solve(*a, **kw):
        core._lam = None
        return forget(*a, **kw)

    core.solve = solve


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="poly2_ampc")
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args(argv)
    scn = Scenario.model_validate(yaml.safe_load((ROOT / "scenarios" / f"{args.scenario}.yaml").read_text()))
    calls = record(scn)
    print(f"{args.scenario}: {len(calls)} re-plans, {args.repeats} repeat(s), {os.cpu_count()} cores")
    stats = {k: {"t": [], "it": [], "solves": [], "cost": []} for k in ("warm", "primal")}
    for _ in range(args.repeats):
        solvers = {"warm": build(scn).controller.solver, "primal": build(scn).controller.solver}
        primal_only(solvers["primal"])
        ctrl = scn.controller
        xr, ur = ctrl.cost.references(len(calls[0][0]), solvers["warm"].m)
        for x0, sets in calls:
            for k, s in solvers.items():
                r = s.solve(x0, x_ref=xr, u_ref=ur, sets=sets)
                st = stats[k]
                st["t"].append(r.solve_time)
                st["it"].append(r.iterations)
                st["solves"].append(s.last["solves"])
                st["cost"].append(r.cost)
    print(f"{'start':<8} {'median ms':>10} {'p95 ms':>8} {'iters med':>10} {'solves/upd':>11} {'Σ cost':>10}")
    for k, st in stats.items():
        t = np.array(st["t"]) * 1e3
        print(f"{k:<8} {np.median(t):>10.2f} {np.percentile(t, 95):>8.2f} {np.median(st['it']):>10.0f} "
              f"{np.mean(st['solves']):>11.2f} {np.sum(st['cost']):>10.4f}")
    ratio = np.median(stats["warm"]["t"]) / np.median(stats["primal"]["t"])
    print(f"warm / primal median time: {ratio:.2f}")


if __name__ == "__main__":
    main()
