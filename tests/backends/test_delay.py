"""backend.compute_delay (rampc_cli.backends.delay): the input computed from y(t_k) acts at
t_k + τ_k, read back from the MCAP and checked against an independent integration."""

from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from scipy.integrate import solve_ivp

from conftest import SCENARIOS
from rampc_cli.cli import cli
from rampc_cli.record.mcap_read import read_mcap
from rampc_cli.runner import execute
from rampc_cli.scenario import Scenario

A = np.array([[-0.1686, 0.9562], [-0.4002, -0.3393]])  # the aircraft (docs/algorithms.md §5)
B = np.array([0.0, -1.5313])
DELTA = 0.1  # δ of aircraft_nmpc


def run(tmp_path, aircraft_nmpc, delay, duration=2.0, **changes):
    data = {**aircraft_nmpc, "duration": duration, **changes}
    data["backend"] = {**data["backend"], "compute_delay": delay}
    out = execute(Scenario.model_validate(data), tmp_path, rerun="off", logger="inline")
    assert out.status == "completed", out.error
    return read_mcap(out.run_dir.path / "log.mcap"), out.metrics


def first_inputs(log):
    """The input each update computed: the first of its plan (/controller/prediction)."""
    return [np.clip(np.asarray(p["u"], float)[0], -2.0, 2.0) for p in log.messages["/controller/prediction"]]


def test_fixed_delay_switches_at_t_k_plus_tau_as_an_independent_integration(tmp_path, aircraft_nmpc):
    tau = 0.04
    log, metrics = run(tmp_path, aircraft_nmpc, {"type": "fixed", "tau": tau})
    segs, delays = log.messages["/truth/segment"], log.messages["/plant/delay"]
    computed = first_inputs(log)
    assert len(segs) == len(delays) == len(computed) == 20
    held = np.zeros(1)
    x = np.array(aircraft_nmpc["plant"]["x0"], float)
    worst = worst_undelayed = 0.0
    for k, (seg, d) in enumerate(zip(segs, delays)):
        t_k = k * DELTA
        ts, xs = np.asarray(seg["t"]), np.asarray(seg["x"])
        assert d["applied_at"] == pytest.approx(t_k + tau, abs=1e-12) and not d["missed"]
        assert np.count_nonzero(ts == d["applied_at"]) == 2  # the switch: end of one piece, start of the next
        np.testing.assert_allclose(d["u_pieces"], [held, computed[k]], atol=1e-12)
        # independently: ẋ = A x + B u + [1, 1] sin(0.4πt), u held, then u_k from t_k + τ
        def rhs(t, z, u):
            return A @ z + B * u + np.sin(0.4 * np.pi * t)
        first = solve_ivp(rhs, (t_k, t_k + tau), x, args=(held[0],), rtol=1e-11, atol=1e-12, dense_output=True)
        second = solve_ivp(rhs, (t_k + tau, t_k + DELTA), first.y[:, -1], args=(computed[k][0],),
                           rtol=1e-11, atol=1e-12, dense_output=True)
        cut = int(np.flatnonzero(np.diff(ts) == 0)[0]) + 1  # the second sample at the switch
        ref = np.concatenate([first.sol(ts[:cut]).T, second.sol(ts[cut:]).T])
        worst = max(worst, float(np.max(np.abs(xs - ref))))
        # the same interval without the delay (u_k from t_k): visibly different
        undelayed = solve_ivp(rhs, (t_k, t_k + DELTA), x, args=(computed[k][0],), rtol=1e-11,
                              atol=1e-12, dense_output=True)
        worst_undelayed = max(worst_undelayed, float(np.max(np.abs(xs - undelayed.sol(ts).T))))
        x, held = xs[-1], np.asarray(d["u_pieces"][-1], float)
    assert worst < 1e-7
    assert worst_undelayed > 1e3 * worst
    np.testing.assert_allclose(np.asarray(log.series("/plant/u", "u")[1]), computed, atol=1e-12)
    assert metrics["deadline_misses"] == 0
    assert metrics["compute_delay_ms.median"] == pytest.approx(40.0)
    assert metrics["compute_delay_ms.max"] == pytest.approx(40.0)


