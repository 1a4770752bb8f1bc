"""AMPC and min-max MPC (Yang 2021 Ch. 2): bounds, estimator, set geometry, min-max QP and
closed-loop properties of the shipped aircraft scenarios, read back from their MCAP logs."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from click.testing import CliRunner
from pydantic import ValidationError
from scipy.integrate import simpson, solve_ivp

from conftest import load
from conftest import run_logged as run
from rampc_cli.backends.disturbances import build_disturbance
from rampc_cli.controllers.estimators import PiecewiseConstantEstimator
from rampc_cli.controllers.nmpc import NmpcConfig
from rampc_cli.controllers.uncertainty import (
    Ball,
    Bounds,
    DeltaConstants,
    PlantConstants,
    gamma,
    intersection_ball,
    lens_ball,
    upsilon,
)
from rampc_cli.plants.aircraft import AircraftConfig
from rampc_cli.scenario import Scenario
from rampc_cli.solvers.minmax import MinmaxQP, tube_coefficients, unit_directions
from rampc_cli.solvers.qp import CondensedQP

SQ2 = math.sqrt(2.0)
W = 0.4 * math.pi
AMPC_RUNS = ["aircraft_ampc", "aircraft_ampc_statedep", "aircraft_ampc_tracking"]



def plant():
    return AircraftConfig(x0=[1.0, 1.0]).build()


def aircraft_spec(**cost):
    cfg = NmpcConfig(horizon=1.5, period=0.1,
                     cost=cost or {"Q": [1, 1], "R": [0.01], "P": [1, 1]})
    return cfg.ocp_spec(plant())


# --------------------------------------------------------------------------- bounds


def test_upsilon_and_gamma_against_hand_computed_values():
    # a = 1, T_s = 0.01: e^{0.01} = 1.010050167084168 ⇒ Υ = 1/0.010050167084168
    assert upsilon(1.0, 0.01) == pytest.approx(99.50083326, rel=1e-9)
    # a = 20, T_s = 0.005: e^{0.1} − 1 = 0.1051709181 ⇒ Υ = 20/0.1051709181 = 190.166639
    assert upsilon(20.0, 0.005) == pytest.approx(190.166639, rel=1e-8)
    assert upsilon(1e-9, 0.01) == pytest.approx(100.0, rel=1e-6)  # a → 0: Υ → 1/T_s
    # scenario (a): r = √2·0.4π = 1.7771531753, θ = √2, a = 1, T_s = 0.01:
    # 2 r T_s = 0.0355430635, (1 − e^{−0.01}) θ = 0.0099501663·1.4142135624 = 0.0140716601
    assert gamma(1.7771531753, SQ2, 1.0, 0.01) == pytest.approx(0.0496147236, rel=1e-9)
    assert gamma(2.0, 1.0, 1e-12, 0.01) == pytest.approx(0.04, rel=1e-9)  # a → 0: 2 r T_s


def test_bounds_of_scenario_a_and_b():
    pc = PlantConstants.from_plant(plant())
    assert pc.X_bar == pytest.approx(2 * SQ2) and pc.U_bar == 2.0
    # F̄ = max over the vertices of X × U of ‖Ax + Bu‖; no grid point of the box beats it
    A, B = plant().A, plant().B
    g = np.linspace(-2, 2, 21)
    grid_max = max(np.linalg.norm(A @ [a, b] + B[:, 0] * u) for a in g for b in g for u in g)
    assert grid_max <= pc.F_bar + 1e-12 and pc.F_bar == pytest.approx(4.807014208, rel=1e-9)
    ba = Bounds.compute(DeltaConstants(0, SQ2 * W, SQ2, 0, SQ2 * W, 0, 0), pc, 1.0, 0.01)
    assert ba.theta == pytest.approx(SQ2) and ba.r == pytest.approx(SQ2 * W)
    assert ba.xi == pytest.approx(1.5313 * 2 + SQ2)
    # l_Δ = 0: φ is linear, γ + l_t τ
    assert ba.phi(0.7, 0.5) == pytest.approx(ba.gamma + SQ2 * W * 0.5)
    nM = np.linalg.norm([[0.3, 0.1], [0, -0.2]], 2)
    bb = Bounds.compute(DeltaConstants(nM, 0.2 * SQ2 * W, 0.2 * SQ2, 0, 0.2 * SQ2 * W, 0, nM),
                        pc, 1.0, 0.01)
    assert bb.theta == pytest.approx(nM * 2 * SQ2 + 0.2 * SQ2)
    assert bb.r == pytest.approx(0.2 * SQ2 * W + nM * (pc.F_bar + bb.theta))
    L = pc.l_x + nM
    xk, tau = 0.3, 0.4
    assert bb.phi(xk, tau) == pytest.approx(
        bb.gamma + nM * (xk + bb.xi / L) * (math.exp(L * tau) - 1) + 0.2 * SQ2 * W * tau)


# --------------------------------------------------------------------------- set geometry


def sample_intersection(balls, rng, k=4000):
    """Points of ∩ balls by rejection sampling inside the smallest input ball."""
    small = min(balls, key=lambda b: b.radius)
    n = len(small.centre)
    d = rng.normal(size=(k, n))
    d /= np.linalg.norm(d, axis=1)[:, None]
    pts = small.centre + d * small.radius * rng.uniform(size=(k, 1)) ** (1 / n)
    inside = np.all([b.contains(pts, tol=0) for b in balls], axis=0)
    # also points on the boundary circle of the lens (the extreme ones)
    return pts[inside]


@pytest.mark.parametrize("n", [2, 3])
def test_outer_ball_contains_every_intersection_point(n):
    rng = np.random.default_rng(1)
    hits = 0
    for _ in range(300):
        balls = [Ball(rng.normal(size=n) * rng.uniform(0, 1.5), rng.uniform(0.1, 2.0))
                 for _ in range(3)]
        pts = sample_intersection(balls, rng)
        out, _ = intersection_ball(balls[0], balls[1:])
        if len(pts):
            hits += 1
            assert np.all(np.linalg.norm(pts - out.centre, axis=1) <= out.radius + 1e-12)
            assert out.radius <= min(b.radius for b in balls) + 1e-12
    assert hits > 100


def test_lens_ball_is_the_smallest_enclosing_ball_in_closed_form():
    # two unit balls at distance 1: lens circle radius √(1 − 1/4), centre at the midpoint
    b, _ = lens_ball(Ball(np.zeros(2), 1.0), Ball(np.array([1.0, 0.0]), 1.0))
    assert b.radius == pytest.approx(math.sqrt(0.75)) and np.allclose(b.centre, [0.5, 0])
    # containment: the smaller ball itself
    b, _ = lens_ball(Ball(np.zeros(2), 2.0), Ball(np.array([0.5, 0.0]), 1.0))
    assert b.radius == 1.0 and np.allclose(b.centre, [0.5, 0])
    # radical plane beyond c1 (a < 0): the lens holds a great disc of B1, so B1 is the answer
    b, _ = lens_ball(Ball(np.zeros(2), 1.0), Ball(np.array([1.2, 0.0]), 1.9))
    assert b.radius == 1.0 and np.allclose(b.centre, 0)
    # disjoint balls: no intersection; the chain returns Ω and reports the gap
    assert lens_ball(Ball(np.zeros(2), 1.0), Ball(np.array([3.0, 0.0]), 1.0))[0] is None
    out, gaps = intersection_ball(Ball(np.zeros(2), 1.0), [Ball(np.array([3.0, 0]), 1.0)])
    assert out.radius == 1.0 and gaps and gaps[0] == pytest.approx(1.0)


# --------------------------------------------------------------------------- estimator


def simulate_samples(p, delta, u_of_i, T_s, steps, x0):
    A, B = p.A, p.B
    xs, x = [np.asarray(x0, float)], np.asarray(x0, float)
    for i in range(steps):
        u = u_of_i(i)
        sol = solve_ivp(lambda t, z, u=u: A @ z + B @ u + delta(t, z), (i * T_s, (i + 1) * T_s),
                        x, rtol=1e-11, atol=1e-13, method="DOP853")
        x = sol.y[:, -1]
        xs.append(x)
    return np.array(xs)


def test_estimator_is_deadbeat_and_exact_for_constant_delta():
    p, T_s, a = plant(), 0.01, 3.0
    d = np.array([0.7, -0.4])
    xs = simulate_samples(p, lambda t, x: d, lambda i: np.array([math.sin(i / 7)]), T_s, 40,
                          [1.0, -0.5])
    est = PiecewiseConstantEstimator(p, a, T_s, "exact")
    for i, x in enumerate(xs):
        e = est.update(i * T_s, x, None if i == 0 else np.array([math.sin((i - 1) / 7)]))
        if i >= 1:  # (2.12): σ̂ = e^{−aT_s} Δ exactly when Δ is constant over the sample
            assert np.allclose(e.sigma_hat, math.exp(-a * T_s) * d, atol=1e-8)
            assert np.allclose(e.x_tilde, -(1 - math.exp(-a * T_s)) / a * d, atol=1e-10)


def test_estimator_rk4_path_agrees_and_lemma1_holds_open_loop():
    p, T_s, a = plant(), 0.01, 1.0
    scn = Scenario.model_validate(load("aircraft_ampc_statedep"))
    delta = build_disturbance(scn.disturbance, 2)
    steps = 300
    xs = simulate_samples(p, delta, lambda i: np.array([0.8 * math.cos(i / 30)]), T_s, steps,
                          [1.0, 1.0])
    ex = PiecewiseConstantEstimator(p, a, T_s, "exact")
    rk = PiecewiseConstantEstimator(p, a, T_s, "rk4", substeps=4)
    b = Bounds.compute(scn.controller.uncertainty.constants(), PlantConstants.from_plant(p), a, T_s)
    worst = 0.0
    for i, x in enumerate(xs):
        u = None if i == 0 else np.array([0.8 * math.cos((i - 1) / 30)])
        e1, e2 = ex.update(i * T_s, x, u), rk.update(i * T_s, x, u)
        assert np.allclose(e1.sigma_hat, e2.sigma_hat, atol=2e-3)
        if 1 <= i < steps:  # σ̂ held on [iT_s, (i+1)T_s): Δ at both ends of the sample
            for t, xx in ((i * T_s, x), ((i + 1) * T_s, xs[i + 1])):
                worst = max(worst, np.linalg.norm(delta(t, xx) - e1.sigma_hat))
    assert 0 < worst <= b.gamma


def test_estimator_refuses_an_irregular_sample():
    est = PiecewiseConstantEstimator(plant(), 1.0, 0.01)
    est.update(0.0, np.zeros(2))
    with pytest.raises(ValueError, match="T_s"):
        est.update(0.02, np.zeros(2), np.zeros(1))


# --------------------------------------------------------------------------- min-max QP


@pytest.mark.slow
def test_tube_coefficients_bound_the_condensed_E_blocks_and_are_attained():
    spec = aircraft_spec()
    qp = CondensedQP(spec)
    N, n, dt = spec.N, 2, spec.dt
    beta = tube_coefficients(spec.plant.A, dt, N)
    Ew = qp.E[:, n:n + N * n]
    for k in range(1, N + 1):
        for i in range(k):
            blk = Ew[(k - 1) * n:k * n, i * n:(i + 1) * n]
            # offsets held per interval: ‖row‖ ≤ ∫‖·‖ (time-varying offsets inside it)
            assert np.all(np.linalg.norm(blk, axis=1) <= beta[k - 1 - i] + 1e-12)
    # the time-varying worst case d(s) = ρ e^{Aᵀ(t_k − s)} e_l / ‖·‖ attains β exactly
    A, rho, k, l = spec.plant.A, 0.3, 7, 0
    from scipy.linalg import expm

    def d(s):
        v = expm(A.T * (k * dt - s))[:, l]
        return rho * v / np.linalg.norm(v)

    sol = solve_ivp(lambda t, x: A @ x + d(t), (0, k * dt), np.zeros(2), rtol=1e-11, atol=1e-13)
    assert sol.y[l, -1] == pytest.approx(rho * beta[:k, l].sum(), rel=1e-7)


def test_robust_set_constraints_hold_for_random_disturbances_in_the_balls():
    spec = aircraft_spec()
    mm = MinmaxQP(spec, constraints="set", soft=None, cuts=2)
    N, dt, A, B = spec.N, spec.dt, spec.plant.A, spec.plant.B
    rng = np.random.default_rng(3)
    centres = np.tile([0.3, -0.2], (N, 1))
    radii = np.minimum(0.05 + 0.6 * dt * np.arange(1, N + 1), 0.8)
    x0 = np.array([1.5, -1.2])
    res = mm.solve(x0, sets=(centres, radii))
    assert res.success and mm.last["violation"] == 0.0
    tau = mm.tube(radii)
    assert np.all(np.abs(res.x_pred[1:]) <= 2 - tau + 1e-9)  # centre inside the shrunk box
    worst = np.zeros(2)
    sub = 8
    for _trial in range(60):
        x = x0.copy()
        for i in range(N):
            u = res.u_seq[i]
            for _j in range(sub):  # piecewise-constant boundary points inside each interval
                v = rng.normal(size=2)
                w = centres[i] + radii[i] * v / np.linalg.norm(v)
                h = dt / sub
                sol = solve_ivp(lambda t, z, u=u, w=w: A @ z + B @ u + w, (0, h), x,
                                rtol=1e-10, atol=1e-12)
                x = sol.y[:, -1]
            worst = np.maximum(worst, np.abs(x))
    assert np.all(worst <= 2.0 + 1e-9)


def test_epigraph_qp_is_the_min_of_the_scenario_max():
    from scipy.optimize import minimize

    spec = aircraft_spec()
    spec.X, spec.Xf = None, None  # only U: compare with a generic NLP solver
    mm = MinmaxQP(spec, constraints="nominal", soft=None, cuts=0)
    qp = mm.base
    N = spec.N
    centres = np.tile([0.4, 0.4], (N, 1))
    radii = np.linspace(0.1, 1.0, N)
    x0 = np.array([0.8, -0.3])
    res = mm.solve(x0, sets=(centres, radii))
    U = res.u_seq.reshape(-1)
    Ws = [centres] + [centres + radii[:, None] * v for v in unit_directions(2)]
    ps = [qp.params(x0, None, None, Wj) for Wj in Ws]
    J = [mm.cost(U, p) for p in ps]
    assert res.cost == pytest.approx(max(J), rel=1e-6)  # the epigraph is tight
    cons = [{"type": "ineq", "fun": (lambda z, p=p: z[-1] - mm.cost(z[:-1], p))} for p in ps]
    z0 = np.concatenate([np.zeros(N), [max(mm.cost(np.zeros(N), p) for p in ps)]])
    ref = minimize(lambda z: z[-1], z0, constraints=cons, bounds=[(-2, 2)] * N + [(None, None)],
                   method="SLSQP", options={"ftol": 1e-12, "maxiter": 500})
    assert ref.success
    assert res.cost == pytest.approx(ref.fun, rel=1e-5)
    assert np.allclose(U, ref.x[:-1], atol=1e-3)


def test_minmax_qp_with_zero_radii_is_the_nominal_qp():
    spec = aircraft_spec()
    for mode in ("set", "scenarios", "nominal"):
        mm = MinmaxQP(spec, constraints=mode)
        r0 = CondensedQP(spec).solve(np.array([1.5, 1.0]))
        r1 = mm.solve(np.array([1.5, 1.0]), sets=(np.zeros((spec.N, 2)), np.zeros(spec.N)))
        assert np.allclose(r0.u_seq, r1.u_seq, atol=1e-9) and r1.cost == pytest.approx(r0.cost)


def test_minmax_with_omega_reports_the_structurally_infeasible_tube():
    spec = aircraft_spec()
    mm = MinmaxQP(spec, constraints="set", soft=None)
    bad = mm.empty_tube_nodes(np.full(spec.N, SQ2))
    assert [(k, l) for k, l, _ in bad] == [(15, 0)]  # x1 at the last node: 2.08 > 2
    assert not mm.solve(np.zeros(2), sets=(np.zeros((spec.N, 2)), np.full(spec.N, SQ2))).success


# --------------------------------------------------------------------------- configs


def test_config_checks_the_estimator_period():
    base = load("aircraft_ampc")
    for T_s, msg in ((0.2, "≤ the MPC period"), (0.03, "whole number")):
        bad = copy.deepcopy(base)
        bad["controller"]["T_s"] = T_s
        with pytest.raises(ValidationError, match=msg):
            Scenario.model_validate(bad)


# --------------------------------------------------------------------------- closed loop



@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    names = AMPC_RUNS + ["aircraft_minmax", "aircraft_minmax_tracking"]
    return {n: run(tmp_path_factory, load(n), n) for n in names}


def delta_of(log):
    return build_disturbance(Scenario.model_validate(log.scenario).disturbance, 2)


@pytest.mark.slow
@pytest.mark.parametrize("name", AMPC_RUNS)
def test_lemma1_on_the_closed_loop(runs, name):
    """‖Δ(t, x(t)) − σ̂(t)‖ ≤ γ(T_s) on [iT_s, (i+1)T_s) for every sample i ≥ 1.

    σ̂ logged at step i is the value held on [iT_s, (i+1)T_s); step i's /truth/segment is
    the dense true trajectory over exactly that interval (11 points, both ends: the right
    end by continuity of Δ(t, x(t))), on which Δ is recomputed from the logged scenario.
    The sample instants alone (/truth/delta at iT_s) are checked too."""
    _, log = runs[name]
    delta = delta_of(log)
    g = log.messages["/estimator/gamma"][0]["gamma"]
    ts, sig = log.series("/estimator/sigma_hat", "sigma_hat")
    segs = log.messages["/truth/segment"]
    assert np.allclose(ts, log.times["/truth/segment"]) and len(segs) == 1000
    worst = 0.0
    for i in range(1, len(segs)):
        t, x = np.asarray(segs[i]["t"]), np.asarray(segs[i]["x"])
        D = np.array([delta(tt, xx) for tt, xx in zip(t, x)])
        worst = max(worst, np.linalg.norm(D - sig[i], axis=1).max())
    # also at the sample instants, from the logged truth
    td, dl = log.series("/truth/delta", "delta")
    worst_sample = np.linalg.norm(dl[1:] - sig[1:], axis=1).max()
    assert worst_sample <= worst <= g
    assert worst > 0.1 * g  # the check is not vacuous


@pytest.mark.parametrize("name", AMPC_RUNS)
def test_true_delta_stays_in_the_logged_outer_sets(runs, name):
    _, log = runs[name]
    delta = delta_of(log)
    T, X = log.trajectory()
    D = np.array([delta(t, x) for t, x in zip(T, X)])
    msgs = log.messages["/controller/uncertainty"]
    assert len(msgs) == 100
    checked, tightest = 0, np.inf
    for m in msgs:
        grid, c, r = np.asarray(m["t"]), np.asarray(m["centre"]), np.asarray(m["radius"])
        k = (T >= grid[0]) & (T <= grid[-1])
        i = np.clip(np.floor((T[k] - grid[0]) / (grid[1] - grid[0]) + 1e-9).astype(int), 0, len(r) - 1)
        slack = r[i] - np.linalg.norm(D[k] - c[i], axis=1)
        # a point on an interval boundary belongs to both intervals: check the previous too
        prev = np.clip(i - 1, 0, len(r) - 1)
        slack_prev = r[prev] - np.linalg.norm(D[k] - c[prev], axis=1)
        assert np.all(np.maximum(slack, np.where(i > 0, slack_prev, -np.inf)) >= -1e-9)
        tightest = min(tightest, slack[i == 0].min())
        checked += k.sum()
    assert checked > 100_000
    assert tightest < 0.2  # the first interval's ball is tight (not Ω everywhere)


@pytest.mark.parametrize("name", AMPC_RUNS + ["aircraft_minmax", "aircraft_minmax_tracking"])
def test_constraints_hold_and_every_replan_is_logged(runs, name):
    res, log = runs[name]
    m = res.metrics
    assert m["max_violation.x1"] == 0 and m["max_violation.x2"] == 0 and m["max_violation.u"] == 0
    assert m["updates"] == 100 and m["fallbacks"] == 0  # re-plans only, every δ
    ev = [e for e in log.messages["/controller/event"] if e["level"] == "info"]
    assert ev and "θ = " in ev[0]["message"]
    b = log.messages["/controller/bounds"][0]
    assert log.times["/controller/bounds"] == [0.0] and b["theta"] > 0
    if name.startswith("aircraft_ampc"):
        assert "γ(T_s) = " in ev[0]["message"] and "Υ(T_s) = " in ev[0]["message"]
        assert len(log.messages["/estimator/sigma_hat"]) == 1000


def test_minmax_uses_omega_everywhere(runs):
    _, log = runs["aircraft_minmax"]
    theta = log.messages["/controller/bounds"][0]["theta"]
    for m in log.messages["/controller/uncertainty"]:
        assert np.allclose(m["radius"], theta) and np.allclose(m["centre"], 0)
    warn = [e["message"] for e in log.messages["/controller/event"] if e["level"] == "warning"]
    assert any("infeasible from every state" in w for w in warn)


def rms_after(log, t0: float, i: int = 0, ref: float = 0.0) -> float:
    num = span = 0.0
    for s in log.messages["/truth/segment"]:
        t, x = np.asarray(s["t"]), np.asarray(s["x"])
        k = t >= t0
        if k.sum() >= 2:
            num += simpson((x[k, i] - ref) ** 2, x=t[k])
            span += t[k][-1] - t[k][0]
    return math.sqrt(num / span)


def test_ampc_beats_minmax_as_in_figs_2_3_and_2_6(runs):
    (ra, la), (rm, lm) = runs["aircraft_ampc"], runs["aircraft_minmax"]
    assert ra.metrics["rms.x1"] < 0.8 * rm.metrics["rms.x1"]
    # after the input-saturated transient from x0 = [1, 1] that both share: at most half
    assert rms_after(la, 2.5) < 0.5 * rms_after(lm, 2.5)
    assert ra.metrics["rms.x2"] < 1.3 * rm.metrics["rms.x2"]
    assert ra.metrics["rms.u"] < 1.2 * rm.metrics["rms.u"]
    (ta, _), (tm, _) = runs["aircraft_ampc_tracking"], runs["aircraft_minmax_tracking"]
    assert ta.metrics["rms_tracking.x1"] < 0.5 * tm.metrics["rms_tracking.x1"]


def test_zero_uncertainty_gives_the_nmpc_solution(tmp_path_factory):
    """Δ ≡ 0 and every constant 0 (θ = r = γ = 0, Ω a point): ampc and minmax = nmpc."""
    base = load("aircraft_ampc")
    base["duration"] = 3.0
    base["disturbance"] = {"type": "none"}
    base["controller"]["uncertainty"] = {k: 0.0 for k in base["controller"]["uncertainty"]}
    mini = copy.deepcopy(base)
    mini["controller"]["type"] = "minmax"
    del mini["controller"]["a"], mini["controller"]["T_s"]
    nm = load("aircraft_nmpc")
    nm["duration"] = 3.0
    nm["disturbance"] = {"type": "none"}
    logs = {k: run(tmp_path_factory, d, k)[1] for k, d in
            (("ampc", base), ("minmax", mini), ("nmpc", nm))}
    _, u_n = logs["nmpc"].series("/plant/u", "u")
    _, u_m = logs["minmax"].series("/plant/u", "u")
    tu_a, u_a = logs["ampc"].series("/plant/u", "u")
    assert len(u_n) == 30
    assert np.abs(u_m - u_n).max() < 1e-6
    assert np.abs(u_a[::10] - u_n).max() < 1e-6 and np.allclose(tu_a[::10], np.arange(30) * 0.1)
    assert np.abs(u_a - np.repeat(u_n, 10, 0)).max() < 1e-6  # held between re-plans
    assert np.abs(u_n).max() > 0.1  # not trivially zero


def test_figure_uncertainty(runs, tmp_path):
    from rampc_cli.cli.figure import figure

    res, _ = runs["aircraft_ampc_statedep"]
    out = tmp_path / "fig25.png"
    r = CliRunner().invoke(figure, ["uncertainty", str(res.run_dir.path), "--at", "3",
                                    "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "t_k = 3 s" in r.output and "reaches θ" in r.output
    assert out.stat().st_size > 10_000
