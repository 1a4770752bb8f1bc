"""EAMPC Theorem 2 on the node sets the FHOCP imposes (issue 23): the recursion
``S_{i+1} ⊕ B(γ_i) ⊆ S_i`` read from ``node_sets``, (4.23) certified by interval enclosure,
and a shipped scenario whose check is ``guaranteed``; against hand-computed γ_i, a dense grid
of the one-step map and random points of the enclosed boxes."""

import numpy as np
import pytest

from conftest import SCENARIOS
from rampc_cli.config.errors import ScenarioError
from rampc_cli.guarantees.check import check_scenario
from rampc_cli.guarantees.eampc_terminal import StepModel, certify_step
from rampc_cli.plants.poly2 import drift_numpy
from rampc_cli.scenario import load_scenario

RECURSION = "Theorem 2: S_{i+1} ⊕ B(γ_i) ⊆ S_i, i = 1..N−1 (the imposed sets)"
STEP = "(4.23) x + BTh(x) + Tf(x) ∈ S_N ⊖ B(Tφ(NT)) on S_N ⊕ B(γ_{N−1})"
B = np.diag([2.0, 1.0])


def item(c, name):
    [it] = [i for i in c.items if i.name == name]
    return it


@pytest.mark.parametrize("name", ["poly2_eampc", "ode_eampc"])
def test_uniform_node_sets_break_the_recursion(name):
    """X̄_N at every node: S_N ⊕ B(γ_{N−1}) ⊄ S_{N−1} = S_N, by exactly γ_{N−1}."""
    c = check_scenario(load_scenario(str(SCENARIOS / f"{name}.yaml")))
    it = item(c, RECURSION)
    assert it.verdict.startswith("fails") and it.how == "analytic" and not c.guaranteed
    if name == "poly2_eampc":
        # γ_3 = Tφ(T) + 3TΛ by hand: φ(T) = 2.5·22.5·(0.05 + 0.002), Λ = 0.05·2.64·22.5
        g3 = 0.05 * 2.5 * 22.5 * 0.052 + 3 * 0.05 * (0.05 * (0.04 * 2.5 + 0.04 + 2.5) * 22.5)
        assert f"min margin {-g3:.4g}" in it.value
    assert not any(i.name.startswith("(4.22) X̄_N ⊕ B(γ_{N−1})") for i in c.items)


def test_per_step_node_sets_satisfy_the_recursion():
    scn = load_scenario(str(SCENARIOS / "poly2_eampc.yaml"), sets=["controller.node_sets=per_step"])
    assert item(check_scenario(scn), RECURSION).verdict == "holds"


def test_poly2_eampc_certified_is_guaranteed_by_analytic_and_certified_items():
    c = check_scenario(load_scenario(str(SCENARIOS / "poly2_eampc_certified.yaml")))
    assert c.verdict == "guaranteed", c.verdict
    for i in c.items:
        if i.section != "run time" and i.verdict:
            # l_x, f_max come from guarantees/common.certified_item (its how= lands separately)
            ok = ("analytic", "certified", "") if i.name.startswith(("l_x", "f_max")) else ("analytic", "certified")
            assert i.how in ok, (i.name, i.how)
            assert i.how or "certified ≤" in i.source
    assert item(c, STEP).verdict == "holds (certified)"


def test_one_step_map_on_a_dense_grid_stays_in_the_target():
    """Independent truth for the certified (4.23) of poly2_eampc_certified: g on 401² points."""
    scn = load_scenario(str(SCENARIOS / "poly2_eampc_certified.yaml"))
    cfg = scn.controller
    c = check_scenario(scn)
    S, tgt = item(c, STEP).source.split(";")[0].split(", ")
    s, t = float(S.split("±")[1]), float(tgt.split("±")[1])
    T = cfg.T
    xs = np.linspace(-s, s, 401)
    X1, X2 = np.meshgrid(xs, xs)
    P = np.c_[X1.ravel(), X2.ravel()]
    F = np.array([drift_numpy(p) for p in P])
    h = np.clip(-(np.linalg.inv(B) @ (P / T + F).T).T, -5, 5)
    g = P + T * h @ B.T + T * F
    assert np.max(np.abs(g)) <= t + 1e-3  # the target, printed to 4 digits


