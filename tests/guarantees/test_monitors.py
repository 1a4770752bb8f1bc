"""Run-time monitors (rampc_cli.guarantees.monitors): the lemmas' bounds against the simulated truth.

Outside Ω (Δ three times the amplitude the constants allow) Lemma 1 and the W_k sets must
break; inside Ω no bound may break over 10 000 estimator samples."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from conftest import SCENARIOS, rampc_in_process
from rampc_cli.guarantees.monitors import MAX_EVENTS, run_verdict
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
    lines = res.stdout.splitlines()
    assert lines[-2].startswith("verdict: broken at t = ") and lines[-2].endswith(")")
    run_dir = lines[-1]
    manifest = json.loads((Path(run_dir) / "manifest.json").read_text())
    b = manifest["broken"]
    # the first violation in the record, found here from the /monitor topics themselves
    log = read_mcap(Path(run_dir) / "log.mcap")
    firsts = {}
    for topic in log.topics():
        if topic.startswith("/monitor/"):
            bad = [(t, m["ratio"]) for t, m in zip(log.times[topic], log.messages[topic])
                   if (m["ratio"] > 1 + 1e-9 if m["bound"] > 0 else m["ratio"] > 1e-9)]
            if bad:
                firsts[topic.split("/")[2]] = bad[0]
    name = min(firsts, key=lambda k: (firsts[k][0], k))
    assert (b["monitor"], b["t"], b["ratio"]) == (name, firsts[name][0], firsts[name][1])
    assert lines[-2] == f"verdict: broken at t = {b['t']:.4g} s by {name} (ratio {b['ratio']:.3g})"
    assert manifest["verdict"] == lines[-2][len("verdict: "):]


def test_the_verdict_line_is_exactly_one_of_three():
    g = {"verdict": "guaranteed", "guaranteed": True}
    h = {"verdict": "heuristic: l_x only sampled", "guaranteed": False}
    hit = {"t": 0.75, "monitor": "model_mismatch", "ratio": 8.88}
    assert run_verdict(g, "truth", None) == "guaranteed (monitors held)"
    assert run_verdict(h, "truth", None) == "heuristic: l_x only sampled"
    assert run_verdict(g, None, None) == "heuristic: no monitors on this backend (the check says guaranteed)"
    assert run_verdict(g, "truth", hit) == run_verdict(h, "measurement", hit) == \
        "broken at t = 0.75 s by model_mismatch (ratio 8.88)"  # a broken bound is broken


# -- pincherx_sim: the truth is the servos ------------------------------------------------------

PINCHERX = str(SCENARIOS / "pincherx_reach.yaml")


def test_pincherx_reach_breaks_ch4_lemma2_at_every_step(tmp_path):
    """Issue 23: on the simulated arm ‖x(t_{k+1}) − z_k(t_{k+1})‖ ≤ Tφ(T) = 0.0675 fails at
    every step, by up to 8.9×; the monitors must say so (today: no monitor on this backend)."""
    out, log = run(tmp_path, PINCHERX)
    seg = log.messages["/truth/segment"]
    x0 = np.array([m["x"][0] for m in seg])
    x1 = np.array([m["x"][-1] for m in seg])
    sigma = np.array([m["sigma"] for m in log.messages["/estimator/sigma"]])
    u = np.array([m["u"] for m in log.messages["/plant/u"]])
    T, bound = 0.75, 0.0675  # Tφ(T) = 0.75 · 0.01 · (2 + 6) · (0.75 + 0.375)
    at_samples = np.abs(x1 - x0 - T * (sigma + u)).max(axis=1) / bound  # ‖·‖∞, by hand
    assert np.all(at_samples > 1) and at_samples.max() == pytest.approx(8.88, abs=0.01)
    mm = log.messages["/monitor/model_mismatch"]
    assert len(mm) == len(seg) and all(m["bound"] == pytest.approx(bound) for m in mm)
    # the monitor takes the dense truth: never below the residual at the sample time
    assert all(m["ratio"] >= r - 1e-9 for m, r in zip(mm, at_samples))
    assert out.metrics["monitors.model_mismatch.violations"] == len(seg)
    manifest = out.run_dir.read_manifest()
    assert manifest["monitors"] == "truth"
    assert manifest["broken"]["t"] == 0.0 and manifest["verdict"].startswith("broken at t = 0 s by ")
    assert "/monitor/input_excursion" in log.topics() and "/monitor/state_excursion" in log.topics()


def test_pincherx_sim_true_rate_is_the_derivative_of_its_true_path():
    """``segment_xdot`` (J(q) q̇ of the servo model, vibration included) against central
    differences of a finely sampled true path."""
    from rampc_cli.scenario import load_scenario

    scn = load_scenario(PINCHERX, ["backend.dense_points=1501"])
    plant = scn.plant.build()
    from rampc_cli.backends.disturbances import build_disturbance

    be = scn.backend.build(plant, build_disturbance(scn.disturbance, plant.n), scn.plant.x0)
    be.reset(0)
    for k in range(2):
        _, info = be.advance(np.array([-6.0, 6.0, 6.0]), until=0.75 * (k + 1))
        ts, xs = info["segment"]
        fd = np.gradient(xs, ts, axis=0)[1:-1]
        xdot = np.asarray(info["segment_xdot"])[1:-1]
        assert np.max(np.abs(fd - xdot)) < 0.02 * np.max(np.abs(xdot)), k
        assert np.max(np.abs(xdot)) > 50.0  # mm/s: far beyond |u| ≤ 6 (vibration, profile)


def test_sigma_error_compares_sigma_with_f_plus_delta(tmp_path):
    """Issue 23's case: poly2_eampc under Δ = 3 sin(0.4πt) on both states. Against the nominal
    f the ratio is 1.06 (what sigma_error logged); against f + Δ, the plant simulated, 25.6.
    Recomputed here from the record with the plant's equations written out."""
    sets = ["disturbance.type=sinusoid", "disturbance.amplitude=[3, 3]", "disturbance.frequency=0.2"]
    out, log = run(tmp_path, str(SCENARIOS / "poly2_eampc.yaml"), sets)
    seg, sig = log.messages["/truth/segment"], log.messages["/estimator/sigma"]
    true_r, nominal_r = [], []
    for s, g in zip(seg, sig):
        t, x = np.asarray(s["t"]), np.asarray(s["x"])
        f = np.column_stack([0.1 * x[:, 0] ** 2 - 0.25 * x[:, 1], 0.5 * x[:, 0] - 0.1 * x[:, 1] ** 3])
        delta = 3.0 * np.sin(2 * np.pi * 0.2 * t)[:, None] * np.ones((1, 2))
        phi = 2.5 * (12.5 + 10.0) * (t - t[0] + 0.04 * 0.05)  # φ(τ) = l_x (f_max + max‖Bu‖∞)(τ + ΓT)
        true_r.append(np.max(np.abs(f + delta - g["sigma"]).max(axis=1) / phi))
        nominal_r.append(np.max(np.abs(f - g["sigma"]).max(axis=1) / phi))
    assert max(nominal_r) == pytest.approx(1.06, abs=0.01) and max(true_r) == pytest.approx(25.6, abs=0.05)
    assert out.metrics["monitors.sigma_error.worst_ratio"] == pytest.approx(max(true_r), rel=1e-6)
    assert out.metrics["monitors.sigma_error.violations"] == sum(r > 1 + 1e-9 for r in true_r)