def test_fixed_delay_cost_is_integrated_piece_by_piece(tmp_path, aircraft_nmpc):
    """total_cost = ∫ xᵀx + 0.01 u² dt with the held input before each switch (trapezoid on
    a fine re-integration as the independent yardstick)."""
    log, metrics = run(tmp_path, aircraft_nmpc, {"type": "fixed", "tau": 0.05}, duration=1.0,
                       backend={**aircraft_nmpc["backend"], "dense_points": 41})
    total = 0.0
    for seg, d in zip(log.messages["/truth/segment"], log.messages["/plant/delay"]):
        ts, xs = np.asarray(seg["t"]), np.asarray(seg["x"])
        u = np.where(ts < d["t_switch"][1], d["u_pieces"][0][0], d["u_pieces"][1][0])
        cut = np.flatnonzero(np.diff(ts) == 0)[0] + 1
        for lo, hi in ((0, cut), (cut, len(ts))):
            total += np.trapezoid(np.sum(xs[lo:hi] ** 2, 1) + 0.01 * u[lo:hi] ** 2, ts[lo:hi])
    assert metrics["total_cost"] == pytest.approx(total, rel=1e-4)


def test_hold_drops_a_late_input_and_keeps_the_previous_one(tmp_path, aircraft_nmpc):
    # uniform on [0, 2δ]: about half the updates miss their deadline (the next update)
    log, metrics = run(tmp_path, aircraft_nmpc, {"type": "distribution", "law": "uniform", "low": 0.0,
                                                 "high": 0.2, "deadline": "hold"}, seed=5)
    delays = log.messages["/plant/delay"]
    u = np.asarray(log.series("/plant/u", "u")[1])
    computed = first_inputs(log)
    late = [d["tau"] >= DELTA - 1e-12 for d in delays]
    assert 3 <= sum(late) <= 17
    for k, d in enumerate(delays):
        if late[k]:  # nothing arrives in its own period; flagged at the next update, then dropped
            assert d["applied_at"] is None and len(d["u_pieces"]) == 1
            np.testing.assert_array_equal(u[k], u[k - 1] if k else [0.0])
            if k + 1 < len(delays):
                assert delays[k + 1]["missed"] and delays[k + 1]["action"] == "hold"
        else:
            assert d["applied_at"] == pytest.approx(k * DELTA + d["tau"], abs=1e-12)
            np.testing.assert_allclose(u[k], computed[k], atol=1e-12)
        assert d["missed"] == (k > 0 and late[k - 1])
    assert metrics["deadline_misses"] == sum(late[:-1])
    events = [e["message"] for e in log.messages["/controller/event"]]
    assert sum("deadline miss" in m for m in events) == sum(late[:-1])


def test_skip_applies_the_late_input_on_arrival_and_skips_the_next_update(tmp_path, aircraft_nmpc):
    tau = 0.15  # 1.5 δ: update 0 acts at 0.15 s, update 1 is skipped, update 2 acts at 0.35 s, …
    log, metrics = run(tmp_path, aircraft_nmpc, {"type": "fixed", "tau": tau, "deadline": "skip"},
                       duration=1.0)
    delays, computed = log.messages["/plant/delay"], first_inputs(log)
    for k, d in enumerate(delays):
        if k % 2 == 0:
            assert not d["missed"] and d["tau"] == tau and d["applied_at"] is None
            assert len(d["u_pieces"]) == 1
        else:
            assert d["missed"] and d["action"] == "skip" and d["tau"] is None
            assert d["applied_at"] == pytest.approx((k - 1) * DELTA + tau)
            np.testing.assert_allclose(d["u_pieces"][1], computed[k - 1], atol=1e-12)
            np.testing.assert_allclose(d["u_pieces"][0], computed[k - 3] if k >= 3 else [0.0], atol=1e-12)
    assert metrics["deadline_misses"] == 5 and metrics["skipped_updates"] == 5


