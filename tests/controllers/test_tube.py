"""Tube MPC against independent truth: the period disturbance set (ODE integration), the RPI
property of Z (exact planar facets and 10 000 steps of the error system), its tightness (an
adversarial disturbance sequence reaches its boundary), the two representations of
``x − z_0 ∈ Z``, the closed loop (the true state in X on the dense trajectory), and the
validation messages."""

import copy

import numpy as np
import pytest
import scipy.linalg as sla
import yaml
from pydantic import ValidationError
from scipy.integrate import solve_ivp

from conftest import SCENARIOS, load
from rampc_cli.controllers.tube import TubeDesign
from rampc_cli.plants.aircraft import AircraftConfig
from rampc_cli.record.mcap_read import read_mcap
from rampc_cli.runner import execute
from rampc_cli.scenario import Scenario
from rampc_cli.solvers.invariant_sets import (
    Zonotope,
    period_disturbance_support,
    period_disturbance_zonotope,
)
from rampc_cli.solvers.tube_qp import TubeQP

PLANT = AircraftConfig(x0=[1.0, 1.0]).build()
A, DT = PLANT.A, 0.1



def design(name: str, **overrides) -> TubeDesign:
    data = load(name)
    data["controller"].update(overrides)
    scn = Scenario.model_validate(data)
    return TubeDesign.compute(scn.controller, scn.plant.build())


def integrate_w(delta, dt=DT):
    """``w = ∫_0^δ e^{A(δ−s)} Δ(s) ds`` by an ODE solver (ẇ = A w + Δ, w(0) = 0)."""
    sol = solve_ivp(lambda t, w: A @ w + delta(t), (0, dt), np.zeros(2), rtol=1e-12, atol=1e-14,
                    max_step=dt / 200)
    return sol.y[:, -1]


def test_period_support_bounds_and_is_attained_by_the_worst_disturbance():
    theta = np.sqrt(2)
    for ang in np.linspace(0, np.pi, 7):
        c = np.array([np.cos(ang), np.sin(ang)])
        bound = period_disturbance_support(A, theta, DT, c[None])[0]

        def worst(s, c=c):  # Δ(s) = θ e^{Aᵀ(δ−s)}c / ‖·‖ attains h_W(c)
            v = sla.expm(A.T * (DT - s)) @ c
            return theta * v / np.linalg.norm(v)

        attained = c @ integrate_w(worst)
        assert attained <= bound + 1e-12
        assert bound - attained < 2e-4 * bound  # the provable bound is also tight (0.02 %)


def test_octagon_contains_random_time_varying_disturbances():
    theta = np.sqrt(2)
    W, (F, g) = period_disturbance_zonotope(A, theta, DT, 4)
    assert W.G.shape[1] <= 4
    rng = np.random.default_rng(3)
    for _ in range(30):
        knots = rng.normal(size=(9, 2))
        knots = theta * knots / np.linalg.norm(knots, axis=1, keepdims=True)  # on ‖Δ‖ = θ
        w = integrate_w(lambda t, k=knots: k[min(int(t / DT * 8), 8)])
        assert np.all(np.abs(F @ w) <= g + 1e-12)


@pytest.fixture(scope="module")
def a_design():
    return design("aircraft_tube_soft")  # θ = √2, the dissertation's Ω


def ak_and_w(d):
    from rampc_cli.solvers.ocp import ExactDiscretisation

    disc = ExactDiscretisation.build(A, PLANT.B, d.spec.Q, DT)
    W, facets = period_disturbance_zonotope(A, d.theta, DT, d.cfg.w_directions)
    return disc.Ad + disc.Bd @ d.K, W, facets


def in_zonotope(Z: Zonotope, pts, scale=1.0, tol=1e-9) -> np.ndarray:
    Nf, h = Z.facets_2d()
    return np.all(np.abs(np.atleast_2d(pts) @ Nf.T) <= scale * h + tol, axis=1)


def test_Z_is_robust_positively_invariant_exactly(a_design):
    """A_K Z ⊕ W̄ ⊆ Z ⇔ h_Z(A_Kᵀf) + h_W̄(f) ≤ h_Z(f) for every facet normal f of Z (planar)."""
    AK, W, _ = ak_and_w(a_design)
    Z = a_design.Z
    Nf, h = Z.facets_2d()
    lhs = Z.support(Nf @ AK) + W.support(Nf)
    assert np.all(lhs <= h + 1e-12)
    half = Zonotope(0.5 * Z.G)
    assert np.any(half.support(Nf @ AK) + W.support(Nf) > 0.5 * h + 1e-3)  # 0.5 Z is not RPI