# -- LAMPC: Ch. 3 Lemma 1 -----------------------------------------------------------------------

CRANE = str(SCENARIOS / "crane_lampc.yaml")


def _crane_f(x, u):
    g, b = 9.81, 0.2
    return np.array([x[1], u[0], x[3], -g * np.sin(x[2]) - u[0] * np.cos(x[2]) - b * x[3]])


def _lam_ratios(log, sigma):
    L_f = log.messages["/lampc/tightening"][0]["L_f"]
    out = []
    for s, p, u, iv in zip(log.messages["/truth/segment"], log.messages["/controller/prediction"],
                           log.messages["/plant/u"], log.messages["/lampc/interval"]):
        t, x = np.asarray(s["t"]), np.asarray(s["x"])
        xbar, tau = np.asarray(p["x"][0]), t - t[0]
        dx = _crane_f(xbar, np.asarray(u["u"]))
        D = np.linalg.norm(dx) * (t[-1] - t[0])
        bound = D * (np.exp(L_f * tau) - 1) + sigma * np.exp(L_f * tau)
        if abs(t[-1] - t[0] - iv["dt0"]) < 1e-12:  # a full interval: the lemma's ε_k at its end
            assert bound[-1] == pytest.approx(iv["epsilon_k"], rel=1e-6)
        out.append(np.max(np.linalg.norm(x - xbar - tau[:, None] * dx, axis=1) / bound))
    return np.array(out)


