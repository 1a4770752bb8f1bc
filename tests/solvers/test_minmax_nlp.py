"""The nonlinear min-max solver (solvers/minmax_nlp.py) against independent truth: the exact
condensed QP of the linear solver on the aircraft, the nominal multiple-shooting NLP when
the sets are points, and a separate adaptive ODE integration of every scenario."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rampc_cli.controllers.nmpc import NmpcConfig
from rampc_cli.plants.aircraft import AircraftConfig
from rampc_cli.plants.poly2 import Poly2Config
from rampc_cli.solvers.minmax import MinmaxQP
from rampc_cli.solvers.minmax_nlp import MinmaxNLP
from rampc_cli.solvers.nlp import MultipleShootingNLP


def spec_of(plant, horizon, period, Q, R, P):
    return NmpcConfig(horizon=horizon, period=period, cost={"Q": Q, "R": R, "P": P}).ocp_spec(plant)


@pytest.fixture(scope="module")
def aircraft():
    return spec_of(AircraftConfig(x0=[1.0, 1.0]).build(), 1.5, 0.1, [1, 1], [0.01], [1, 1])


@pytest.fixture(scope="module")
def poly2():
    return spec_of(Poly2Config(x0=[3.5, -3.5]).build(), 1.0, 0.1, [0.25] * 2, [0.25] * 2, [0.25] * 2)


@pytest.mark.parametrize("constraints", ["scenarios", "nominal"])
def test_on_a_linear_plant_it_is_the_exact_scenario_qp(aircraft, constraints):
    """Same scenarios (no cuts), hard constraints: the RK4 NLP (8 substeps) and DAQP on the
    exactly discretised QP give the same plan, cost and worst case found."""
    N = aircraft.N
    qp = MinmaxQP(aircraft, constraints=constraints, cuts=0, soft=None)
    nlp = MinmaxNLP(aircraft, constraints=constraints, cuts=0, soft=None, substeps=8)
    sets = (np.tile([0.2, -0.1], (N, 1)), np.linspace(0.1, 0.6, N))
    for x0 in ([1.0, 1.0], [-1.5, 0.5]):
        a, b = qp.solve(np.array(x0), sets=sets), nlp.solve(np.array(x0), sets=sets)
        assert a.success and b.success
        assert np.abs(a.u_seq - b.u_seq).max() < 1e-4
        assert b.cost == pytest.approx(a.cost, rel=1e-6)
        assert nlp.last["cost_nominal"] == pytest.approx(qp.last["cost_nominal"], rel=1e-6)
        assert nlp.last["cost_worst_found"] == pytest.approx(qp.last["cost_worst_found"], rel=1e-5)
        assert nlp.last["cost_worst_found"] > nlp.last["cost_scenario_max"]  # a real gap
        assert np.abs(b.u_seq).max() > 0.1


def test_point_sets_give_the_nominal_nlp(poly2):
    """Radii 0 (Ω a point): every scenario is the centre; the plan is the nominal NMPC's."""
    N = poly2.N
    w = np.tile([1.5, -1.0], (N, 1))
    mm = MinmaxNLP(poly2, cuts=2, soft=None)
    nom = MultipleShootingNLP(poly2)
    a = mm.solve(np.array([3.5, -3.5]), sets=(w, np.zeros(N)))
    b = nom.solve(np.array([3.5, -3.5]), w=w)
    assert a.success and b.success
    assert np.abs(a.u_seq - b.u_seq).max() < 1e-5
    assert a.cost == pytest.approx(b.cost, rel=1e-7)
    assert mm.last["solves"] == 1 and mm.last["scenarios"] == 1


def scenario_nodes_ode(spec, x0, U, W):
    """x(iδ) of ẋ = f(x, u_i) + w_i by DOP853 (independent of the RK4 transcription)."""
    f = spec.plant.f_numpy
    x, out = np.asarray(x0, float), []
    for i in range(spec.N):
        sol = solve_ivp(lambda t, z, u=U[i], w=W[i]: f(z, u) + w, (0, spec.dt), x, method="DOP853",
                        rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out)


