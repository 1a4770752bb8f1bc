"""Nominal MPC against independent truth: LQR, the NLP transcription, closed-loop behaviour."""

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from conftest import SCENARIOS
from rampc_cli.controllers.nmpc import NmpcConfig
from rampc_cli.plants.aircraft import AircraftConfig
from rampc_cli.solvers.ocp import ExactDiscretisation

PLANT = AircraftConfig(x0=[1.0, 1.0]).build()
Q, R, DT = np.eye(2), np.diag([0.01]), 0.1


def unconstrained(**kw):
    return NmpcConfig(horizon=1.5, period=DT, cost=dict(Q=[1, 1], R=[0.01], P="riccati"),
                      state_constraints=False, input_constraints=False, terminal_set="none", **kw)


def test_exact_discretisation_matches_numerical_integration():
    """Ad, Bd, Ed and the Van Loan cost integral against an ODE solver on one interval."""
    d = ExactDiscretisation.build(PLANT.A, PLANT.B, Q, DT)
    x0, u, w = np.array([0.7, -0.3]), np.array([0.4]), np.array([0.2, -0.1])
    xr = np.array([0.5, 0.25])

    def rhs(t, s):
        x = s[:2]
        dx = PLANT.A @ x + PLANT.B @ u + w
        return [*dx, (x - xr) @ Q @ (x - xr)]

    sol = solve_ivp(rhs, (0, DT), [*x0, 0.0], rtol=1e-12, atol=1e-14)
    z = np.concatenate([x0, u, w])
    assert np.allclose(d.Ad @ x0 + d.Bd @ u + d.Ed @ w, sol.y[:2, -1], atol=1e-11)
    exact = z @ d.M @ z - 2 * xr @ Q @ d.S @ z + DT * xr @ Q @ xr
    assert exact == pytest.approx(sol.y[2, -1], rel=1e-9)


def test_unconstrained_nmpc_with_riccati_terminal_cost_is_lqr():
    d = ExactDiscretisation.build(PLANT.A, PLANT.B, Q, DT)
    Qd, Rd, Nd = d.lqr_weights(R, DT)
    P = sla.solve_discrete_are(d.Ad, d.Bd, Qd, Rd, s=Nd)
    K = np.linalg.solve(Rd + d.Bd.T @ P @ d.Bd, d.Bd.T @ P @ d.Ad + Nd.T)
    ctrl = unconstrained().build(PLANT)
    rng = np.random.default_rng(1)
    for x in rng.uniform(-2, 2, size=(20, 2)):
        cmd = ctrl.step(0.0, x)
        assert np.allclose(cmd.u, -K @ x, atol=1e-9)
        # the finite-horizon optimum equals the infinite-horizon cost-to-go xᵀPx
        assert cmd.info["/controller/cost"]["cost"] == pytest.approx(x @ P @ x, rel=1e-8)


def test_nlp_transcription_agrees_with_exact_qp():
    """Multiple shooting + RK4 (IPOPT) against the exact condensed QP (DAQP), constrained."""
    cfg = NmpcConfig(horizon=1.5, period=DT, cost=dict(Q=[1, 1], R=[0.01], P=[1, 1]))
    qp = cfg.build(PLANT)
    nlp = cfg.model_copy(update={"solver": "nlp", "substeps": 8}).build(PLANT)
    for x in ([1.5, 1.5], [-1.0, 0.5], [0.2, -1.9]):
        a, b = qp.step(0.0, np.array(x)), nlp.step(0.0, np.array(x))
        assert a.info["/controller/status"]["path"] == "qp"
        assert b.info["/controller/status"]["path"] == "nlp"
        assert np.allclose(a.info["/controller/prediction"]["u"],
                           b.info["/controller/prediction"]["u"], atol=1e-5)
        assert a.info["/controller/cost"]["cost"] == pytest.approx(
            b.info["/controller/cost"]["cost"], rel=1e-6)


def test_infeasible_solve_falls_back_to_shifted_plan():
    """With hard constraints (``soft_constraints: null``) a failed solve applies the shifted plan."""
    cfg = NmpcConfig(horizon=1.5, period=DT, cost=dict(Q=[1, 1], R=[0.01], P=[1, 1]),
                     soft_constraints=None)
    ctrl = cfg.build(PLANT)
    first = ctrl.step(0.0, np.array([0.5, 0.5]))
    plan = np.asarray(first.info["/controller/prediction"]["u"])
    # far outside X with |u| ≤ 2: no input keeps x(δ) in X, the QP is infeasible
    second = ctrl.step(0.2, np.array([40.0, -40.0]))
    status = second.info["/controller/status"]
    assert not status["success"] and status["path"] == "shifted_fallback"
    assert np.allclose(second.u, plan[2])
    assert second.events and second.events[0][0] == "warning"


