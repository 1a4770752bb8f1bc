"""rampc next to do-mpc on do-mpc's own CSTR example (issue 22 item 5).

The plant is ``scenarios/cstr_nmpc.yaml`` (do-mpc's examples/CSTR model written as an ``ode``
plant). do-mpc (PyPI ``do-mpc``, an optional import: skipped with a message when missing)
gets the *same* model — the rampc plant's CasADi ``f`` called on do-mpc's symbols — with the
same bounds X, U, x0, horizon (N = 20), sampling time (0.005 h) and cost: stage
``t_step·L(x, u)`` (the rectangle rule of rampc's ``∫L dt``), terminal ``V_f``, no input-change
term. do-mpc discretises by orthogonal collocation (Radau, degree 2, its default), rampc by
RK4 (the scenario's substeps). Both loops are fed the same states by the same simulator
(SciPy DOP853, rtol 1e-10, the input held over each period) for ``--steps`` periods.

The two loops run in lockstep, one period of each in turn, so that machine load falls on
both alike. Printed, from one run: the closed-loop cost ratio rampc / do-mpc (both ``∫L dt + V_f(x_end)``
integrated along the simulated trajectory), the largest state difference along the
trajectory relative to the state range (``max |x_rampc − x_dompc| / (x_max − x_min)`` over
states and samples), and the per-step wall ratio (median controller call, rampc / do-mpc; also the CPU-time
ratio, steadier on a loaded machine).

    .venv/bin/python benchmarks/peer_dompc_cstr.py            # 50 steps (do-mpc main.py)
    .venv/bin/python benchmarks/peer_dompc_cstr.py --steps 10
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def simulate(plant, x, u, dt):
    """x(t + dt) and ∫L over the period from the plant's f, u held (DOP853, tight tolerances)."""
    from scipy.integrate import solve_ivp

    sol = solve_ivp(lambda _t, z: plant.f_numpy(z, u), (0.0, dt), x, method="DOP853",
                    rtol=1e-10, atol=1e-10, dense_output=True)
    return sol.y[:, -1], sol.sol


def lockstep(steps_fns, plant, x0, dt, steps, cost):
    """Run the closed loops ``step(x) -> u`` side by side for ``steps`` periods, one period of
    each in turn (so machine load falls on all alike): per loop the states (steps+1, n), the
    cost and the wall and CPU (process) time of each controller call."""
    from scipy.integrate import simpson

    loops = [{"x": np.asarray(x0, float), "xs": [np.asarray(x0, float)], "wall": [], "cpu": [],
              "J": 0.0} for _ in steps_fns]
    ts = np.linspace(0.0, dt, 21)
    for _ in range(steps):
        for step, lp in zip(steps_fns, loops):
            x = lp["x"]
            c0, t0 = time.process_time(), time.perf_counter()
            u = np.asarray(step(x), float).reshape(-1)
            lp["wall"].append(time.perf_counter() - t0)
            lp["cpu"].append(time.process_time() - c0)
            x_next, dense = simulate(plant, x, u, dt)
            lp["J"] += simpson([cost.stage(dense(t), u) for t in ts], x=ts)
            lp["x"] = x_next
            lp["xs"].append(x_next)
    return [(np.array(lp["xs"]), lp["J"] + cost.terminal(lp["x"]), np.array(lp["wall"]), np.array(lp["cpu"]))
            for lp in loops]


class Cost:
    def __init__(self, cfg, n, m):
        Q, R = cfg.matrices(n, m)
        self.Q, self.R = np.asarray(Q), np.asarray(R)
        self.P = np.asarray(cfg.terminal_matrix(n)) if hasattr(cfg, "terminal_matrix") else np.diag(cfg.P)
        self.xr, self.ur = cfg.references(n, m)

    def stage(self, x, u):
        dx, du = x - self.xr, u - self.ur
        return float(dx @ self.Q @ dx + du @ self.R @ du)

    def terminal(self, x):
        dx = x - self.xr
        return float(dx @ self.P @ dx)