def test_shifted_plan_applies_the_previous_plan_on_a_miss(tmp_path, aircraft_nmpc):
    log, _ = run(tmp_path, aircraft_nmpc, {"type": "distribution", "law": "uniform", "low": 0.0,
                                           "high": 0.2, "deadline": "shifted_plan"}, seed=5)
    delays = log.messages["/plant/delay"]
    plans = [np.asarray(p["u"], float) for p in log.messages["/controller/prediction"]]
    on_actuator, checked = None, 0  # the update whose plan is on the actuator
    for k, d in enumerate(delays):
        if d["missed"]:
            assert d["action"] == "shifted_plan"
            if on_actuator is not None:  # the plan on the actuator, k − j periods on, at t_k
                assert d["t_switch"][0] == pytest.approx(k * DELTA)
                np.testing.assert_allclose(d["u_pieces"][0], np.clip(plans[on_actuator][k - on_actuator], -2, 2),
                                           atol=1e-12)
                checked += 1
        if d["applied_at"] is not None:
            on_actuator = k
    assert checked >= 2


def test_distribution_is_reproducible_by_seed_and_leaves_the_noise_alone(tmp_path, aircraft_nmpc):
    noise = {"type": "gaussian", "std": [0.01, 0.01], "clip": 0.05}
    lognormal = {"type": "distribution", "law": "lognormal", "median": 0.03, "sigma": 0.5}
    a, _ = run(tmp_path, aircraft_nmpc, lognormal, seed=1, noise=noise)
    b, _ = run(tmp_path, aircraft_nmpc, lognormal, seed=1, noise=noise)
    c, _ = run(tmp_path, aircraft_nmpc, lognormal, seed=2, noise=noise)
    none, _ = run(tmp_path, aircraft_nmpc, {"type": "none"}, seed=1, noise=noise)
    taus = [[d["tau"] for d in log.messages["/plant/delay"]] for log in (a, b, c)]
    assert taus[0] == taus[1] and taus[0] != taus[2]
    assert a.messages["/truth/segment"] == b.messages["/truth/segment"]
    # lognormal: ln τ has median ln 0.03 (20 draws: loosely)
    assert abs(np.median(np.log(taus[0])) - np.log(0.03)) < 0.5
    # the delay is stream 1 of the seed: the noise (stream 0) is the run without delay's
    assert a.messages["/truth/noise"] == none.messages["/truth/noise"]
    assert "/plant/delay" not in none.messages


def test_empirical_resamples_the_given_times(tmp_path, aircraft_nmpc):
    log, metrics = run(tmp_path, aircraft_nmpc, {"type": "distribution", "law": "empirical",
                                                 "samples": [0.01, 0.02, 0.03]})
    taus = {d["tau"] for d in log.messages["/plant/delay"]}
    assert taus <= {0.01, 0.02, 0.03} and len(taus) >= 2


def test_measured_uses_the_updates_own_solve_time(tmp_path, aircraft_nmpc):
    log, _ = run(tmp_path, aircraft_nmpc, {"type": "measured", "scale": 10.0}, duration=1.0)
    solve = [m["solve_time"] for m in log.messages["/controller/solve_time"]]
    taus = [d["tau"] for d in log.messages["/plant/delay"]]
    np.testing.assert_allclose(taus, 10.0 * np.asarray(solve), rtol=1e-12)


def test_bad_delay_config_is_one_located_line(tmp_path):
    text = (SCENARIOS / "aircraft_nmpc.yaml").read_text().replace(
        "  atol: 1.0e-10", "  atol: 1.0e-10\n  compute_delay: {type: distribution, law: lognormal, median: 0.01}")
    path = tmp_path / "s.yaml"
    path.write_text(text)
    result = CliRunner().invoke(cli, ["validate", str(path)])
    assert result.exit_code == 2
    assert "Traceback" not in result.output
    line = [ln for ln in result.output.splitlines() if "compute_delay" in ln]
    assert line and line[0].startswith(f"{path}:") and "needs median and sigma" in line[0], result.output


