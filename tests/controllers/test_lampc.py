"""LAMPC (Yang 2021, Ch. 3) on the crane: the LAM, (3.12), self-triggering, (3.11), Lemma 1."""

import itertools

import casadi as ca
import numpy as np
import pytest
import yaml
from pydantic import TypeAdapter

from conftest import SCENARIOS
from rampc_cli.controllers.lampc import LampcConfig, tightening_radii
from rampc_cli.interfaces import SolvePath
from rampc_cli.plants.crane import CraneConfig, crane_lipschitz
from rampc_cli.record.mcap_read import read_mcap
from rampc_cli.registry import PlantConfig
from rampc_cli.runner import execute
from rampc_cli.scenario import Scenario
from rampc_cli.solvers.lam import LamSolve

LAMPC = yaml.safe_load((SCENARIOS / "crane_lampc.yaml").read_text())
BIG_X = [20.0, 20.0, 1.2, 20.0]  # wide enough that hand-picked tightenings stay nonempty


def lampc(plant_cfg=None, **changes):
    cfg = LampcConfig.model_validate({**LAMPC["controller"], **changes})
    plant = (plant_cfg or CraneConfig(**{k: LAMPC["plant"][k] for k in ("x0", "x_max", "u_max")})).build()
    return cfg, plant, cfg.build(plant)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The shipped crane_lampc scenario, run through the real runner, MCAP read back."""
    scn = Scenario.model_validate(LAMPC)
    out = execute(scn, tmp_path_factory.mktemp("lampc"), rerun="off")
    assert out.status == "completed", out.error
    return out, read_mcap(out.run_dir.mcap)


def test_crane_lipschitz_constant_bounds_the_jacobian():
    """L_f (analytic) = sup ‖∂f/∂x‖₂ over X × U, checked on a grid of CasADi Jacobians."""
    plant = CraneConfig(x0=[0, 0, 0, 0]).build()
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
    jac = ca.Function("J", [x, u], [ca.jacobian(plant.f(x, u), x)])
    norms = [np.linalg.norm(np.asarray(jac([0, 0, ph, 0], uu)), 2)
             for ph in np.linspace(-0.6, 0.6, 241) for uu in np.linspace(-0.5, 0.5, 21)]
    L_f = plant.constants["L_f"]
    assert max(norms) <= L_f + 1e-12 and max(norms) == pytest.approx(L_f, abs=1e-4)
    assert L_f == pytest.approx(9.8248, abs=1e-4)
    assert crane_lipschitz(0.01, 0.5) < crane_lipschitz(0.6, 0.5)  # φ_max < atan(u/g) branch
    rng = np.random.default_rng(0)
    xs = rng.uniform(-1, 1, (2000, 4)) * [2, 1, 0.6, 2]
    us = rng.uniform(-0.5, 0.5, (2000, 1))
    f = np.asarray(plant.f.map(2000)(xs.T, us.T)).T
    assert np.linalg.norm(f, axis=1).max() <= plant.constants["f_max"] + 1e-12


def test_tightened_sets_match_3_12_by_hand():
    """ε = 0.1, L_s = 0.5, N = 3: r_1 = 0.1·2, r_2 = 0.1·(1 + 1.5 + 1), r_3 = 0.1·(1 + 1.5 + 2.25 + 1)."""
    assert np.allclose(tightening_radii(0.1, 0.5, 3), [0.1, 0.2, 0.35, 0.575])
    assert np.allclose(tightening_radii(0.05, 0.0, 4), [0.05, 0.1, 0.15, 0.2, 0.25])  # ε(i+1)
    _, _, ctrl = lampc(CraneConfig(x0=[0, 0, 0, 0], x_max=BIG_X), N=3,
                       tightening={"type": "given", "epsilon": 0.1, "L_s": 0.5})
    X = np.asarray(BIG_X)
    assert np.all(np.isinf(ctrl.x_lo[0])) and np.all(np.isinf(ctrl.x_hi[0]))  # x̄ is free
    for i, r in ((1, 0.2), (2, 0.35), (3, 0.575)):  # node 3 = N: X_f = X ⊖ B(r_N)
        assert np.allclose(ctrl.x_hi[i], X - r) and np.allclose(ctrl.x_lo[i], -(X - r))
    # ... and they are the NLP's variable bounds
    assert np.allclose(ctrl.lbx[4:8], -(X - 0.2)) and np.allclose(ctrl.ubx[12:16], X - 0.575)


def test_theory_tightening_is_computed_and_empties_the_sets():
    """The theory ε, L_s are maxima over X × U (checked against random samples); for the
    crane with σ = 0.05 they make X_1 empty and the controller says so."""
    cfg, plant, ctrl = lampc()
    rng = np.random.default_rng(1)
    n = 20000
    x = rng.uniform(-1, 1, (n, 4)) * plant.X.upper
    u = rng.uniform(-0.5, 0.5, (n, 1))
    corners = np.array(list(itertools.product(*[(-a, a) for a in [*plant.X.upper, 0.5]])))
    x, u = np.vstack([x, corners[:, :4]]), np.vstack([u, corners[:, 4:]])  # the max is at a corner
    n += len(corners)
    f = np.asarray(plant.f.map(n)(x.T, u.T)).T
    q = np.maximum(cfg.rho * (np.linalg.norm(x, axis=1) + np.abs(u[:, 0]) + 1), cfg.threshold_floor)
    dt = np.log1p(q) / ctrl.L_f
    eps = np.linalg.norm(f, axis=1) * dt * q + cfg.noise_bound * (1 + q)  # D(e^{L_f Δt}−1) + σe^{L_f Δt}
    assert eps.max() <= ctrl.theory_epsilon + 1e-9 and ctrl.theory_epsilon <= 1.001 * eps.max()
    assert ctrl.theory_L_s > 0.5
    with pytest.raises(ValueError, match="X_1 is empty"):
        LampcConfig.model_validate({**LAMPC["controller"], "tightening": "theory"}).build(plant)


def test_lam_step_and_interval_follow_3_4_and_3_14():
    cfg, plant, ctrl = lampc()
    rng = np.random.default_rng(2)
    for _ in range(20):
        x, u = rng.uniform(-1, 1, 4) * [2, 1, 0.6, 2], rng.uniform(-0.5, 0.5, 1)
        dt_exact = np.log(max(cfg.rho * (np.linalg.norm(x) + abs(u[0]) + 1), cfg.threshold_floor) + 1) / ctrl.L_f
        assert float(ctrl.model.dt_exact(x, u)) == pytest.approx(dt_exact, rel=1e-12)
        # the smooth Δt is within the smoothing of the exact one, never below the floor
        dt_s = float(ctrl.model.dt(x, u))
        assert abs(dt_s - dt_exact) < 3 * cfg.smoothing * cfg.rho / ctrl.L_f and dt_s >= ctrl.dt_min
        step = np.asarray(ctrl.model.step(x, u)).reshape(-1)
        assert np.allclose(step, x + plant.f_numpy(x, u) * dt_s, atol=1e-14)
    # with a quadratic cost the δ floor binds near the origin, and Δt stays ≥ log(1+δ)/L_f
    _, _, q = lampc(cost={"type": "quadratic", "Q": [1, 1, 1, 1], "R": [1], "P": [1, 1, 1, 1]},
                    tightening="none", threshold_floor=0.01)
    for x in (np.zeros(4), np.full(4, 1e-6), np.array([0.0, 0.0, 1e-3, 0.0])):
        assert float(q.model.dt(x, np.zeros(1))) >= q.dt_min
        assert float(q.model.dt_exact(x, np.zeros(1))) == pytest.approx(q.dt_min, rel=1e-9)


def test_run_intervals_samples_and_input_bounds(run):
    out, log = run
    tight = log.messages["/lampc/tightening"][0]
    L_f = CraneConfig(x0=[0, 0, 0, 0]).build().constants["L_f"]
    floor = np.log1p(LAMPC["controller"]["threshold_floor"]) / L_f
    assert tight["dt_min"] == pytest.approx(floor, rel=1e-12) and tight["L_f"] == pytest.approx(L_f)
    steps = np.concatenate([np.asarray(s, float) for s in log.field("/lampc/steps", "dt")])
    assert steps.min() >= floor  # every Δt_i of every plan: no Zeno
    # samples exactly at the returned t_next = t_k + Δt_0* (the last one cut by the duration)
    ty = np.asarray(log.times["/plant/y"])
    t_next = np.asarray([p["t"][1] for p in log.messages["/controller/prediction"]])
    _, dt0 = log.series("/lampc/interval", "dt0")
    assert np.allclose(t_next, ty + dt0, rtol=0, atol=1e-9)
    assert np.allclose(ty[1:], t_next[:-1], rtol=0, atol=1e-9)
    assert len(np.unique(np.round(dt0, 4))) > 10  # the intervals vary
    # |u| ≤ 0.5 on the true loop, no saturation by the simulator, states within X
    _, u = log.series("/plant/u", "u")
    assert np.abs(u).max() <= 0.5 + 1e-12
    assert not [e for e in log.field("/controller/event", "message") if "saturated" in e]
    m = out.metrics
    assert all(m[f"max_violation.{s}"] == 0 for s in ("p", "v", "phi", "omega", "u"))
    assert m["fallbacks"] == 0 and m["updates"] == len(dt0)


def test_run_converges_and_value_decreases(run):
    from rampc_cli.analysis.figures.lampc import lampc_summary

    out, log = run
    s = lampc_summary(log)
    t, x = log.trajectory()
    assert s["final_state_norm"] < 0.1 and np.linalg.norm(x[t >= 6.0], axis=1).max() < 0.15
    v = s["value"]
    assert v["V_floor"] < 0.05 * v["V0"] and v["t"] < 6.0 and v["share_decreasing_before"] > 0.6
    assert out.metrics["total_cost.flow_norm"] == pytest.approx(out.metrics["total_cost"])


def test_warm_start_3_11_is_feasible_for_the_next_problem(run):
    """Rebuild the controller from the recorded scenario; for each sample k, the candidate
    (3.11) built from the plan at t_k and the measurement at t_{k+1} satisfies the next
    NLP's constraints, evaluated with the NLP's own g and bounds. Also Lemma 1 at t_{k+1}."""
    _, log = run
    scn = log.scenario
    plant = TypeAdapter(PlantConfig).validate_python(scn["plant"]).build()
    ctrl = LampcConfig.model_validate(scn["controller"]).build(plant)
    _, y = log.series("/plant/y", "y")
    _, x_true = log.series("/truth/x", "x")
    preds = log.messages["/controller/prediction"]
    logged = dict(zip(np.round(log.times["/lampc/warm_start"], 9), log.field("/lampc/warm_start", "violation")))
    _, eps_k = log.series("/lampc/interval", "epsilon_k")
    ty = np.round(log.times["/plant/y"], 9)
    worst = 0.0
    for k in range(len(preds) - 1):
        Xw, Uw = ctrl.warm_start(y[k + 1], np.asarray(preds[k]["u"], float))
        assert np.allclose(Uw[:-1], np.asarray(preds[k]["u"])[1:])
        z = ctrl.pack(Xw, Uw)
        g = np.asarray(ctrl.g_fun(z, y[k + 1])).reshape(-1)
        assert np.all(g >= ctrl.lbg - 1e-9) and np.all(g <= ctrl.ubg + 1e-9)
        viol = ctrl.constraint_violation(z, y[k + 1])
        worst = max(worst, viol)
        assert logged[ty[k + 1]] == pytest.approx(viol, abs=1e-9)
        # Lemma 1: ‖x(t_{k+1}) − x̂^{1,*}_k‖ ≤ ε_k
        assert np.linalg.norm(x_true[k + 1] - np.asarray(preds[k]["x"][1])) <= eps_k[k]
    assert worst <= 1e-9


def test_failed_solve_falls_back_to_the_shifted_plan(monkeypatch):
    _, _, ctrl = lampc()
    x0 = np.asarray(LAMPC["plant"]["x0"], float)
    first = ctrl.step(0.0, x0)
    U0 = np.asarray(first.info["/controller/prediction"]["u"])
    y1 = x0 + 0.01
    Xw, Uw = ctrl.warm_start(y1, U0)
    z = np.zeros(ctrl.nlp.lbx.size)
    X, U = ctrl.nlp.unpack(z)
    failed = LamSolve(u_seq=U, x_pred=X, cost=np.nan, success=False, status="Forced_Failure",
                      iterations=1, solve_time=0.0, path=SolvePath.SQP, z=z)
    monkeypatch.setattr(ctrl, "solve", lambda t, xbar, guess: (failed, failed.path, []))
    second = ctrl.step(first.t_next, y1)
    st = second.info["/controller/status"]
    assert st["path"] == "shifted_fallback" and not st["success"]
    assert np.allclose(second.u, U0[1]) and np.allclose(second.info["/controller/prediction"]["x"], Xw)
    assert second.t_next == pytest.approx(first.t_next + float(ctrl.model.dt(Xw[0], Uw[0])), rel=1e-12)
    assert second.events and second.events[0][0] == "warning"


def test_shipped_scenarios_validate_and_nmpc_baseline_is_comparable():
    for name in ("crane_lampc", "crane_nmpc"):
        data = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())
        scn = Scenario.model_validate(data)
        assert scn.plant.type == "crane" and scn.noise.radius == 0.05
    base = yaml.safe_load((SCENARIOS / "crane_nmpc.yaml").read_text())
    assert {k: base[k] for k in ("seed", "duration", "plant", "noise")} == \
           {k: LAMPC[k] for k in ("seed", "duration", "plant", "noise")}
    # the baseline samples at LAMPC's shortest possible interval log(1+ρ)/L_f
    L_f = CraneConfig(x0=[0, 0, 0, 0]).build().constants["L_f"]
    assert base["controller"]["period"] == pytest.approx(np.log1p(LAMPC["controller"]["rho"]) / L_f, abs=1e-3)


def test_size_problems_name_the_field():
    bad = {**LAMPC, "controller": {**LAMPC["controller"], "terminal_law": {"type": "linear", "K": [1, 2]}}}
    with pytest.raises(ValueError, match=r"\[controller.terminal_law.K\] must be 1×4"):
        Scenario.model_validate(bad)
    ok = {**LAMPC, "controller": {**LAMPC["controller"], "terminal_law": {"type": "linear", "K": [0, 0, 0, 0]}}}
    Scenario.model_validate(ok)


def test_sqp_path_matches_ipopt_on_the_same_problem():
    """The SQP (single shooting, DAQP) and IPOPT (multiple shooting) transcriptions of (3.5)
    reach the same plan from the same candidate (3.11), and the SQP plan's states are the
    LAM rollout of its inputs (feasible for IPOPT's equalities)."""
    _, _, ctrl = lampc()
    x0 = np.asarray(LAMPC["plant"]["x0"], float)
    first = ctrl.step(0.0, x0)
    assert first.info["/controller/status"]["path"] == "sqp"
    U0 = np.asarray(first.info["/controller/prediction"]["u"])
    for y in (x0 + 0.01, np.array([0.5, -0.3, 0.1, 0.2]), np.array([-0.2, 0.1, -0.05, 0.0])):
        zw = ctrl.pack(*ctrl.warm_start(y, U0))
        fast, ref = ctrl.nlp.solve_sqp(y, zw[ctrl.nlp.nz_x:]), ctrl.nlp.solve_ipopt(y, zw)
        assert fast.success and ref.success
        assert fast.cost == pytest.approx(ref.cost, rel=1e-5)
        assert np.allclose(fast.z, ref.z, atol=1e-3)
        assert ctrl.constraint_violation(fast.z, y) <= 1e-6


def test_sqp_that_does_not_converge_is_rescued_by_ipopt():
    _, _, fast = lampc(sqp_max_iter=1)
    _, _, ref = lampc(solver="ipopt")
    x0 = np.asarray(LAMPC["plant"]["x0"], float)
    a, b = fast.step(0.0, x0), ref.step(0.0, x0)
    st = a.info["/controller/status"]
    assert st["path"] == "ipopt_rescue" and st["success"]
    assert a.events and a.events[0][0] == "info" and "SQP" in a.events[0][1]
    assert b.info["/controller/status"]["path"] == "nlp" and not b.events
    assert np.array_equal(a.u, b.u)  # the rescue is the reference solve, from the same start
    assert ref.nlp.sqp is None  # solver: ipopt builds no SQP


def test_old_delta_key_is_rejected():
    bad = {**LAMPC, "controller": {**LAMPC["controller"], "delta": 1e-3}}
    with pytest.raises(ValueError, match="delta"):
        Scenario.model_validate(bad)


def test_sqp_closed_loop_matches_the_ipopt_reference(run, tmp_path):
    """The default SQP path and the IPOPT reference give the same closed loop on the
    shipped scenario: total cost and final ‖x‖ within 1 %, no fallback on either."""
    out, log = run
    assert set(log.field("/controller/status", "path")) == {"sqp"}
    ref = execute(Scenario.model_validate({**LAMPC, "controller": {**LAMPC["controller"], "solver": "ipopt"}}),
                  tmp_path, rerun="off")
    assert set(read_mcap(ref.run_dir.mcap).field("/controller/status", "path")) == {"nlp"}
    for k in ("total_cost", "final_state_norm"):
        assert out.metrics[k] == pytest.approx(ref.metrics[k], rel=1e-2), k
    assert out.metrics["fallbacks"] == ref.metrics["fallbacks"] == 0
