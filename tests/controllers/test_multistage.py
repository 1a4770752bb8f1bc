"""Multi-stage MPC against independent truth: every branch's plan simulated by an ODE solver
with that branch's disturbance stays feasible; non-anticipativity; with Ω a single point it
is nominal MPC (the QP and the closed loop, to 1e-8); the same for the NLP tree on poly2."""

import copy

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.integrate import solve_ivp

from conftest import load
from rampc_cli.controllers.multistage import MultistageConfig
from rampc_cli.controllers.nmpc import NmpcConfig
from rampc_cli.plants.aircraft import AircraftConfig
from rampc_cli.record.mcap_read import read_mcap
from rampc_cli.runner import execute
from rampc_cli.scenario import Scenario

PLANT = AircraftConfig(x0=[1.0, 1.0]).build()
DT, N = 0.1, 15
UNC = dict(l_delta=0.0, l_t=0.0, b_delta=0.5, l_delta_t=0.0, b_delta_t=0.0, l_delta_x=0.0,
           b_delta_x=0.0)



def config(theta=0.5, **kw) -> MultistageConfig:
    unc = dict(UNC, b_delta=theta)
    base = dict(horizon=1.5, period=DT, cost=dict(Q=[1, 1], R=[0.01], P=[1, 1]), uncertainty=unc,
                constraints="hard")
    base.update(kw)
    return MultistageConfig(**base)


def simulate(x0, u_seq, d):
    """Nodes x(iδ), i = 0..N, of ẋ = Ax + Bu_i + d by an ODE solver, inputs held."""
    xs, x = [np.asarray(x0, float)], np.asarray(x0, float)
    for u in u_seq:
        sol = solve_ivp(lambda t, z, u=u: PLANT.A @ z + PLANT.B @ u + d, (0, DT), x,
                        rtol=1e-11, atol=1e-13)
        x = sol.y[:, -1]
        xs.append(x)
    return np.array(xs)


@pytest.mark.parametrize("x0", [[-1.2, 1.6], [1.9, -0.5], [0.5, 1.9]])
def test_every_branch_plan_is_feasible_under_its_own_disturbance(x0):
    ctrl = config(theta=1.0).build(PLANT)
    res = ctrl.solver.solve(np.array(x0))
    assert res.success, res.status
    last = ctrl.solver.last
    branches = ctrl.solver.branches
    assert len(branches) == 5 and np.allclose(branches[0], 0)  # centre + 4 box vertices
    first = [u[0] for u in last["u_branches"]]
    assert np.allclose(first, first[0], atol=0)  # non-anticipativity: one first input
    active = 0.0
    for d, u, xpred in zip(branches, last["u_branches"], last["x_branches"]):
        xs = simulate(x0, u, d)
        assert np.allclose(xs, xpred, atol=1e-8)  # the QP's prediction is the true response
        assert np.all(np.abs(xs[1:]) <= 2.0 + 1e-6)  # X at the nodes, for THIS disturbance
        assert np.all(np.abs(u) <= 2.0 + 1e-9)
        active = max(active, np.abs(xs[1:]).max(), np.abs(u).max())
    assert active > 2.0 - 1e-6  # some branch constraint (X or U) is active: not vacuous
    # nominal MPC's plan is not robust here: some branch disturbance drives it out of X
    nominal = NmpcConfig(horizon=1.5, period=DT, cost=dict(Q=[1, 1], R=[0.01], P=[1, 1])).build(PLANT)
    un = nominal.solver.solve(np.array(x0)).u_seq
    assert max(np.abs(simulate(x0, un, d)[1:]).max() for d in branches) > 2.0 + 1e-3


def test_single_point_omega_is_nominal_mpc():
    ms = config(theta=0.0).build(PLANT)
    nm = NmpcConfig(horizon=1.5, period=DT, cost=dict(Q=[1, 1], R=[0.01], P=[1, 1])).build(PLANT)
    rng = np.random.default_rng(2)
    active = 0
    for x in rng.uniform(-2, 2, (30, 2)):
        a, b = ms.solver.solve(x), nm.solver.solve(x)
        assert a.success == b.success
        if a.success:
            assert np.allclose(a.u_seq, b.u_seq, atol=1e-8)
            assert a.cost == pytest.approx(b.cost, rel=1e-9, abs=1e-10)
            active += bool(np.any(np.abs(b.u_seq) > 2 - 1e-9) or np.any(np.abs(b.x_pred[1:]) > 2 - 1e-9))
    assert active >= 3  # constrained optima among them


def test_single_point_omega_closed_loop_equals_nmpc(tmp_path):
    """aircraft (a): multistage with θ = 0 and nmpc log the same inputs (to 1e-8)."""
    ms = load("aircraft_multistage")
    ms["controller"]["uncertainty"]["b_delta"] = 0.0
    ms["controller"]["constraints"] = "hard"
    nm = load("aircraft_nmpc")
    logs = []
    for data in (ms, nm):
        res = execute(Scenario.model_validate(data), tmp_path / data["controller"]["type"],
                      rerun="off", logger="inline")
        assert res.status == "completed", res.error
        logs.append(read_mcap(res.run_dir.path / "log.mcap"))
    (_, ua), (_, ub) = (lg.series("/plant/u", "u") for lg in logs)
    assert ua.shape == ub.shape == (100, 1)
    assert np.max(np.abs(ua - ub)) <= 1e-8