def switch_states(log):
    """The true state at each update's switch t_k + τ (the first of its two samples)."""
    out = []
    for seg in log.messages["/truth/segment"]:
        ts = np.asarray(seg["t"])
        out.append(np.asarray(seg["x"])[int(np.flatnonzero(np.diff(ts) == 0)[0])])
    return np.array(out)


def test_predict_reproduces_the_delay_free_loop_shifted_by_tau(tmp_path, aircraft_nmpc):
    """On the linear aircraft without Δ the prediction over [t_k, t_k + τ] is exact, so the
    delayed loop with ``predict`` sampled at t_k + τ *is* the delay-free loop started from
    x(τ) (sampled at t_k); without compensation it is not."""
    tau = 0.05
    quiet = {"disturbance": {"type": "none"}, "duration": 3.0}
    fixed = {"type": "fixed", "tau": tau}
    pred, _ = run(tmp_path, aircraft_nmpc, fixed, controller={**aircraft_nmpc["controller"],
                                                              "delay_compensation": "predict"}, **quiet)
    plain, _ = run(tmp_path, aircraft_nmpc, fixed, **quiet)
    comp = pred.messages["/controller/delay_compensation"]
    assert all(m["tau_hat"] == tau for m in comp)  # τ̂ filled in from the declared delay
    xs_pred, xs_plain = switch_states(pred), switch_states(plain)
    np.testing.assert_allclose([m["x_hat"] for m in comp], xs_pred, atol=1e-7)  # exact prediction
    x_tau = xs_pred[0]  # x(τ): u = 0 held over [0, τ] in both delayed runs
    np.testing.assert_allclose(xs_plain[0], x_tau, atol=1e-12)
    free, _ = run(tmp_path, aircraft_nmpc, {"type": "none"}, plant={**aircraft_nmpc["plant"],
                                                                    "x0": x_tau.tolist()}, **quiet)
    x_free = np.asarray(free.series("/truth/x", "x")[1])
    err_pred = float(np.abs(xs_pred - x_free).max())
    err_plain = float(np.abs(xs_plain - x_free).max())
    assert err_pred < 1e-5 and err_plain > 0.01
    assert err_plain > 1000 * err_pred


def test_check_reports_a_computation_delay_as_not_covered(aircraft_nmpc):
    from rampc_cli.guarantees.check import check_scenario

    plain = check_scenario(Scenario.model_validate(aircraft_nmpc))
    data = {**aircraft_nmpc, "backend": {**aircraft_nmpc["backend"],
                                         "compute_delay": {"type": "fixed", "tau": 0.05}}}
    delayed = check_scenario(Scenario.model_validate(data))
    assert "computation delay" not in plain.verdict
    assert not delayed.guaranteed and "not covered: computation delay" in delayed.verdict
    item = [i for i in delayed.items if i.name.startswith("computation delay")][0]
    assert item.heuristic and item.value == "τ = 0.05 s"


def test_ampc_deadline_is_its_replan_and_predict_acts_at_replans_only(tmp_path):
    """AMPC samples every T_s and re-plans every δ: a delay of 0.5 δ > T_s spans estimator
    samples (their input is the plan already computed) and is no deadline miss; with
    ``predict`` only the re-plans solve from x̂ (the estimator keeps y)."""
    data = yaml.safe_load((SCENARIOS / "aircraft_ampc.yaml").read_text())
    delta, tau = data["controller"]["period"], 0.05
    log, metrics = run(tmp_path, data, {"type": "fixed", "tau": tau}, duration=1.0,
                       controller={**data["controller"], "delay_compensation": "predict"})
    replans = log.messages["/controller/solve_time"]
    assert metrics["deadline_misses"] == 0
    assert len(log.messages["/controller/delay_compensation"]) == len(replans) == round(1.0 / delta)
    switches = [d["applied_at"] for d in log.messages["/plant/delay"] if d["applied_at"] is not None]
    np.testing.assert_allclose(switches, [m["t"] + tau for m in replans], atol=1e-9)
    assert len(log.messages["/plant/delay"]) > len(replans)  # the estimator samples in between