def test_enclosure_contains_the_map_at_random_points():
    plant = load_scenario(str(SCENARIOS / "poly2_eampc.yaml")).plant.build()
    m = StepModel.of(plant, 0.01)
    rng = np.random.default_rng(3)
    lo = rng.uniform(-5, 4, size=(50, 2))
    hi = lo + rng.uniform(0.01, 1.0, size=(50, 2))
    gl, gh, hl, hh = m.enclose_step(lo, hi)
    for k in range(50):
        pts = rng.uniform(lo[k], hi[k], size=(200, 2))
        for p in pts:
            g, u = m.g(p), m.h(p)
            assert np.all(gl[k] <= g) and np.all(g <= gh[k])
            assert np.all(hl[k] <= u) and np.all(u <= hh[k])


def test_a_violation_of_4_23_is_a_real_point():
    """poly2 at T = 0.05 with per-step sets: (4.23) fails, and the point reported fails."""
    plant = load_scenario(str(SCENARIOS / "poly2_eampc.yaml")).plant.build()
    m = StepModel.of(plant, 0.05)
    cert = certify_step(m, [-3.97] * 2, [3.97] * 2, [-2.81] * 2, [2.81] * 2)
    assert not cert.holds and cert.violation is not None
    g = m.g(cert.violation)
    assert np.max(np.abs(g)) > 2.81 and np.all(np.abs(cert.violation) <= 3.97)


def test_certified_terminal_set_that_cannot_exist_is_a_validation_error():
    """At §4.7's T = 0.05, γ_3 + Tφ(4T) = 1.16 exceeds what one step of |u| ≤ 5 removes."""
    with pytest.raises(ScenarioError, match=r"terminal_set.*no box s·X̄_N"):
        load_scenario(str(SCENARIOS / "poly2_eampc.yaml"), sets=["controller.terminal_set=certified"])


def test_certified_terminal_set_where_all_of_the_node_set_passes():
    """T = 0.002: (4.23) holds on all of X̄_N (s = 1): the same sets as tightened, guaranteed."""
    from rampc_cli.controllers.eampc import EampcController, node_bounds

    scn = load_scenario(str(SCENARIOS / "poly2_eampc_certified.yaml"),
                        sets=["controller.terminal_set=certified"])
    plant = scn.plant.build()
    ctl = EampcController(scn.controller, plant)
    lo, hi = node_bounds(scn.controller, plant.X, ctl.tight, plant)
    assert hi[-1] == pytest.approx(5.0 - ctl.tight.eps[-1]) and lo[-1] == pytest.approx(-hi[-1])
    assert check_scenario(scn).guaranteed


def test_poly2_eampc_certified_closed_loop_keeps_its_lemmas(tmp_path):
    """0.6 s (300 updates) as shipped: no monitor breaks, the dense truth stays in X and every
    update is solved (the recursive feasibility the check proves)."""
    from rampc_cli.runner import execute

    scn = load_scenario(str(SCENARIOS / "poly2_eampc_certified.yaml"), duration=0.6)
    out = execute(scn, tmp_path, rerun="off", logger="inline")
    assert out.status == "completed", out.error
    m = out.metrics
    assert m["updates"] == 300 and m["fallbacks"] == 0
    for name in ("sigma_error", "model_mismatch", "state_excursion", "input_excursion"):
        assert m[f"monitors.{name}.violations"] == 0, name
    assert 0 < m["monitors.sigma_error.worst_ratio"] < 1
    assert m["max_violation.x1"] == 0 and m["max_violation.x2"] == 0