def test_soft_multistage_equals_hard_where_feasible_and_logs_relaxation(tmp_path):
    hard, soft = config().build(PLANT), config(constraints="soft").build(PLANT)
    for x in ([1.5, 1.2], [0.3, -0.4]):
        a, b = hard.solver.solve(np.array(x)), soft.solver.solve(np.array(x))
        assert np.allclose(a.u_seq, b.u_seq, atol=1e-6)
        assert soft.solver.last["slack"] < 1e-7
    res = execute(Scenario.model_validate(load("aircraft_multistage_tracking")), tmp_path,
                  rerun="off", logger="inline")
    st = read_mcap(res.run_dir.path / "log.mcap").messages["/controller/status"]
    assert len(st) == 100
    for m in st:
        assert m["relaxed"] == (m["slack"] > 1e-7) and (m["path"] == "soft") == m["relaxed"]


def test_branch_list_and_sizes_are_validated():
    data = load("aircraft_multistage")
    data["controller"]["branches"] = [[0.1, 0.2], [0.3]]
    with pytest.raises(ValidationError, match=r"controller\.branches.*every branch needs 2 entries"):
        Scenario.model_validate(data)
    data["controller"]["branches"] = [[0.1, 0.2], [-0.1, -0.2]]
    scn = Scenario.model_validate(data)
    assert np.allclose(scn.controller.build(PLANT).solver.branches, [[0.1, 0.2], [-0.1, -0.2]])


# --------------------------------------------------------------------------- nonlinear (NLP)


def poly2_config(theta=0.6, **kw) -> MultistageConfig:
    base = dict(horizon=1.0, period=0.1, cost=dict(Q=[0.25] * 2, R=[0.25] * 2, P=[0.25] * 2),
                uncertainty=dict(UNC, b_delta=theta, l_x=7.5235, l_u=2.0), constraints="hard")
    base.update(kw)
    return MultistageConfig(**base)


def poly2_plant():
    from rampc_cli.plants.poly2 import Poly2Config

    return Poly2Config(x0=[3.5, -3.5]).build()


def simulate_nl(plant, x0, u_seq, d):
    xs, x = [np.asarray(x0, float)], np.asarray(x0, float)
    for u in u_seq:
        sol = solve_ivp(lambda t, z, u=u: plant.f_numpy(z, u) + d, (0, 0.1), x, method="DOP853",
                        rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
        xs.append(x)
    return np.array(xs)


def test_nonlinear_tree_every_branch_plan_is_feasible_under_its_own_disturbance():
    """poly2 with x1 ≥ 3 while the cost pulls x to 0: each branch's own inputs, integrated
    by DOP853 under that branch's constant disturbance, stay in X at the nodes (RK4
    accuracy) and the bound binds; the first input is common."""

    from rampc_cli.plants.base import Box
    from rampc_cli.solvers.multistage_nlp import MultistageNLP

    plant = poly2_plant()
    cfg = poly2_config()
    spec = copy.copy(cfg.ocp_spec(plant))
    spec.X = spec.Xf = Box(np.array([3.0, -5.0]), np.array([5.0, 5.0]))
    solver = MultistageNLP(spec, cfg.branch_offsets(plant), soft=None)
    res = solver.solve(np.array([3.5, -3.5]))
    assert res.success
    last = solver.last
    assert len(last["u_branches"]) == 5
    low = np.inf
    for d, U in zip(solver.branches, last["u_branches"]):
        assert np.allclose(U[0], last["u_branches"][0][0], atol=1e-9)  # non-anticipativity
        xs = simulate_nl(plant, [3.5, -3.5], U, d)
        assert np.all(xs[1:, 0] >= 3.0 - 1e-4) and np.all(np.abs(xs[1:]) <= 5 + 1e-4)
        low = min(low, float(xs[1:, 0].min()))
    assert low < 3.0 + 1e-3
    assert not np.allclose(last["u_branches"][1], last["u_branches"][2])  # recourse is used


def test_nonlinear_single_point_omega_is_the_nominal_nlp():
    from rampc_cli.solvers.nlp import MultipleShootingNLP

    plant = poly2_plant()
    ms = poly2_config(theta=0.0).build(plant)
    nom = MultipleShootingNLP(ms.spec)
    for x in ([3.5, -3.5], [-2.0, 1.0]):
        a, b = ms.solver.solve(np.array(x)), nom.solve(np.array(x))
        assert a.success and b.success
        assert np.abs(a.u_seq - b.u_seq).max() < 1e-5
        assert a.cost == pytest.approx(b.cost, rel=1e-6)