def test_error_system_stays_in_Z_for_10000_sampled_steps(a_design):
    AK, W, _ = ak_and_w(a_design)
    Z = a_design.Z
    rng = np.random.default_rng(0)
    k = W.G.shape[1]
    xi = np.where(rng.random((10_000, k)) < 0.8, rng.choice([-1.0, 1.0], (10_000, k)),
                  rng.uniform(-1, 1, (10_000, k)))  # mostly vertices of W̄
    ws = xi @ W.G.T
    e, traj = np.zeros(2), []
    for w in ws:
        e = AK @ e + w
        traj.append(e)
    traj = np.array(traj)
    assert in_zonotope(Z, traj).all()


def test_adversarial_disturbance_reaches_the_boundary_of_Z(a_design):
    """w_{K−1−i} = G_W sign(G_Wᵀ(A_K^i)ᵀc) maximises cᵀe_K: it lies in Z, within ε + α of its
    boundary, and outside 0.5 Z (a too-small Z would fail the RPI test above)."""
    AK, W, _ = ak_and_w(a_design)
    Z, s = a_design.Z, a_design.mrpi.s
    for ang in np.linspace(0, np.pi, 5, endpoint=False):
        c = np.array([np.cos(ang), np.sin(ang)])
        ws = [W.G @ np.sign(W.G.T @ np.linalg.matrix_power(AK, i).T @ c) for i in range(s)][::-1]
        e = np.zeros(2)
        for w in ws:
            e = AK @ e + w
        assert in_zonotope(Z, e).all()
        assert not in_zonotope(Z, e, scale=0.5).all()
        assert c @ e >= (1 - a_design.mrpi.alpha) * Z.support(c) - 1e-12


def test_facet_and_generator_forms_of_the_initial_constraint_agree():
    d = design("aircraft_tube")
    fa = TubeQP(d.spec, d.K, d.Z, representation="facets")
    ge = TubeQP(d.spec, d.K, d.Z, representation="generators")
    rng = np.random.default_rng(5)
    n_ok = 0
    for x in rng.uniform(-2, 2, (25, 2)):
        a, b = fa.solve(x), ge.solve(x)
        if not b.success:  # DAQP may cycle on the ~300 generator columns: no verdict
            continue
        assert a.success
        # the ε-regularisations differ: ε·dim ξ/2 = 10⁻⁶·292/2 ≈ 1.5e-4 at most
        assert a.cost == pytest.approx(b.cost, abs=1.5e-4)
        n_ok += 1
        # x − z_0 ∈ Z and the tightened nominal plan
        assert in_zonotope(d.Z, x - a.x_pred[0], tol=0.0).all()  # facets shrunk by DAQP's 1e-6
        assert np.all(a.x_pred <= d.x_hi + 1e-6) and np.all(a.x_pred >= d.x_lo - 1e-6)
        assert np.all(np.abs(a.u_seq) <= d.u_hi + 1e-6)
    assert n_ok >= 10


# --------------------------------------------------------------------------- closed loop

VARIANTS = {  # Δ with ‖Δ(t)‖ ≤ θ = 0.7071 (the shipped Ω of aircraft_tube)
    "shipped": None,
    "fast_antiphase": {"type": "sinusoid", "amplitude": [0.5, -0.5], "frequency": 1.3, "phase": 0.7},
    "constant": {"type": "sinusoid", "amplitude": [0.0, 0.0], "frequency": 1.0, "offset": [0.0, 0.707]},
}


@pytest.fixture(scope="module")
def tube_runs(tmp_path_factory):
    out = {}
    for name, dist in VARIANTS.items():
        data = load("aircraft_tube")
        if dist is not None:
            data["disturbance"] = dist
        res = execute(Scenario.model_validate(data), tmp_path_factory.mktemp(name), rerun="off",
                      logger="inline")
        assert res.status == "completed", res.error
        out[name] = (res, read_mcap(res.run_dir.path / "log.mcap"))
    return out


