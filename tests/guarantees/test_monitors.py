"""Run-time monitors (rampc_cli.guarantees.monitors): the lemmas' bounds against the simulated truth.

Outside Ω (Δ three times the amplitude the constants allow) Lemma 1 and the W_k sets must
break; inside Ω no bound may break over 10 000 estimator samples."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import SCENARIOS, rampc_in_process
from rampc_cli.guarantees.monitors import MAX_EVENTS, guarantee_note
from rampc_cli.record.mcap_read import read_mcap
from rampc_cli.runner import execute
from rampc_cli.scenario import load_scenario

AMPC = str(SCENARIOS / "aircraft_ampc.yaml")


def run(tmp_path, path, sets=(), duration=None):
    scn = load_scenario(path, list(sets), duration=duration)
    out = execute(scn, tmp_path, rerun="off", logger="inline")
    assert out.status == "completed", out.error
    return out, read_mcap(out.run_dir.mcap)


def test_disturbance_outside_omega_breaks_lemma1_and_the_w_sets(tmp_path):
    out, log = run(tmp_path, AMPC, ["disturbance.amplitude=[3, 3]"], duration=2.0)
    m = out.metrics
    for name in ("estimation_error", "w_set", "omega"):
        assert m[f"monitors.{name}.violations"] > 0 and m[f"monitors.{name}.worst_ratio"] > 1.0
    assert m["monitors.omega.worst_ratio"] == pytest.approx(3.0, rel=1e-6)  # ‖Δ‖ ≤ 3√2 = 3θ
    # the counts are those of the logged /monitor topics (value/bound recomputed here)
    msgs = log.messages["/monitor/estimation_error"]
    ratios = np.array([x["value"] / x["bound"] for x in msgs])
    assert m["monitors.estimation_error.violations"] == int(np.sum(ratios > 1 + 1e-9))
    warnings = [e["message"] for e in log.messages["/controller/event"]
                if e["level"] == "warning" and "monitor estimation_error" in e["message"]]
    assert len(warnings) == MAX_EVENTS
    # the first sample is exempt (σ̂ = 0 on [0, T_s)): Lemma 1 holds after it only
    assert min(x["t"] for x in msgs) == pytest.approx(0.01)


@pytest.mark.slow
def test_inside_omega_no_bound_breaks_over_10000_samples(tmp_path):
    """100 s of aircraft_ampc at T_s = 0.01 (10 000 estimator samples), as shipped."""
    out, log = run(tmp_path, AMPC, duration=100.0)
    assert len(log.messages["/monitor/estimation_error"]) >= 9999
    for name in ("estimation_error", "w_set", "omega", "state_excursion", "input_excursion"):
        assert out.metrics[f"monitors.{name}.violations"] == 0, name
    assert 0.3 < out.metrics["monitors.estimation_error.worst_ratio"] < 1.0


def test_inside_omega_no_bound_breaks_with_fewer_replans(tmp_path):
    """The same 10 000 samples with a re-plan every 0.5 s (the lemmas do not depend on δ)."""
    out, log = run(tmp_path, AMPC, ["controller.period=0.5"], duration=100.0)
    assert len(log.messages["/monitor/estimation_error"]) >= 9999
    for name in ("estimation_error", "w_set", "omega"):
        assert out.metrics[f"monitors.{name}.violations"] == 0, name


def test_eampc_lemmas_hold_on_poly2_and_break_with_a_too_small_l_x(tmp_path):
    out, log = run(tmp_path, str(SCENARIOS / "poly2_eampc.yaml"), duration=1.0)
    for name in ("sigma_error", "model_mismatch"):
        assert out.metrics[f"monitors.{name}.violations"] == 0
    mm = log.messages["/monitor/model_mismatch"][0]
    assert mm["bound"] == pytest.approx(0.05 * 2.5 * 22.5 * (0.05 + 0.002))  # Tφ(T), §4.7
    small, _ = run(tmp_path / "small", str(SCENARIOS / "poly2_eampc.yaml"),
                   ["controller.l_x=0.01", "controller.f_max=12.5"], duration=1.0)
    assert small.metrics["monitors.sigma_error.violations"] > 0


def test_the_run_says_a_bound_broke(tmp_path):
    res = rampc_in_process("run", AMPC, "--out", tmp_path, "--rerun", "off", "--duration", "1",
                           "--set", "disturbance.amplitude=[3, 3]")
    assert res.returncode == 0, res.stderr
    line = next(t for t in res.stdout.splitlines() if t.startswith("monitors:"))
    assert "no guarantee claimed" in line and "estimation_error" in line
    note = guarantee_note({"monitors.w_set.violations": 3}, {"guaranteed": True})
    assert note == "monitors: its controller claims a guarantee (rampc check) and broke a monitored bound: w_set ×3"
    assert guarantee_note({"monitors.w_set.violations": 0}, {"guaranteed": True}) is None
