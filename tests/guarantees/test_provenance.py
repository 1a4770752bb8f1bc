"""Provenance decides the verdict (issue 23 items 1–2): every check item says how it was
obtained; ``guaranteed`` needs every item analytic or certified; Δ's constants are checked
against closed-form bounds, never a sample grid; a backend whose plant is not the
controller's model makes the mismatch part of the check."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import SCENARIOS, rampc_in_process
from rampc_cli.guarantees.check import PROVENANCE, Check, check_scenario, table
from rampc_cli.scenario import load_scenario

SCENARIO_FILES = sorted(SCENARIOS.glob("*.yaml"))


def item(check, prefix):
    found = [i for i in check.items if i.name.startswith(prefix)]
    assert found, [i.name for i in check.items]
    return found[0]


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=[p.stem for p in SCENARIO_FILES])
def test_every_item_of_every_shipped_scenario_says_how_it_was_obtained(path):
    c = check_scenario(load_scenario(str(path)))
    assert not [i.name for i in c.items if i.how not in PROVENANCE]
    d = c.as_dict()
    assert all(it["how"] in PROVENANCE for it in d["items"])  # it lands in every manifest's check
    if c.guaranteed:  # guaranteed rests on proofs only
        assert all(i.how in ("analytic", "certified") for i in c.items if i.section != "run time")


def test_the_verdict_follows_the_weakest_provenance():
    c = Check("x", "a theorem")
    c.add("constants", "a", "1", "closed form", "holds", how="analytic")
    c.add("constants", "b", "2", "interval bound", "holds (certified)", how="certified")
    c.add("run time", "Lemma", "", "", "not checked (a run-time fact: monitor m)", how="not checked")
    assert c.verdict == "guaranteed"
    c.add("constants", "c", "3", "grid", "holds", how="sampled")
    c.add("constants", "d", "4", "the scenario", "holds", how="given")
    assert not c.guaranteed
    assert c.verdict == "heuristic: only sampled: c; given, not proven: d"
    c.add("constants", "e", "5", "", "holds")  # no provenance stated: never a proof
    assert c.verdict.endswith("; no provenance stated: e")
    lines = table(c.as_dict())
    assert "    a = 1 [analytic; closed form]: holds" in lines
    assert "    c = 3 [sampled; grid]: holds" in lines
    assert "    e = 5 [no provenance]: holds" in lines
    with pytest.raises(ValueError, match="how='guessed'"):
        c.add("constants", "f", "", "", "holds", how="guessed")


def test_a_fast_sinusoid_is_not_zero_on_a_sample_grid():
    """Issue 23 (a): a 100 Hz sine sampled every 5 ms is 0; its amplitude 3√2 is not."""
    scn = load_scenario(str(SCENARIOS / "aircraft_tube.yaml"),
                        ["disturbance.amplitude=[3.0, 3.0]", "disturbance.frequency=100"])
    c = check_scenario(scn)
    theta = item(c, "θ = l_Δ X̄ + b_Δ")
    assert theta.how == "analytic" and "analytic max ‖Δ‖ = 4.243" in theta.source
    assert theta.verdict == f"fails (max ‖Δ‖ = 4.243 > θ by {np.hypot(3, 3) - np.sqrt(0.5):.4g})"
    lt = item(c, "l_t (2.4)")  # 2π·100·3√2 = 2665.7
    assert lt.verdict.startswith("wrong (given 0.8886 < the analytic sup 2666")
    assert not c.guaranteed and "θ = l_Δ X̄ + b_Δ (2.6) fails" in c.verdict


def test_a_wrong_given_rate_bound_breaks_r_and_gamma():
    """Issue 23 (b): b_Δt = 0.1 < max ‖∂Δ/∂t‖ = 0.4π√2; r and γ computed from it are below
    what (2.11) gives with Δ's analytic bounds (the run breaks Lemma 1 209 times)."""
    c = check_scenario(load_scenario(str(SCENARIOS / "aircraft_ampc.yaml"),
                                     ["controller.uncertainty.b_delta_t=0.1"]))
    rate = 0.4 * np.pi * np.sqrt(2)
    dt = item(c, "l_Δt, b_Δt")
    assert dt.how == "analytic" and dt.verdict.startswith(f"wrong (0.1 < the analytic sup {rate:.4g} at ‖x‖ = 0")
    r, g = item(c, "r (2.11)"), item(c, "γ(T_s)")
    assert r.verdict == f"wrong (r = 0.1 < {rate:.4g}, what (2.11) gives with Δ's analytic bounds)"
    need_g = 2 * rate * 0.01 + (1 - np.exp(-0.01)) * np.sqrt(2)
    assert g.verdict.startswith(f"wrong (γ(T_s) = 0.01607 < {need_g:.4g}")
    for part in ("l_Δt, b_Δt = 0, 0.1 below", "r = 0.1 below", "γ(T_s) = 0.01607 below"):
        assert part in c.verdict
    ok = check_scenario(load_scenario(str(SCENARIOS / "aircraft_ampc.yaml")))
    assert item(ok, "r (2.11)").verdict == "holds" and item(ok, "γ(T_s)").verdict == "holds"
    assert item(ok, "l_Δx, b_Δx").verdict == "holds"


