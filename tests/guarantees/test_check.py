"""``rampc check`` (rampc_cli.guarantees): each assumption of the controller's theorem with a
verdict, against independent numbers (the dissertation's printed constants, closed forms)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import SCENARIOS, rampc_in_process
from rampc_cli.guarantees.check import check_scenario, table
from rampc_cli.guarantees.eampc import eampc_sets
from rampc_cli.runner import execute
from rampc_cli.scenario import load_scenario

SCENARIO_FILES = sorted(SCENARIOS.glob("*.yaml"))


def items(check, prefix):
    found = [i for i in check.items if i.name.startswith(prefix)]
    assert found, [i.name for i in check.items]
    return found[0]


def with_tightening(scn, mode):
    """The scenario with EAMPC's ``tightening`` set to ``mode``."""
    return scn.model_copy(update={"controller": scn.controller.model_copy(update={"tightening": mode})})


def test_poly2_theory_sets_are_the_printed_4_21():
    """ε_i = (i+1)Tφ(T) + Σ_{p<i} pTΛ(T) with the dissertation's printed φ(τ) = 56.25(τ + 0.002)
    and Λ = 2.97 (§4.7): 5, 4.708, 4.413, 3.970, 3.378; the example's 4.85, 4.56, 4.12, 3.52."""
    T, N = 0.05, 4
    Tphi, TLam = T * 56.25 * (T + 0.002), T * 2.97
    closed = [0.0] + [(i + 1) * Tphi + sum(p * TLam for p in range(i)) for i in range(1, N + 1)]
    s = eampc_sets(2.5, 12.5, 10.0, T, 0.04, N, "theory")
    np.testing.assert_allclose(s["eps"], closed, rtol=1e-12)
    np.testing.assert_allclose(5 - s["eps"], [5, 4.708, 4.413, 3.970, 3.378], atol=6e-4)
    assert s["eps"][1] == pytest.approx(2 * Tphi)
    ex = eampc_sets(2.5, 12.5, 10.0, T, 0.04, N, "example")
    np.testing.assert_allclose(5 - ex["eps"][1:], [4.85, 4.56, 4.12, 3.52], atol=6e-3)

    scn = with_tightening(load_scenario(str(SCENARIOS / "poly2_eampc.yaml")), "theory")
    c = check_scenario(scn)
    sets = items(c, "ε_0..ε_4 [tightening: theory]")
    np.testing.assert_allclose([float(v) for v in sets.value.split(", ")], closed, rtol=1e-3)
    assert sets.verdict == "holds" and not sets.heuristic
    widths = items(c, "X̄_0..X̄_4")
    assert widths.value == "5, 4.707, 4.413, 3.97, 3.378"


def test_poly2_example_tightening_is_heuristic_and_l_x_is_wrong():
    scn = load_scenario(str(SCENARIOS / "poly2_eampc.yaml"), ["controller.tightening=example"])
    c = check_scenario(scn)
    lx = items(c, "l_x (4.6)")
    # certified: sup ‖∂f/∂x‖∞ = 8 and max ‖f‖∞ = 15 in closed form (poly2's manual page)
    assert lx.value == "2.5" and lx.verdict == "wrong (2.5 < the certified lower bound 8)"
    assert "certified ≤ 8" in lx.source and "(lower bound 8, gap" in lx.source and "over X" in lx.source
    assert items(c, "f_max (4.7)").verdict == "wrong (12.5 < the certified lower bound 15)"
    sets = items(c, "ε_0..ε_4 [tightening: example]")
    assert sets.heuristic and items(c, "X̄_0..X̄_4").value == "5, 4.854, 4.559, 4.116, 3.524"
    assert c.verdict.startswith("heuristic: l_x = 2.5 below the certified lower bound 8")
    assert "tightening: example" in c.verdict and not c.guaranteed
    # just above the true constant: l_x holds (certified), and the printed (4.21) then empties
    # a set (docs §5); the exact sup 8 itself can be bracketed, never certified
    c8 = check_scenario(with_tightening(load_scenario(str(SCENARIOS / "poly2_eampc.yaml"),
                                                      ["controller.l_x=8.01", "controller.f_max=40"]), "theory"))
    assert items(c8, "l_x (4.6)").verdict == "holds (certified)"
    assert items(c8, "f_max (4.7)").verdict == "holds (certified)"
    assert items(c8, "ε_0..ε_4").verdict.startswith("fails (X̄_")


def test_crane_lampc_reports_the_heuristic_with_the_failing_conditions():
    c = check_scenario(load_scenario(str(SCENARIOS / "crane_lampc.yaml")))
    eps, ls = items(c, "ε (Lemma 1)"), items(c, "L_s (3.7)")
    assert eps.value == "0.01" and "max 4.85" in eps.source and eps.verdict.startswith("wrong")
    assert ls.value == "0.02" and "max 1.62" in ls.source and ls.verdict.startswith("wrong")
    assert "7776 points" in eps.source
    t312 = items(c, "(3.12) with the theory constants")
    assert t312.verdict.startswith("fails (X_1 is empty: r_1 = 9.70")
    t316 = items(c, "(3.16)")
    assert t316.verdict.startswith("fails") and "x = (0, 0, -0.6, 0)" in t316.verdict
    assert c.verdict.startswith("heuristic: ε = 0.01")
    for part in ("empties X_1", "(3.16) fails", "heuristic back-offs"):
        assert part in c.verdict