def dompc_controller(do_mpc, ca, plant, cfg, N, dt, cost):
    model = do_mpc.model.Model("continuous", "SX")
    x = ca.vertcat(*[model.set_variable("_x", name) for name in plant.state_names])
    u = ca.vertcat(*[model.set_variable("_u", name) for name in plant.input_names])
    rhs = plant.f(x, u)
    for i, name in enumerate(plant.state_names):
        model.set_rhs(name, rhs[i])
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = N
    mpc.settings.t_step = dt
    mpc.settings.n_robust = 0
    mpc.settings.store_full_solution = False
    mpc.settings.supress_ipopt_output()
    x = ca.vertcat(*[model.x[name] for name in plant.state_names])  # the set-up model's symbols
    u = ca.vertcat(*[model.u[name] for name in plant.input_names])
    Q, R, P = ca.DM(cost.Q), ca.DM(cost.R), ca.DM(cost.P)
    dx, du = x - ca.DM(cost.xr), u - ca.DM(cost.ur)
    mpc.set_objective(lterm=dt * (ca.bilin(Q, dx, dx) + ca.bilin(R, du, du)), mterm=ca.bilin(P, dx, dx))
    mpc.set_rterm(**{name: 0.0 for name in plant.input_names})
    for i, name in enumerate(plant.state_names):
        mpc.bounds["lower", "_x", name] = plant.X.lower[i]
        mpc.bounds["upper", "_x", name] = plant.X.upper[i]
    for j, name in enumerate(plant.input_names):
        mpc.bounds["lower", "_u", name] = plant.U.lower[j]
        mpc.bounds["upper", "_u", name] = plant.U.upper[j]
    mpc.setup()
    return mpc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=50, help="closed-loop periods (do-mpc main.py: 50)")
    args = ap.parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # do-mpc warns about its optional features
            import do_mpc
    except ImportError:
        print("skipped: do-mpc is not installed (pip install do-mpc) — this benchmark compares against it")
        return 0
    import casadi as ca

    from rampc_cli.runner import build
    from rampc_cli.scenario import load_scenario

    scn = load_scenario(str(ROOT / "scenarios" / "cstr_nmpc.yaml"))
    comp = build(scn)
    plant, ctrl = comp.plant, comp.controller
    c = scn.controller
    dt, N = c.period, round(c.horizon / c.period)
    cost = Cost(c.cost, plant.n, plant.m)
    x0 = np.asarray(scn.plant.x0, float)

    ctrl.reset(0)
    clock = {"t": 0.0}

    iters = []

    def rampc_step(x):
        cmd = ctrl.step(clock["t"], x)
        clock["t"] += dt
        iters.append(cmd.info["/controller/status"]["iterations"])
        return cmd.u

    mpc = dompc_controller(do_mpc, ca, plant, c, N, dt, cost)
    mpc.x0 = x0.reshape(-1, 1)
    mpc.set_initial_guess()

    def dompc_step(x):
        return mpc.make_step(x.reshape(-1, 1))

    (xr, Jr, wr, cr), (xd, Jd, wd, cd) = lockstep([rampc_step, dompc_step], plant, x0, dt, args.steps, cost)
    span = plant.X.upper - plant.X.lower
    diff = np.abs(xr - xd) / span
    k, i = np.unravel_index(np.argmax(diff), diff.shape)
    print(f"do-mpc {do_mpc.__version__}, casadi {ca.__version__}; CSTR, {args.steps} steps of "
          f"{dt} h, N = {N}, x0 = {x0.tolist()}")
    print(f"closed-loop cost  rampc {Jr:.6g}   do-mpc {Jd:.6g}   ratio rampc/do-mpc {Jr / Jd:.4f}")
    print(f"largest state difference {100 * diff.max():.3f} % of the range "
          f"({plant.state_names[i]} at step {k}: {xr[k, i]:.4f} vs {xd[k, i]:.4f})")
    print(f"per step (median wall)  rampc {1e3 * np.median(wr):.1f} ms   do-mpc "
          f"{1e3 * np.median(wd):.1f} ms   ratio {np.median(wr) / np.median(wd):.3f}   (target ≤ 0.5)")
    print(f"per step (median CPU)   rampc {1e3 * np.median(cr):.1f} ms   do-mpc "
          f"{1e3 * np.median(cd):.1f} ms   ratio {np.median(cr) / np.median(cd):.3f}")
    print(f"rampc IPOPT iterations per step: median {np.median(iters):.0f} (max {max(iters)}); "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"final C_b  rampc {xr[-1, 1]:.4f}   do-mpc {xd[-1, 1]:.4f}   (target 0.6)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