@pytest.mark.parametrize("name", list(VARIANTS))
def test_hard_tube_keeps_the_true_state_in_X_on_the_dense_trajectory(tube_runs, name):
    res, log = tube_runs[name]
    paths = log.field("/controller/status", "path")
    assert paths and set(paths) == {"qp"}  # the tightened problem was feasible at every update
    X = PLANT.X
    for seg in log.messages["/truth/segment"]:
        assert X.contains(np.asarray(seg["x"]), tol=0.0)
    assert res.metrics["max_violation.x1"] == 0.0 and res.metrics["max_violation.x2"] == 0.0
    _, u = log.series("/plant/u", "u")
    assert np.all(np.abs(u) <= 2.0 + 1e-12)
    # the tube itself: the true state at every update is in z_0 ⊕ Z
    d = design("aircraft_tube")
    _, x = log.series("/truth/x", "x")
    _, z0 = log.series("/controller/tube", "z0")
    assert in_zonotope(d.Z, x[: len(z0)] - z0, tol=0.0).all()


def test_info_event_reports_Z_and_the_tightened_bounds(tube_runs):
    _, log = tube_runs["shipped"]
    first = log.messages["/controller/event"][0]
    assert first["level"] == "info" and first["t"] == 0.0
    assert "spans ±[0.8183, 0.6879]" in first["message"] and "U ⊖ KZ = [[-1.031], [1.031]]" in first["message"]
    sets = log.messages["/controller/tube_sets"][0]
    assert sets["x_hi"] == pytest.approx([1.1817, 1.3121], abs=1e-3)


def test_soft_tube_logs_every_relaxed_update(tmp_path):
    data = load("aircraft_tube_tracking")
    data["controller"]["feedback"] = "lqr"  # the tracking cost's LQR gain: U ⊖ KZ is empty
    res = execute(Scenario.model_validate(data), tmp_path, rerun="off", logger="inline")
    log = read_mcap(res.run_dir.path / "log.mcap")
    st = log.messages["/controller/status"]
    assert len(st) == 100
    # U ⊖ KZ is empty by 1.785: every update needs a slack ≥ 1.785 on an input row
    assert all(m["relaxed"] and m["path"] == "soft" and m["slack"] >= 1.785 - 1e-6 for m in st)
    _, u = log.series("/plant/u", "u")
    assert np.all(np.abs(u) <= 2.0 + 1e-12)


# --------------------------------------------------------------------------- validation


def test_empty_tightened_sets_are_a_validation_error_with_the_amount():
    data = load("aircraft_tube_tracking")
    data["controller"].update(constraints="hard", feedback="lqr")
    with pytest.raises(ValidationError, match=r"U ⊖ KZ for u: KZ spans ±3\.785, more than U's "
                       r"half-width 2 \(by 1\.785\)"):
        Scenario.model_validate(data)
    data = load("aircraft_tube_soft")
    data["controller"].update(constraints="hard", w_directions=2)  # the bounding box of W
    with pytest.raises(ValidationError, match=r"by 0\.3173"):
        Scenario.model_validate(data)


def test_infeasible_first_problem_is_a_validation_error():
    data = load("aircraft_tube_soft")
    data["controller"]["constraints"] = "hard"
    with pytest.raises(ValidationError, match=r"no feasible nominal plan from x0 = \[1\.0, 1\.0\]"):
        Scenario.model_validate(data)
    data["plant"]["x0"] = [0.1, 0.1]  # deep inside: feasible
    Scenario.model_validate(data)


def test_nonlinear_plant_is_refused():
    data = yaml.safe_load((SCENARIOS / "poly2_nmpc.yaml").read_text())
    tube = copy.deepcopy(load("aircraft_tube")["controller"])
    tube["cost"] = data["controller"]["cost"]
    tube.update(horizon=0.2, period=0.05)
    data["controller"] = tube
    with pytest.raises(ValidationError, match="tube needs a linear plant"):
        Scenario.model_validate(data)


def test_same_inputs_give_the_same_commands():
    scn = Scenario.model_validate(load("aircraft_tube_soft"))
    a, b = scn.controller.build(PLANT), scn.controller.build(PLANT)
    rng = np.random.default_rng(9)
    for k, y in enumerate(rng.uniform(-1.5, 1.5, (20, 2))):
        ca, cb = a.step(0.1 * k, y), b.step(0.1 * k, y)
        assert np.array_equal(ca.u, cb.u) and ca.info["/controller/status"] == cb.info["/controller/status"]
    a.reset(0)
    assert np.array_equal(a.step(0.0, np.array([1.0, 1.0])).u, b.__class__(scn.controller, PLANT).step(0.0, np.array([1.0, 1.0])).u)