def test_lampc_with_predict_counts_its_interval_from_when_the_input_acts(tmp_path):
    """Self-triggered: with ``predict`` the next sample is t_k + τ + Δt_0* (Δt_0* planned from
    x̂(t_k + τ)), so the input is held for its whole LAM step and no deadline is missed."""
    data = yaml.safe_load((SCENARIOS / "crane_lampc.yaml").read_text())
    tau = 0.05
    log, metrics = run(tmp_path, data, {"type": "fixed", "tau": tau}, duration=1.0,
                       controller={**data["controller"], "delay_compensation": "predict"})
    t = np.array([m["t"] for m in log.messages["/lampc/interval"]])
    dt0 = np.array([m["dt0"] for m in log.messages["/lampc/interval"]])
    np.testing.assert_allclose(np.diff(t), tau + dt0[:-1], atol=1e-9)
    held = [d["t_switch"] for d in log.messages["/plant/delay"]]
    np.testing.assert_allclose([h[1] for h in held], t + tau, atol=1e-9)  # acts at t_k + τ
    assert metrics["deadline_misses"] == 0


def test_figure_delay_draws_a_sweep_over_tau(tmp_path):
    import json

    runner = CliRunner()
    res = runner.invoke(cli, ["sweep", str(SCENARIOS / "aircraft_nmpc.yaml"), "--set",
                              "backend.compute_delay={type: fixed, tau: 0}", "--grid",
                              "backend.compute_delay.tau=0,0.05", "--grid",
                              "controller.delay_compensation=none,predict", "--seeds", "0",
                              "--duration", "1", "--out", str(tmp_path), "--name", "d", "--quiet"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(cli, ["figure", "delay", str(tmp_path / "d")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "d" / "fig_delay.png").stat().st_size > 10_000
    points = json.loads((tmp_path / "d" / "sweep.json").read_text())["points"]
    cost = {(p["grid"]["controller.delay_compensation"], float(p["grid"]["backend.compute_delay.tau"])):
            json.loads((Path(p["run_dir"]) / "metrics.json").read_text())["total_cost"] for p in points}
    line = [ln for ln in res.output.splitlines() if ln.startswith("predict:")][0]
    assert f"τ=0.05: cost {cost[('predict', 0.05)]:.4g}" in line
    assert cost[("none", 0.0)] == pytest.approx(cost[("predict", 0.0)])  # τ = 0: nothing to compensate
    bad = runner.invoke(cli, ["figure", "delay", str(tmp_path)])  # not a sweep: one line, no traceback
    assert bad.exit_code == 1 and "Traceback" not in bad.output and len(bad.output.strip().splitlines()) == 1


def test_pincherx_sim_delay_keeps_delta_the_mismatch_over_the_whole_period(tmp_path):
    data = yaml.safe_load((SCENARIOS / "pincherx_reach.yaml").read_text())
    tau = 0.1
    log, metrics = run(tmp_path, data, {"type": "fixed", "tau": tau}, duration=3.0)
    x = np.asarray(log.series("/truth/x", "x")[1])
    delta = np.asarray(log.series("/truth/delta", "delta")[1])
    delays = log.messages["/plant/delay"]
    T = data["controller"]["T"]
    assert metrics["deadline_misses"] == 0 and len(delays) >= 3
    for k, d in enumerate(delays[:len(x) - 1]):
        (t0, t1), (u0, u1) = d["t_switch"], np.asarray(d["u_pieces"], float)
        assert t1 - t0 == pytest.approx(tau)
        moved = tau * u0 + (T - tau) * u1  # the task-space model ẋ = u over the two pieces
        np.testing.assert_allclose(delta[k + 1], (x[k + 1] - x[k] - moved) / T, atol=1e-9)
