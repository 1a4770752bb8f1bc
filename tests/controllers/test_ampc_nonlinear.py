"""AMPC and min-max MPC on a nonlinear plant (issue 15 item 4): the shipped poly2 scenarios,
closed loop, read back from their MCAP logs — Lemma 1 and Lemma 2 on the dense true
trajectory, constraints, the logged gap of the inner max, AMPC against min-max over Ω and
nominal NMPC, determinism, and the refusals of what the NLP path cannot do."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from pydantic import ValidationError

from conftest import load
from conftest import run_logged as run
from rampc_cli.backends.disturbances import build_disturbance
from rampc_cli.scenario import Scenario

NAMES = ["poly2_ampc", "poly2_minmax", "poly2_nmpc_disturbed"]




@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return {n: run(tmp_path_factory, load(n), n) for n in NAMES}


def test_ampc_beats_minmax_over_omega_and_nominal_nmpc(runs):
    a, mm, nm = (runs[n][0].metrics for n in NAMES)
    assert a["total_cost"] < 0.95 * mm["total_cost"] < 0.95 * nm["total_cost"]
    assert a["rms.x1"] < 0.8 * mm["rms.x1"] and a["rms.x2"] < 0.85 * mm["rms.x2"]
    assert a["final_state_norm"] < 0.5 * mm["final_state_norm"]


def test_lemma1_on_the_nonlinear_closed_loop(runs):
    """‖Δ(t, x(t)) − σ̂(t)‖ ≤ γ(T_s) on every sample interval after the first (RK4 estimator)."""
    _, log = runs["poly2_ampc"]
    delta = build_disturbance(Scenario.model_validate(log.scenario).disturbance, 2)
    g = log.messages["/estimator/gamma"][0]["gamma"]
    _, sig = log.series("/estimator/sigma_hat", "sigma_hat")
    segs = log.messages["/truth/segment"]
    assert len(segs) == 1000
    worst = 0.0
    for i in range(1, len(segs)):
        t, x = np.asarray(segs[i]["t"]), np.asarray(segs[i]["x"])
        D = np.array([delta(tt, xx) for tt, xx in zip(t, x)])
        worst = max(worst, np.linalg.norm(D - sig[i], axis=1).max())
    assert 0.1 * g < worst <= g


def test_true_delta_stays_in_the_logged_sets_and_constraints_hold(runs):
    res, log = runs["poly2_ampc"]
    delta = build_disturbance(Scenario.model_validate(log.scenario).disturbance, 2)
    T, X = log.trajectory()
    D = np.array([delta(t, x) for t, x in zip(T, X)])
    msgs = log.messages["/controller/uncertainty"]
    assert len(msgs) == 100
    for m in msgs:
        grid, c, r = np.asarray(m["t"]), np.asarray(m["centre"]), np.asarray(m["radius"])
        k = (T >= grid[0]) & (T < grid[-1])
        i = np.clip(np.floor((T[k] - grid[0]) / (grid[1] - grid[0]) + 1e-9).astype(int), 0, len(r) - 1)
        assert np.all(np.linalg.norm(D[k] - c[i], axis=1) <= r[i] + 1e-9)
    m = res.metrics
    assert m["max_violation.x1"] == 0 and m["max_violation.x2"] == 0
    assert m["fallbacks"] == 0 and m["relaxed"] == 0
    assert m["monitors.w_set.violations"] == 0 and m["monitors.estimation_error.violations"] == 0


@pytest.mark.parametrize("name", ["poly2_ampc", "poly2_minmax"])
def test_every_update_logs_the_nlp_path_and_the_gap_of_the_inner_max(runs, name):
    _, log = runs[name]
    status = log.messages["/controller/status"]
    assert len(status) == 100 and {s["path"] for s in status} == {"nlp"}
    assert all(s["success"] for s in status)
    mm = log.messages["/controller/minmax"]
    gaps = np.array([m["cost_worst_found"] - m["cost_scenario_max"] for m in mm])
    assert np.all(np.isfinite(gaps))
    # the worst case searched from the best scenario never loses to it (≥ up to IPOPT's tol)
    assert gaps.min() > -1e-6 * max(m["cost_scenario_max"] for m in mm)
    assert all(m["scenarios"] >= 9 and m["violation"] == 0 for m in mm)  # centre + 8 + cuts
    assert max(m["solves"] for m in mm) >= 2  # a cut was added somewhere
    theta = log.messages["/controller/bounds"][0]["theta"]
    radii = np.array([u["radius"] for u in log.messages["/controller/uncertainty"]])
    if name == "poly2_minmax":
        assert np.allclose(radii, theta)
    else:  # adaptive: the first interval's set is much smaller than Ω after the first sample
        assert np.all(radii[1:, 0] < 0.1 * theta)


def test_same_scenario_same_signals(tmp_path_factory):
    data = load("poly2_ampc")
    data["duration"] = 0.5
    logs = [run(tmp_path_factory, copy.deepcopy(data), f"det{i}")[1] for i in range(2)]
    for topic in ("/plant/u", "/controller/minmax", "/controller/prediction", "/estimator/sigma_hat"):
        strip = [[{k: v for k, v in m.items() if k != "solve_time"} for m in log.messages[topic]]
                 for log in logs]
        assert strip[0] == strip[1], topic


def test_what_the_nlp_path_cannot_do_is_refused_with_the_way_out():
    bad = load("poly2_ampc")
    bad["controller"]["constraints"] = "set"
    with pytest.raises(ValidationError, match=r"constraints.*'set'.*'scenarios'"):
        Scenario.model_validate(bad)
    bad = load("poly2_minmax")
    bad["controller"]["solver"] = "qp"
    with pytest.raises(ValidationError, match="linear"):
        Scenario.model_validate(bad)