def test_lampc_lemma1_monitor_holds_as_shipped_and_breaks_with_more_noise(tmp_path):
    out, log = run(tmp_path, CRANE, duration=2.0)
    r = _lam_ratios(log, 0.05)
    assert len(log.messages["/monitor/lam_error"]) == len(r) > 3
    assert out.metrics["monitors.lam_error.worst_ratio"] == pytest.approx(r.max(), rel=1e-6)
    assert out.metrics["monitors.lam_error.violations"] == 0 and r.max() < 1
    # noise four times the σ the controller assumes: e(t_k) = −ω already exceeds σ
    loud, log2 = run(tmp_path / "loud", CRANE, ["noise.radius=0.2"], duration=2.0)
    r2 = _lam_ratios(log2, 0.05)
    assert loud.metrics["monitors.lam_error.violations"] == int(np.sum(r2 > 1 + 1e-9)) > 0


# -- the verdict in the run index and rampc show -------------------------------------------------

def test_broken_is_a_manifest_field_a_runs_column_and_a_show_line(tmp_path):
    import sqlite3

    from rampc_cli.record.index import INDEX_FILE, SCHEMA

    root = tmp_path / "runs"
    for path, dur in ((PINCHERX, None), (str(SCENARIOS / "poly2_eampc.yaml"), 0.5),
                      (str(SCENARIOS / "aircraft_tube.yaml"), 0.5)):
        args = ["run", path, "--out", root, "--rerun", "off"] + (["--duration", dur] if dur else [])
        res = rampc_in_process(*args)
        assert res.returncode == 0, res.stderr
        verdict = res.stdout.splitlines()[-2]
        m = json.loads((Path(res.stdout.splitlines()[-1]) / "manifest.json").read_text())
        assert verdict == f"verdict: {m['verdict']}"
        if m["broken"]:
            assert m["verdict"].startswith(f"broken at t = {m['broken']['t']:.4g} s by {m['broken']['monitor']}")
        elif m["check"]["guaranteed"]:
            assert m["verdict"] == "guaranteed (monitors held)"
        else:
            assert m["verdict"] == m["check"]["verdict"] and m["verdict"].startswith("heuristic: ")

    def listed():
        res = rampc_in_process("runs", root, "--columns", "scenario,verdict,broken", "--format", "json")
        assert res.returncode == 0, res.stderr
        return {r["scenario"]: (r["verdict"], r["broken"]) for r in json.loads(res.stdout)}

    rows = listed()
    manifests = {json.loads(p.read_text())["scenario"]: json.loads(p.read_text())
                 for p in root.glob("*/*/manifest.json")}
    assert set(rows) == {"pincherx_reach", "poly2_eampc", "aircraft_tube"}
    b = manifests["pincherx_reach"]["broken"]
    assert rows["pincherx_reach"] == ("broken", f"model_mismatch at t=0 s (ratio {b['ratio']:.3g})")
    assert b["monitor"] == "model_mismatch" and b["t"] == 0.0
    for name in ("poly2_eampc", "aircraft_tube"):
        m = manifests[name]
        want = "broken" if m["broken"] else ("guaranteed" if m["check"]["guaranteed"] else "heuristic")
        assert rows[name][0] == want
    # the index is a cache: gone, or of the previous schema, it is rebuilt from the manifests
    (root / INDEX_FILE).unlink()
    assert listed() == rows
    with sqlite3.connect(root / INDEX_FILE) as db:
        db.execute("UPDATE meta SET value = ? WHERE key = 'schema'", (str(SCHEMA - 1),))
        db.execute("UPDATE runs SET row = '{}'")
    assert listed() == rows
    table = rampc_in_process("runs", root).stdout.splitlines()
    assert "broken" in table[0].split() and any("model_mismatch at t=0 s" in line for line in table)
    show = rampc_in_process("show", next(root.glob("pincherx_reach/*")))
    assert show.returncode == 0, show.stderr
    lines = show.stdout.splitlines()
    assert f"verdict:   {manifests['pincherx_reach']['verdict']}" in lines
    assert f"broken:    model_mismatch at t=0 s (ratio {b['ratio']:.3g})" in lines