def test_an_override_below_the_box_extent_is_wrong():
    c = check_scenario(load_scenario(str(SCENARIOS / "aircraft_ampc.yaml"), ["controller.uncertainty.X_bar=1.0"]))
    assert item(c, "X̄ = max").verdict == "wrong (1 < 2.828)"


class _PluginSine:
    """A disturbance config as a plugin might give it: ``build`` only, no closed-form bounds."""

    type = "plugin_sine"

    def build(self, n):
        return lambda t, x: np.full(n, 0.5 * np.sin(t))


def test_a_disturbance_without_closed_form_bounds_is_sampled_and_heuristic():
    scn = load_scenario(str(SCENARIOS / "aircraft_ampc.yaml"))
    scn = scn.model_copy(update={"disturbance": _PluginSine()})
    c = check_scenario(scn)
    theta = item(c, "θ = l_Δ X̄ + b_Δ")
    assert theta.how == "sampled" and theta.verdict.startswith("unproven (the sampled max 0.7071")
    assert item(c, "l_Δt, b_Δt").how == "not checked"
    assert item(c, "r (2.11)").verdict.startswith("not checked (Δ has no closed-form bounds")
    assert "θ only sampled" in c.verdict and not c.guaranteed


def test_the_pincherx_plant_is_not_its_model():
    """Issue 23 item 2: on pincherx_sim the servos are the plant, the task-space integrator
    (f ≡ 0) the model: the l_x = 0.01 certified on f ≡ 0 says nothing about them; the open-loop
    mismatch shows it (a slope ≈ 0.2 /s, 20 × the budget)."""
    c = check_scenario(load_scenario(str(SCENARIOS / "pincherx_reach.yaml")))
    m = item(c, "model–plant mismatch (backend pincherx_sim)")
    assert m.how == "sampled" and m.heuristic and "40 open-loop intervals" in m.source
    worst = float(m.value.split("δ_k = ")[1].split(",")[0])
    assert 0.1 < worst < 2.0  # f_max = 2 covers the mismatch itself …
    assert m.verdict.startswith("wrong (") and "l_x = 0.01 < the sampled" in m.verdict  # … l_x does not
    assert "model–plant mismatch: l_x = 0.01 < the sampled" in c.verdict and not c.guaranteed
    # a --set that changes the plant (the servos) and not the model: f_max is broken too
    big = check_scenario(load_scenario(str(SCENARIOS / "pincherx_reach.yaml"),
                                       ["backend.vibration=[0.05, 0.05, 0.05, 0.05]"]))
    assert "f_max = 2 < the sampled" in item(big, "model–plant mismatch").verdict
    hw = check_scenario(load_scenario(str(SCENARIOS / "pincherx_reach_hw.yaml")))
    assert item(hw, "model–plant mismatch (backend dynamixel)").verdict.startswith("not covered:")
    assert "not covered: model–plant mismatch" in hw.verdict
    sim = check_scenario(load_scenario(str(SCENARIOS / "aircraft_ampc.yaml")))  # sim: the model itself
    assert not [i for i in sim.items if i.name.startswith("model–plant")]


def test_cli_check_shows_the_provenance():
    res = rampc_in_process("check", SCENARIOS / "aircraft_tube.yaml", "--set", "disturbance.amplitude=[3.0, 3.0]",
                           "--set", "disturbance.frequency=100")
    assert res.returncode == 0, res.stderr
    assert "[analytic; θ from the given constants; analytic max ‖Δ‖ = 4.243" in res.stdout
    assert res.stdout.splitlines()[-1].startswith("  verdict: heuristic: θ = l_Δ X̄ + b_Δ (2.6) fails")