def test_hard_scenario_constraints_hold_for_every_scenario_and_cut(poly2):
    """x1 ≥ 3 while the cost pulls x to 0: the bound binds for the worst scenario; every
    scenario of the solve, cuts included, stays in X at the nodes (integrated independently),
    and the epigraph cost is the max over them."""
    import copy

    from rampc_cli.plants.base import Box
    from rampc_cli.solvers.minmax import unit_directions

    spec = copy.copy(poly2)
    spec.X = Box(np.array([3.0, -5.0]), np.array([5.0, 5.0]))
    spec.Xf = spec.X
    N = spec.N
    mm = MinmaxNLP(spec, cuts=2, soft=None)
    centres, radii = np.tile([1.5, -1.0], (N, 1)), np.full(N, 0.3)
    x0 = np.array([3.5, -3.5])
    res = mm.solve(x0, sets=(centres, radii))
    assert res.success
    scen = mm.scenario_offsets
    assert len(scen) == 1 + len(unit_directions(2)) + 1  # the centre, 8 directions, 1 cut
    assert np.allclose(scen[0], centres)
    assert np.all(np.linalg.norm(scen - centres, axis=2) <= radii + 1e-12)
    lowest, costs = np.inf, []
    for W in scen:
        xs = scenario_nodes_ode(spec, x0, res.u_seq, W)
        assert np.all(xs[:, 1] >= -5 - 1e-4) and np.all(xs <= 5 + 1e-4)
        lowest = min(lowest, float(xs[:, 0].min()))
        costs.append(mm.scenario_cost(x0, res.u_seq, W)[0])
    assert 3.0 - 1e-4 <= lowest < 3.0 + 1e-3  # holds (RK4 against DOP853) and binds
    assert max(costs) <= res.cost + 1e-6 * (1 + res.cost)


def test_worst_case_search_stays_in_the_balls_and_never_loses(poly2):
    N = poly2.N
    mm = MinmaxNLP(poly2)
    rng = np.random.default_rng(3)
    x0 = np.array([2.0, -1.0])
    U = rng.uniform(-2, 2, (N, 2))
    centres, radii = rng.normal(size=(N, 2)), rng.uniform(0.2, 1.0, N)
    start = centres + radii[:, None] * np.array([1.0, 0.0])
    J0, _ = mm.scenario_cost(x0, U, start)
    W, J = mm.worst_case(x0, U, centres, radii, start)
    assert np.all(np.linalg.norm(W - centres, axis=1) <= radii + 1e-12)
    assert J >= J0
    # J is not beaten by random points of the balls (a local max that holds up)
    for _ in range(200):
        d = rng.normal(size=(N, 2))
        d *= (radii * rng.uniform(0, 1, N) ** 0.5)[:, None] / np.linalg.norm(d, axis=1, keepdims=True)
        assert mm.scenario_cost(x0, U, centres + d)[0] <= J + 1e-9
    # the gradient matches finite differences
    Jw, g = mm.scenario_cost(x0, U, centres)
    h, e = 1e-6, np.zeros((N, 2))
    e[3, 1] = h
    fd = (mm.scenario_cost(x0, U, centres + e)[0] - mm.scenario_cost(x0, U, centres - e)[0]) / (2 * h)
    assert fd == pytest.approx(g[3, 1], rel=1e-5)


def test_softened_problem_relaxes_an_infeasible_box_and_hard_fails(poly2):
    import copy

    from rampc_cli.plants.base import Box

    spec = copy.copy(poly2)
    spec.X = Box(np.full(2, -1.0), np.full(2, 1.0))  # from x0 = [3.5, −3.5] x1 cannot reach it in δ
    spec.Xf = spec.X
    N = spec.N
    sets = (np.tile([1.5, -1.0], (N, 1)), np.full(N, 0.5))
    soft = MinmaxNLP(spec, cuts=0, soft=1e3).solve(np.array([3.5, -3.5]), sets=sets)
    assert soft.success
    mm = MinmaxNLP(spec, cuts=0, soft=None)
    hard = mm.solve(np.array([3.5, -3.5]), sets=sets)
    assert not hard.success
    assert mm.nlp._cold is not None  # the failure was retried with IPOPT's default start


def test_refuses_set_constraints(poly2):
    with pytest.raises(ValueError, match="'set' needs a linear plant"):
        MinmaxNLP(poly2, constraints="set")