# -- hardware (the dynamixel backend on the servo-bus emulator): only what y shows ---------------

def test_hardware_monitors_use_y_only_with_twice_the_noise_radius_as_slack(tmp_path):
    import os
    import subprocess

    pytest.importorskip("dynamixel_sdk")
    from conftest import rampc_cmd
    from rampc_cli.dxl.emulator import ServoBusEmulator
    from rampc_cli.plants.pincherx.kinematics import PincherArm

    hw = SCENARIOS / "pincherx_reach_hw.yaml"
    q0 = list(load_scenario(str(hw)).plant.q0) + [0.0]
    env = {k: v for k, v in os.environ.items() if k != "RAMPC_ARMED"}
    with ServoBusEmulator(q0=q0, seed=0) as emu:
        proc = subprocess.run(rampc_cmd("run", hw, "--armed", "--set", f"backend.port={emu.port}",
                                        "--set", "backend.retries=10", "--set", "controller.solver=online",
                                        "--set", "backend.on_exit=torque_off", "--rerun", "off",
                                        "--out", tmp_path, "--duration", "2.25"),
                              capture_output=True, text=True, timeout=180, env=env)
    assert proc.returncode == 0, proc.stderr
    run_dir = Path(proc.stdout.strip().splitlines()[-1])
    log = read_mcap(run_dir / "log.mcap")
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["monitors"] == "measurement"
    # no monitor claims the truth (Δ, the dense path) on hardware
    assert {t for t in log.topics() if t.startswith("/monitor/")} == {"/monitor/model_mismatch_y",
                                                                      "/monitor/input_excursion"}
    a = PincherArm()
    reach = np.hypot(a.a_up, a.a_off) + a.l_fore + a.l_ee
    omega = 0.5 * (2 * np.pi / 4096) * (2 * reach + a.l_fore + 2 * a.l_ee)  # half a tick per joint
    mm = log.messages["/monitor/model_mismatch_y"]
    assert len(mm) == 3 and all(m["bound"] == pytest.approx(0.0675 + 2 * omega, rel=1e-9) for m in mm)
    y = np.array([m["y"] for m in log.messages["/plant/y"]])
    sigma = np.array([m["sigma"] for m in log.messages["/estimator/sigma"]])
    u = np.array([m["u"] for m in log.messages["/plant/u"]])
    by_hand = np.abs(y[1:] - y[:-1] - 0.75 * (sigma[:len(y) - 1] + u[:len(y) - 1])).max(axis=1)
    assert np.allclose([m["value"] for m in mm[:len(by_hand)]], by_hand, rtol=1e-9, atol=1e-12)
    assert manifest["verdict"] == run_verdict(manifest["check"], "measurement", manifest["broken"])
    assert (manifest["broken"] is None) == all(m["ratio"] <= 1 + 1e-9 for m in mm)