def test_warm_start_keeps_the_horizon_shapes_however_old_the_plan():
    """issue 16: a plan more than N+1 steps old made the NLP warm start longer than the
    horizon (CasADi: "Input 0 (x0) has mismatching shape")."""
    from rampc_cli.interfaces import SolvePath, SolveResult
    from rampc_cli.scenario import load_scenario

    scn = load_scenario(str(SCENARIOS / "crane_nmpc.yaml"))
    ctrl = scn.controller.build(scn.plant.build())
    N, n, m = ctrl.N, ctrl.plant.n, ctrl.plant.m
    x_prev = np.arange((N + 1) * n, dtype=float).reshape(N + 1, n)
    u_prev = np.arange(N * m, dtype=float).reshape(N, m)
    for age in (0, 1, N - 1, N, N + 1, N + 2, 5 * N):
        ctrl._plan = (0.0, SolveResult(u_seq=u_prev, x_pred=x_prev, cost=0.0, success=True, status="optimal",
                                       iterations=1, solve_time=0.0, path=SolvePath.NLP))
        x, u = ctrl.shifted(age * ctrl.dt)
        assert x.shape == (N + 1, n) and u.shape == (N, m), age
        k = min(age, N)
        assert np.array_equal(x[: N + 1 - k], x_prev[k:]) and np.all(x[N + 1 - k:] == x_prev[-1])
    ctrl._plan = (0.0, SolveResult(u_seq=u_prev, x_pred=x_prev, cost=0.0, success=True, status="optimal",
                                   iterations=1, solve_time=0.0, path=SolvePath.NLP))
    ctrl.plan(5 * N * ctrl.dt, np.asarray(scn.plant.x0, float))  # solves from the aged warm start


def test_nominal_mpc_never_applies_an_infeasible_iterate(tmp_path):
    """issue 15: on aircraft_nmpc_tracking the hard QP is infeasible at times; the applied input
    is then the ℓ1-softened optimum (path 'soft', logged as relaxed, with an event), never
    DAQP's infeasible iterate, and every applied u lies in U."""
    from rampc_cli.record.mcap_read import read_mcap
    from rampc_cli.runner import execute
    from rampc_cli.scenario import load_scenario

    scn = load_scenario(str(SCENARIOS / "aircraft_nmpc_tracking.yaml"))
    out = execute(scn, tmp_path, rerun="off", logger="inline")
    assert out.status == "completed"
    log = read_mcap(out.run_dir.mcap)
    status = log.messages["/controller/status"]
    paths = [s["path"] for s in status]
    soft = [s for s in status if s["path"] == "soft"]
    assert soft and set(paths) <= {"qp", "soft"}  # relaxed somewhere, never a raw iterate
    assert all(s["relaxed"] and s["slack"] > 0 for s in soft)
    warnings = [e for e in log.messages["/controller/event"] if "ℓ1-softened" in e["message"]]
    assert len(warnings) == len(soft)
    _, u = log.series("/plant/u", "u")
    assert np.all(np.abs(u) <= 2.0 + 1e-9)
    assert out.metrics["relaxed"] == len(soft) and out.metrics["fallbacks"] == 0
    # the hard variant: the same scenario without softening falls back instead
    hard = load_scenario(str(SCENARIOS / "aircraft_nmpc_tracking.yaml"),
                         ["controller.soft_constraints=null"])
    out_h = execute(hard, tmp_path, rerun="off", logger="inline")
    assert out_h.metrics["relaxed"] == 0 and out_h.metrics["fallbacks"] > 0


def test_primal_dual_warm_start_reaches_the_same_plans_in_fewer_iterations():
    """do-mpc's CSTR (scenarios/cstr_nmpc.yaml), ten periods: the NLP warm-started from the
    shifted plan and its shifted multipliers and the one started from the plan only solve the
    same problems (the same states, fed to both) to the same optimal costs, with fewer IPOPT
    iterations in all."""
    from rampc_cli.scenario import load_scenario

    scn = load_scenario(str(SCENARIOS / "cstr_nmpc.yaml"))
    plant = scn.plant.build()
    fast = scn.controller.build(plant)
    slow = scn.controller.model_copy(update={"nlp_warm_start": "primal"}).build(plant)
    assert fast.solver.warm_duals and not slow.solver.warm_duals
    x, dt, iters = np.asarray(scn.plant.x0, float), scn.controller.period, {"fast": 0, "slow": 0}
    for k in range(10):
        a, b = fast.step(k * dt, x), slow.step(k * dt, x)
        for name, cmd in (("fast", a), ("slow", b)):
            assert cmd.info["/controller/status"]["path"] == "nlp"
            iters[name] += cmd.info["/controller/status"]["iterations"]
        # the same optimum to IPOPT's tolerance (tol 1e-8 on a cost of ~1e-4: a few 1e-8 apart)
        assert a.info["/controller/cost"]["cost"] == pytest.approx(b.info["/controller/cost"]["cost"], rel=1e-3)
        x = solve_ivp(lambda _t, z, u=a.u: plant.f_numpy(z, u), (0.0, dt), x, rtol=1e-10, atol=1e-10).y[:, -1]
    assert iters["fast"] < 0.6 * iters["slow"], iters
