"""``backend.method: exact``: the closed-form truth of a linear plant under an exosystem
disturbance (rampc_cli/backends/exact.py), against the solution written out by hand and
against an independent adaptive integration at tight tolerances."""

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp

from conftest import SCENARIOS
from rampc_cli.backends.disturbances import Zero, plant_disturbance
from rampc_cli.backends.exact import exosystem
from rampc_cli.backends.sim import SimConfig
from rampc_cli.config.errors import ScenarioError
from rampc_cli.plants.double_integrator import DoubleIntegratorConfig
from rampc_cli.scenario import Scenario, load_scenario


def sim(plant, spec, x0, method="exact"):
    return SimConfig(method=method, rtol=1e-13, atol=1e-15).build(plant, plant_disturbance(spec, plant), x0)


def test_the_double_integrator_under_a_sinusoid_is_its_solution_by_hand():
    """ẋ₁ = x₂ + Δ₁, ẋ₂ = u + Δ₂, Δ = a sin(ωt + φ) + c: integrated twice by hand, on two
    held intervals (the second starts at t₀ = 0.3, where the phase is ωt₀ + φ)."""
    plant = DoubleIntegratorConfig(x0=[0.2, -0.1]).build()
    a, c, f, phi = np.array([0.3, -0.7]), np.array([0.05, 0.2]), 0.8, 0.4
    spec = Scenario.model_validate({**yaml.safe_load((SCENARIOS / "aircraft_nmpc.yaml").read_text()),
                                    "disturbance": {"type": "sinusoid", "amplitude": a.tolist(),
                                                    "frequency": f, "phase": phi, "offset": c.tolist()}}).disturbance
    w = 2 * np.pi * f
    backend = sim(plant, spec, [0.2, -0.1])
    backend.reset()

    def by_hand(x, u, t0, tau):
        p = w * t0 + phi  # the phase at the interval's start
        x2 = x[1] + (u + c[1]) * tau + a[1] / w * (np.cos(p) - np.cos(w * tau + p))
        x1 = (x[0] + x[1] * tau + (u + c[1]) * tau**2 / 2
              + a[1] / w * (tau * np.cos(p) - (np.sin(w * tau + p) - np.sin(p)) / w)
              + c[0] * tau + a[0] / w * (np.cos(p) - np.cos(w * tau + p)))
        return np.array([x1, x2])

    x, t0 = np.array([0.2, -0.1]), 0.0
    for u, t1 in ((0.5, 0.3), (-0.25, 0.7)):
        _, info = backend.advance(np.array([u]), t1)
        ts, xs = info["segment"]
        expected = np.array([by_hand(x, u, t0, t - t0) for t in ts])
        np.testing.assert_allclose(xs, expected, rtol=0, atol=1e-13)
        x, t0 = expected[-1], t1


@pytest.mark.parametrize("disturbance", [
    {"type": "none"},
    {"type": "multisine", "amplitudes": [[0.4, -0.2], [0.1, 0.3]], "frequencies": [0.3, 1.7],
     "phases": [[0.1, 2.0], [-1.0, 0.5]], "offset": [0.02, -0.01]},
    {"type": "affine_state", "matrix": [[-0.3, 0.1], [0.2, -0.4]],
     "plus": {"type": "sinusoid", "amplitude": [1.0, 1.0], "frequency": 0.2}},
    [{"type": "sinusoid", "amplitude": [0.5, 0.0], "frequency": 0.5, "phase": 1.0},
     {"type": "affine_state", "matrix": [[0.1, 0.0], [0.0, 0.1]]}],
], ids=["none", "multisine", "affine-plus-sinusoid", "list"])
def test_the_aircraft_agrees_with_an_independent_tight_integration(disturbance):
    data = {**yaml.safe_load((SCENARIOS / "aircraft_nmpc.yaml").read_text()), "disturbance": disturbance}
    scn = Scenario.model_validate(data)
    plant = scn.plant.build()
    delta = plant_disturbance(scn.disturbance, plant)
    backend = sim(plant, scn.disturbance, scn.plant.x0)
    backend.reset()
    rng = np.random.default_rng(3)
    x, t = np.array(scn.plant.x0, float), 0.0
    for _ in range(20):
        u = rng.uniform(-1, 1, 1)
        _, info = backend.advance(u, round(t + 0.1, 12))
        ts, xs = info["segment"]
        ref = solve_ivp(lambda s, z, u=u: plant.A @ z + plant.B @ u + delta(s, z), (t, ts[-1]), x,
                        method="DOP853", rtol=1e-13, atol=1e-15, t_eval=ts)
        np.testing.assert_allclose(xs, ref.y.T, rtol=0, atol=1e-11)
        x, t = ref.y[:, -1], ts[-1]