def test_aircraft_x_f_equal_to_x_is_invariant_under_no_terminal_law():
    """Assumption 2 (ii) with X_f = X (the dissertation: "can be verified"): on the face x1 = 2
    the field ẋ1 = −0.1686 x1 + 0.9562 x2 + w1 has no input, and at x2 = 2, w1 = θ = √2 it
    points out by −0.3372 + 1.9124 + 1.4142 = 2.989, whatever h is."""
    c = check_scenario(load_scenario(str(SCENARIOS / "aircraft_ampc.yaml")))
    a2 = item(c, "Assumption 2")
    out = -0.1686 * 2 + 0.9562 * 2 + 1.41421357
    assert a2.how == "analytic" and a2.verdict.endswith(f"best margin {-out:.4g})")
    assert a2.verdict.startswith("fails (no linear h") and "Assumption 2 fails" in c.verdict


def test_a_feedback_terminal_law_does_not_make_open_loop_min_max_recursively_feasible():
    """A thin box X_f = [−2, 2] × [−0.2, 0.2] is invariant on the aircraft under h(x) = Kx for a
    small Δ, but Problem 2's inputs are open loop, and under h ≡ 0 it is not: on x2 = 0.2 at
    x1 = −2 the field is 0.8004 − 0.0679 + θ > 0."""
    scn = load_scenario(str(SCENARIOS / "aircraft_ampc.yaml"), [
        "controller.terminal_set={lower: [-2, -0.2], upper: [2, 0.2]}", "disturbance.amplitude=[0.05, 0.05]",
        "controller.uncertainty.b_delta=0.0707107", "controller.uncertainty.l_t=0.0888577",
        "controller.uncertainty.b_delta_t=0.0888577"])
    a2 = item(check_scenario(scn), "Assumption 2")
    out = 0.4002 * 2 - 0.3393 * 0.2 + 0.0707107
    assert a2.value.startswith("h(x) = Kx") and a2.heuristic and a2.how == "analytic"
    assert a2.verdict.startswith("unproven (h keeps X_f invariant, but it is a state feedback")
    assert a2.verdict.endswith(f"margin {-out:.4g})")


def test_the_certified_ampc_scenario_is_guaranteed_and_h_0_keeps_x_f(tmp_path):
    import json

    from rampc_cli.runner import execute

    scn = load_scenario(str(SCENARIOS / "ode_ampc_certified.yaml"))
    c = check_scenario(scn)
    assert c.verdict == "guaranteed", c.verdict
    assert {i.how for i in c.items if i.section != "run time"} <= {"analytic", "certified"}
    a2 = item(c, "Assumption 2")
    assert a2.value == "h ≡ 0 (an input Problem 2 holds)" and "margin 0.8929" in a2.source
    # independent: the open-loop field on a fine grid of every face of X, against every
    # direction of w on the circle ‖w‖ = θ, points into the box by 1.6 − θ at least
    plant = scn.plant.build()
    A = np.array([[-1.0, 0.2], [0.1, -1.0]])
    assert np.allclose(plant.A, A) and plant.is_linear
    theta = 0.7071068
    W = theta * np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 73)])
    worst = -np.inf
    for i in range(2):
        for side in (1.0, -1.0):
            X = np.zeros((201, 2))
            X[:, i], X[:, 1 - i] = 2.0 * side, np.linspace(-2.0, 2.0, 201)
            worst = max(worst, float(np.max(side * ((X @ A.T)[:, None, :] + W[None, :, :])[..., i])))
    assert worst == pytest.approx(-(1.6 - theta), abs=1e-6)
    # a short run: the monitors of Lemmas 1–2 hold, no fallback, and the manifest records it
    out = execute(load_scenario(str(SCENARIOS / "ode_ampc_certified.yaml"), duration=2.0), tmp_path,
                  rerun="off", logger="inline")
    manifest = json.loads(out.run_dir.manifest_path.read_text())
    assert manifest["check"]["verdict"] == "guaranteed"
    assert all(it["how"] for it in manifest["check"]["items"])
    metrics = out.metrics
    assert metrics["fallbacks"] == 0 and metrics["max_violation.x1"] == 0 and metrics["max_violation.x2"] == 0
    for mon in ("estimation_error", "w_set", "omega"):
        assert metrics[f"monitors.{mon}.violations"] == 0 and metrics[f"monitors.{mon}.worst_ratio"] <= 1.0