def test_ampc_bounds_and_an_omega_the_disturbance_leaves():
    c = check_scenario(load_scenario(str(SCENARIOS / "aircraft_ampc.yaml")))
    theta = items(c, "θ = l_Δ X̄ + b_Δ")
    assert float(theta.value) == pytest.approx(np.sqrt(2), rel=1e-3) and theta.verdict == "holds"
    gamma = items(c, "γ(T_s)")
    r = 0.4 * np.pi * np.sqrt(2)  # r = b_Δt = max ‖∂Δ/∂t‖ = 0.4π‖[1, 1]‖
    assert float(items(c, "r (2.11)").value) == pytest.approx(r, rel=1e-3)
    assert float(gamma.value) == pytest.approx(2 * r * 0.01 + (1 - np.exp(-0.01)) * np.sqrt(2), rel=1e-3)
    assert "node constraints softened" in c.verdict
    big = check_scenario(load_scenario(str(SCENARIOS / "aircraft_ampc.yaml"),
                                       ["disturbance.amplitude=[3, 3]"]))
    assert items(big, "θ = l_Δ X̄ + b_Δ").verdict.startswith("fails (max ‖Δ‖ = 4.243 > θ")
    assert items(big, "b_Δ").verdict.startswith("wrong")


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=[p.stem for p in SCENARIO_FILES])
def test_every_shipped_scenario_has_its_table(path):
    c = check_scenario(load_scenario(str(path))).as_dict()
    lines = table(c)
    assert lines[0].startswith(f"check: {c['controller']}")
    assert lines[-1].startswith(("  verdict: guaranteed", "  verdict: heuristic: "))
    for it in c["items"]:
        assert it["verdict"] == "" or it["verdict"].startswith(
            ("holds", "fails (", "wrong (", "unproven (", "not checked (", "heuristic (", "none claimed", "softened",
             "robust only", "not covered")), it


@pytest.mark.parametrize("stem", ["poly2_eampc", "crane_lampc", "aircraft_ampc"])
def test_cli_check_prints_the_table(stem):
    res = rampc_in_process("check", SCENARIOS / f"{stem}.yaml")
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[-1].startswith("  verdict: ")
    js = rampc_in_process("check", SCENARIOS / f"{stem}.yaml", "--json")
    assert json.loads(js.stdout)["verdict"] == res.stdout.splitlines()[-1].split("verdict: ", 1)[1]


def test_the_check_is_in_the_manifest_and_in_show(tmp_path):
    scn = load_scenario(str(SCENARIOS / "aircraft_tube.yaml"), duration=0.3)
    out = execute(scn, tmp_path, rerun="off", logger="inline")
    manifest = json.loads(out.run_dir.manifest_path.read_text())
    assert manifest["check"]["verdict"] == check_scenario(scn).verdict
    res = rampc_in_process("show", out.run_dir.path)
    assert res.returncode == 0 and f"  verdict: {manifest['check']['verdict']}" in res.stdout


def test_twolink_l_x_is_wrong_against_its_certificate():
    """Issue 22: the plant's sampled l_x = 213.3 is below sup ‖∂f/∂x‖∞ (≥ 230.38 by a local
    search at x = (−π, −0.1545, 2, −2)); the check brackets it by a certificate."""
    import re

    c = check_scenario(load_scenario(str(SCENARIOS / "twolink_eampc.yaml")))
    lx = items(c, "l_x (4.6)")
    assert lx.value == "213.3" and lx.verdict.startswith(("wrong (", "unproven ("))
    upper = float(re.search(r"certified ≤ ([0-9.]+)", lx.source).group(1))
    lower = float(re.search(r"lower bound ([0-9.]+)", lx.source).group(1))
    assert upper >= 230.38 and 213.3 < lower <= upper
    assert items(c, "f_max (4.7)").verdict == "holds (certified)"  # l_x · π = 670 ≥ the certified 219
    assert "l_x = 213.3 below the certified lower bound" in c.verdict


def test_a_value_inside_the_bracket_is_unproven_and_heuristic():
    from rampc_cli.guarantees.common import certified_verdict
    from rampc_cli.solvers.certified import Certificate

    cert = Certificate("l_x", "inf", upper=10.0, lower=9.0, argmax=[], seconds=0.0, boxes=1,
                       rel_gap=0.05, budget=1.0)
    assert certified_verdict("l_x", 8.9, cert)[0].startswith("wrong (")
    v, heur, short = certified_verdict("l_x", 9.5, cert)
    assert v.startswith("unproven (") and heur and "unproven" in short
    assert certified_verdict("l_x", 10.0, cert) == ("holds (certified)", False, "")
    assert certified_verdict("l_x", 9.5, cert, analytic=True)[0].startswith("holds (analytic")
