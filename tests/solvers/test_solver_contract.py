"""The Solver contract (docs/conventions.md "Contracts"): every OCP solver a shipped controller
builds has the one ``solve`` signature and ``reset``, returns one of the result family with a
``SolvePath``, and refuses a solve argument its problem has no place for; ``path`` is logged
as the plain strings of earlier versions."""

import inspect
import json

import numpy as np
import pytest

from conftest import SCENARIOS
from rampc_cli.interfaces import SolvePath, Solver, SolveResult, SolveStats
from rampc_cli.record.sink import dumps
from rampc_cli.scenario import load_scenario

SOLVE_KEYWORDS = ("x_ref", "u_ref", "w", "x_bounds", "warm")


def solver_of(name: str):
    scn = load_scenario(str(SCENARIOS / f"{name}.yaml"))
    plant = scn.plant.build()
    return scn.controller.build(plant).solver, np.asarray(scn.plant.x0, float)


# (scenario, solver class, arguments refused)
SOLVERS = [
    ("aircraft_nmpc", "CondensedQP", ()),
    ("poly2_nmpc", "MultipleShootingNLP", ()),
    ("aircraft_tube", "TubeQP", ("w", "x_bounds")),
    ("aircraft_multistage", "MultistageQP", ("w", "x_bounds")),
    ("poly2_multistage", "MultistageNLP", ("w",)),
    ("aircraft_minmax", "MinmaxQP", ()),
    ("poly2_minmax", "MinmaxNLP", ()),
]


@pytest.mark.parametrize("scenario, cls, refused", SOLVERS, ids=[s[1] for s in SOLVERS])
def test_every_ocp_solver_keeps_the_contract(scenario, cls, refused):
    solver, x0 = solver_of(scenario)
    assert type(solver).__name__ == cls
    assert isinstance(solver, Solver)
    assert isinstance(solver.path, SolvePath)
    params = inspect.signature(solver.solve).parameters
    assert all(params[k].kind is inspect.Parameter.KEYWORD_ONLY and params[k].default is None
               for k in SOLVE_KEYWORDS)
    assert not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())  # no **_ignored
    res = solver.solve(x0)
    assert isinstance(res, SolveResult) and isinstance(res, SolveStats)
    assert res.success and res.path in (solver.path, SolvePath.SOFT)
    N, n, m = solver.N, solver.spec.plant.n, solver.spec.plant.m
    assert res.u_seq.shape == (N, m) and res.x_pred.shape == (N + 1, n)
    assert np.isfinite(res.cost) and res.solve_time >= 0 and res.iterations >= 0
    for name in refused:
        value = np.zeros((N, n)) if name == "w" else (np.full((N, n), -1.0), np.full((N, n), 1.0))
        with pytest.raises(ValueError, match=f"takes no {name}"):
            solver.solve(x0, **{name: value})
    solver.reset()
    again = solver.solve(x0)  # reset forgets nothing the same measurement would answer differently
    np.testing.assert_allclose(again.u_seq, res.u_seq, atol=1e-6)


def test_the_condensed_qp_names_its_parameters():
    solver, x0 = solver_of("aircraft_nmpc")
    n, m, N = solver.n, solver.m, solver.N
    assert solver.n_params == len(solver.params(x0)) == 2 * n + N * n + m
    assert solver.F.shape == (N * m, solver.n_params) and solver.E.shape == (N * n, solver.n_params)
    assert np.array_equal(solver.A_ineq, solver.G[solver.constrained_rows])
    assert np.all(np.isfinite(solver.x_lo[solver.constrained_rows]) | np.isfinite(solver.x_hi[solver.constrained_rows]))


def test_qp_result_computes_cost_and_prediction_only_when_read():
    solver, x0 = solver_of("aircraft_nmpc")
    res = solver.solve(x0)
    assert res._cost is None and res._x_pred is None  # the input is known without them
    assert res.x_pred[0].tolist() == x0.tolist() and res._x_pred is not None
    assert res._cost is None
    assert res.cost == solver.cost_of(res.U, solver.params(x0))


def test_a_path_is_logged_as_its_string():
    for path in SolvePath:
        assert dumps({"path": path}) == dumps({"path": path.value})
        assert json.dumps({"path": path}) == json.dumps({"path": path.value})
        assert f"{path}" == path.value and path == path.value
    assert {p.value for p in SolvePath if p.solved} == {"qp", "nlp", "sqp", "ipopt_rescue", "explicit", "online"}