def test_a_disturbance_entering_through_E_is_integrated_exactly(tmp_path):
    """A linear `ode` plant, Δ ∈ R¹ entering through E = [0; 2]: the exosystem is E's image."""
    path = tmp_path / "lin.yaml"
    path.write_text(yaml.safe_dump({
        "name": "lin", "duration": 1.0,
        "plant": {"type": "ode", "states": [{"name": "p", "min": -5, "max": 5}, {"name": "v", "min": -5, "max": 5}],
                  "inputs": [{"name": "a", "min": -1, "max": 1}], "rhs": {"p": "v", "v": "-p - 0.2*v + a"},
                  "x0": [0.5, 0.0], "disturbance_input": [[0.0], [2.0]]},
        "controller": {"type": "nmpc", "horizon": 0.5, "period": 0.1,
                       "cost": {"type": "quadratic", "Q": [1, 1], "R": [0.1]}},
        "disturbance": {"type": "sinusoid", "amplitude": [0.3], "frequency": 0.5, "phase": 0.2},
        "backend": {"type": "sim", "method": "exact"}}))
    scn = load_scenario(str(path))
    plant = scn.plant.build()
    assert plant.is_linear
    delta = plant_disturbance(scn.disturbance, plant)
    backend = sim(plant, scn.disturbance, scn.plant.x0)
    backend.reset()
    _, info = backend.advance(np.array([0.4]), 0.5)
    ts, xs = info["segment"]
    ref = solve_ivp(lambda s, z: plant.A @ z + plant.B @ [0.4] + delta(s, z), (0, 0.5), [0.5, 0.0],
                    method="DOP853", rtol=1e-13, atol=1e-15, t_eval=ts)
    np.testing.assert_allclose(xs, ref.y.T, rtol=0, atol=1e-12)
    assert np.allclose(delta(0.3, xs[0]), [0.0, 2 * 0.3 * np.sin(np.pi * 0.3 + 0.2)])


def test_exact_is_refused_where_it_does_not_apply_at_its_line(tmp_path):
    path = tmp_path / "crane.yaml"
    path.write_text((SCENARIOS / "crane_nmpc.yaml").read_text() + "\n")
    text = yaml.safe_load(path.read_text())
    text["backend"] = {"type": "sim", "method": "exact"}
    path.write_text(yaml.safe_dump(text, sort_keys=False))
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(path))
    (problem,) = err.value.problems
    line = next(i for i, t in enumerate(path.read_text().splitlines(), 1) if "method: exact" in t)
    assert (problem.path, problem.line, problem.field) == (str(path), line, "backend.method"), str(problem)
    assert "linear plant" in problem.message and "DOP853" in problem.message
    assert exosystem(object(), 2, 2) is None  # a type it does not know (a plugin's): no exosystem
    assert exosystem(Zero(2), 2, 2).S.shape == (0, 0)


def test_a_run_caches_one_propagator_per_interval_length():
    """100 intervals of 0.1 s whose lengths differ in the last bits (t accumulates) share one
    matrix exponential."""
    scn = load_scenario(str(SCENARIOS / "aircraft_nmpc.yaml"), ["backend.method=exact"])
    plant = scn.plant.build()
    backend = sim(plant, scn.disturbance, scn.plant.x0)
    backend.reset()
    t = 0.0
    for _ in range(100):
        t += 0.1
        backend.advance(np.array([0.0]), t)
    assert len(backend._exact._powers) == 1
