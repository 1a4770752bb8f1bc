"""PincherX-100 (Yang 2021 §5.3): kinematics against the URDF, the velocity IK, the servo-level
simulation, the runner's stop rule and extra topics, the 3-D Rerun view, the headline run."""

from __future__ import annotations

import json
import math
import os
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.linalg import expm

from conftest import SCENARIOS, rampc_cmd
from rampc_cli.dxl.servo import CENTER_TICK, RAD_PER_TICK, TICKS_PER_REV
from rampc_cli.interfaces import Command
from rampc_cli.plants.pincherx import (
    JOINT_NAMES,
    TABLE_5_3_LIMITS,
    URDF_LIMITS,
    PincherArm,
    PincherxConfig,
    joint_goal,
)
from rampc_cli.record.mcap_read import RunLog, read_mcap
from rampc_cli.record.rerun_sink import RerunSink
from rampc_cli.record.sink import RunMeta
from rampc_cli.runner import StopFlag, closed_loop
from rampc_cli.scenario import load_scenario

REACH = SCENARIOS / "pincherx_reach.yaml"
ARM = PincherArm()


# --------------------------------------------------------------------------- kinematics


def test_fk_hand_computed_poses():
    # home: upper arm up (100 + 35 forward), forearm and gripper forward:
    # x = 35 + 100 + 113.575, z = 50.85 + 42.25 + 100
    np.testing.assert_allclose(ARM.fk([0, 0, 0, 0]), [248.575, 0.0, 193.1], atol=1e-12)
    # forearm up (elbow −90°), gripper up: x = 35, z = 193.1 + 100 + 113.575
    np.testing.assert_allclose(ARM.fk([0, 0, -math.pi / 2, 0]), [35.0, 0.0, 406.675], atol=1e-12)
    # bent: waist 90° (the arm points along +y), gripper pitched straight down (wrist 90°):
    # reach 35 + 100, z = 193.1 − 113.575
    np.testing.assert_allclose(ARM.fk([math.pi / 2, 0, 0, math.pi / 2]), [0.0, 135.0, 79.525],
                               atol=1e-12)
    # Interbotix's sleep pose (0, −1.88, 1.5, 0.8): with c2 = cos(−1.88) = −0.30582,
    # s2 = −0.95209, c23 = cos(−0.38) = 0.92866, s23 = −0.37092, c234 = cos(0.42) = 0.91309,
    # s234 = 0.40776: r = 35c2 + 100s2 + 100c23 + 113.575c234 = 90.662,
    # z = 93.1 − 35s2 + 100c2 − 100s23 − 113.575s234 = 86.791
    np.testing.assert_allclose(ARM.fk([0, -1.88, 1.5, 0.8]), [90.662, 0.0, 86.791], atol=2e-3)


def _urdf_chain(q):
    """The px100.urdf.xacro chain composed from its joint origins (m → mm), independently of
    PincherArm: base_link →waist(z, 0 0 0.05085) →shoulder(y, 0 0 0.04225)
    →elbow(y, 0.035 0 0.1) →wrist_angle(y, 0.1 0 0) →ee_arm(0.063) →gripper_bar(0)
    →ee_bar(0.023) →ee_gripper(0.027575). Returns the frames' origins."""
    def trans(x, y, z):
        T = np.eye(4)
        T[:3, 3] = [x, y, z]
        return T

    def rot(axis, a):
        c, s = math.cos(a), math.sin(a)
        T = np.eye(4)
        if axis == "z":
            T[:2, :2] = [[c, -s], [s, c]]
        else:  # y
            T[0, 0], T[0, 2], T[2, 0], T[2, 2] = c, s, -s, c
        return T

    chain = [trans(0, 0, 50.85) @ rot("z", q[0]), trans(0, 0, 42.25) @ rot("y", q[1]),
             trans(35, 0, 100) @ rot("y", q[2]), trans(100, 0, 0) @ rot("y", q[3]),
             trans(63, 0, 0), trans(0, 0, 0), trans(23, 0, 0), trans(27.575, 0, 0)]
    T, origins = np.eye(4), [np.zeros(3)]
    for link in chain:
        T = T @ link
        origins.append(T[:3, 3].copy())
    return origins


def _mr_px100(q):
    """Product of exponentials with Interbotix's Modern Robotics description of the px100
    (mr_descriptions.px100: Slist and M, m → mm)."""
    S = np.array([[0, 0, 1, 0, 0, 0], [0, 1, 0, -93.1, 0, 0], [0, 1, 0, -193.1, 0, 35],
                  [0, 1, 0, -193.1, 0, 135]], float)
    M = np.eye(4)
    M[:3, 3] = [248.575, 0, 193.1]
    T = np.eye(4)
    for s, th in zip(S, q):
        w, v = s[:3], s[3:]
        se3 = np.zeros((4, 4))
        se3[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
        se3[:3, 3] = v
        T = T @ expm(se3 * th)
    return (T @ M)[:3, 3]


@pytest.mark.slow
def test_fk_matches_the_urdf_chain_and_the_mr_description():
    rng = np.random.default_rng(0)
    for q in rng.uniform(URDF_LIMITS[0], URDF_LIMITS[1], size=(200, 4)):
        o = _urdf_chain(q)
        np.testing.assert_allclose(ARM.fk(q), o[-1], atol=1e-9)
        # base, waist, shoulder, elbow, wrist, gripper point
        np.testing.assert_allclose(ARM.points(q), np.array([o[0], o[1], o[2], o[3], o[4], o[-1]]),
                                   atol=1e-9)
        np.testing.assert_allclose(ARM.fk(q), _mr_px100(q), atol=1e-9)


def test_jacobian_against_finite_differences():
    rng = np.random.default_rng(1)
    h = 1e-6
    for q in rng.uniform(URDF_LIMITS[0], URDF_LIMITS[1], size=(100, 4)):
        Jn = np.column_stack([(ARM.fk(q + h * e) - ARM.fk(q - h * e)) / (2 * h) for e in np.eye(4)])
        np.testing.assert_allclose(ARM.jacobian(q), Jn, atol=1e-6)


def test_joint_limits_urdf_and_table():
    lo, hi = np.degrees(URDF_LIMITS[0]), np.degrees(URDF_LIMITS[1])
    np.testing.assert_allclose(lo[1:], [-111, -121, -100])
    np.testing.assert_allclose(hi[1:], [107, 92, 123])
    np.testing.assert_allclose(np.degrees(TABLE_5_3_LIMITS[0][1:]), [-111, -121, -180])
    np.testing.assert_allclose(np.degrees(TABLE_5_3_LIMITS[1][1:]), [107, 92, 180])
    # the servos' own position limits Interbotix writes (px100.yaml, ticks) are the URDF's
    ticks = {"shoulder": (784, 3265), "elbow": (671, 3094), "wrist_angle": (910, 3447)}
    for k, name in enumerate(JOINT_NAMES[1:], start=1):
        lo_t, hi_t = ticks[name]
        assert abs((lo_t - CENTER_TICK) * RAD_PER_TICK - URDF_LIMITS[0][k]) < 1.5 * RAD_PER_TICK
        assert abs((hi_t - CENTER_TICK) * RAD_PER_TICK - URDF_LIMITS[1][k]) < 1.5 * RAD_PER_TICK


def test_position_ik_nearest_and_unreachable():
    q0 = np.array([-0.5, -1.3, 0.35, 1.0])
    sol = ARM.ik_position([35.0, 0.0, 269.45], q0)
    assert sol.ok and sol.error < 1e-6 and ARM.within_limits(sol.q)
    # nearest: no sampled solution of the self-motion curve is closer to q0
    others = ARM.ik_solutions(np.array([35.0, 0.0, 269.45]))
    assert len(others) > 100
    assert np.linalg.norm(sol.q - q0) <= np.linalg.norm(others - q0, axis=1).min() + 1e-9
    # within the reach radius (293 < 319.5 mm) but not within the joint limits
    bad = ARM.ik_position([0.0, 0.0, -200.0], [0, 0, 0, 0])
    assert not bad.ok and "nearest reachable point" in bad.message and bad.error > 30


# --------------------------------------------------------------------------- velocity IK


def test_ik_step_realises_the_velocity_with_least_joint_motion():
    rng = np.random.default_rng(2)
    for _ in range(50):
        q = rng.uniform(URDF_LIMITS[0] + 0.3, URDF_LIMITS[1] - 0.3)
        if np.linalg.svd(ARM.jacobian(q), compute_uv=False)[-1] < 30:
            continue
        u = rng.uniform(-6, 6, 3)
        st = joint_goal(ARM, q, u, 0.75)
        J = ARM.jacobian(q)
        assert st.residual < 1e-6 and not st.singular and st.limited == ()
        np.testing.assert_allclose(st.dq, np.linalg.pinv(J) @ (0.75 * u), atol=1e-8)  # least norm
        # with a posture target: the same task motion, plus the null-space pull
        q_star = q + rng.uniform(-0.05, 0.05, 4)
        sp = joint_goal(ARM, q, u, 0.75, q_posture=q_star, posture_gain=0.5)
        N = np.eye(4) - np.linalg.pinv(J) @ J
        np.testing.assert_allclose(J @ sp.dq, 0.75 * u, atol=1e-6)
        np.testing.assert_allclose(sp.dq - st.dq, 0.5 * N @ (q_star - q), atol=1e-6)


def test_ik_step_respects_joint_limits_and_the_step_bound():
    rng = np.random.default_rng(3)
    T = 0.75
    for max_step in (0.3, None):
        bound = ARM.step_bound(T, max_step)
        for _ in range(300):
            q = rng.uniform(URDF_LIMITS[0], URDF_LIMITS[1])
            u = rng.uniform(-2000, 2000, 3)  # far beyond what one step can realise
            st = joint_goal(ARM, q, u, T, q_posture=rng.uniform(URDF_LIMITS[0], URDF_LIMITS[1]),
                            max_step=max_step)
            assert ARM.within_limits(st.q_goal)
            assert np.all(np.abs(st.q_goal - q) <= bound + 1e-12)
    assert ARM.step_bound(T) == pytest.approx(6.28 * 0.75)
    # at a limit, pushing further: the joint stays, the step says so
    q = np.array([0.0, URDF_LIMITS[1][1], 0.0, 0.0])  # shoulder at +107°: forward and down
    J = ARM.jacobian(q)
    st = joint_goal(ARM, q, 5.0 * J[:, 1] / np.linalg.norm(J[:, 1]), T)
    assert st.q_goal[1] <= URDF_LIMITS[1][1] and "shoulder" in st.limited


def test_ik_step_at_a_singularity_is_damped_and_bounded():
    # gripper point on the waist axis: the waist cannot move it sideways (rank 2)
    q = np.array([0.0, 0.0, -math.pi / 2, -math.acos(-35 / 113.575) + math.pi / 2])
    assert np.hypot(*ARM.fk(q)[:2]) < 1e-9
    st = joint_goal(ARM, q, [0.0, 6.0, 0.0], 0.75)  # sideways
    assert st.singular and st.sigma_min < 1e-9 and st.damping == pytest.approx(ARM.damping_max)
    assert np.all(np.isfinite(st.dq)) and np.all(np.abs(st.dq) <= ARM.step_bound(0.75))
    assert st.residual == pytest.approx(4.5, rel=1e-6)  # nothing of the 4.5 mm is realised
    ok = joint_goal(ARM, q, [0.0, 0.0, -6.0], 0.75)  # down: possible, and realised
    assert ok.singular and ok.residual < 1e-3


# --------------------------------------------------------------------------- validation


def _cfg(**kw):
    return PincherxConfig(**{"q0": [-0.5, -1.3, 0.35, 1.0], **kw})


def test_plant_config_derives_the_task_space_box_and_refuses_bad_targets():
    c = _cfg()
    np.testing.assert_allclose(c.x_min, [-335.0, -300.0, -215.0])
    np.testing.assert_allclose(c.x_max, [265.0, 300.0, 120.0])
    np.testing.assert_allclose(c.x0, ARM.fk(c.q0) - np.array(c.target))
    plant = c.build()
    assert plant.X.contains(plant.measure(plant.q0))
    np.testing.assert_allclose(ARM.fk(plant.q_target), c.target, atol=1e-6)
    assert PincherxConfig(**c.model_dump()).x0 == c.x0  # a resolved scenario validates again
    with pytest.raises(ValueError, match=r"\[target\].*beyond the arm's reach"):
        _cfg(target=[290.0, 0.0, 300.0])
    with pytest.raises(ValueError, match=r"\[target\].*outside the workspace box"):
        _cfg(target=[35.0, 0.0, 400.0])
    with pytest.raises(ValueError, match=r"\[target\].*unreachable within the joint limits"):
        _cfg(target=[0.0, 0.0, -200.0], workspace={"lower": [-300, -300, -250], "upper": [300, 300, 390]})
    with pytest.raises(ValueError, match=r"\[q0\] outside the joint limits.*wrist_angle"):
        _cfg(q0=[0.0, 0.0, 0.0, 2.5])
    with pytest.raises(ValueError, match=r"\[x0\] is derived"):
        _cfg(x0=[0.0, 0.0, 0.0])


# --------------------------------------------------------------------------- servo simulation


def test_servo_sim_measures_through_4096_tick_encoders():
    scn = load_scenario(str(REACH), ["controller.solver=online"])
    plant = scn.plant.build()
    from rampc_cli.backends.disturbances import Zero

    be = scn.backend.build(plant, Zero(3), scn.plant.x0)
    y, info = be.reset(0)
    for _ in range(3):
        ticks = be.q_meas / RAD_PER_TICK
        np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-9)  # on the tick lattice
        np.testing.assert_allclose(y, ARM.fk(be.q_meas) - plant.target, atol=1e-12)
        q_true = np.array([s.angle() for s in be.servos])
        assert np.all(np.abs(q_true - be.q_meas) <= 0.5 * RAD_PER_TICK + 1e-12)
        assert TICKS_PER_REV == 4096
        y, info = be.advance([-6.0, 6.0, 6.0], be.t + 0.75)
        goals = np.array([s.goal for s in be.servos]) / RAD_PER_TICK
        np.testing.assert_allclose(goals, np.round(goals), atol=1e-9)  # goals written in ticks
        q_true = np.array([s.angle() for s in be.servos])
        np.testing.assert_allclose(info["x"], ARM.fk(q_true) - plant.target, atol=1e-12)
        assert set(info["topics"]) >= {"/arm/links", "/arm/joints", "/arm/gripper"}
        assert set(info["interval_topics"]) == {"/arm/command", "/arm/ik"}


def test_sim_backend_refuses_a_disturbance_and_other_plants():
    scn = load_scenario(str(REACH), ["controller.solver=online"])
    plant = scn.plant.build()
    from rampc_cli.backends.disturbances import Sinusoid

    with pytest.raises(ValueError, match="disturbance"):
        scn.backend.build(plant, Sinusoid([1, 1, 1], 1.0, 0.0, [0, 0, 0]), scn.plant.x0)
    poly = load_scenario(str(SCENARIOS / "poly2_eampc.yaml")).plant.build()
    with pytest.raises(ValueError, match="pincherx plant"):
        scn.backend.build(poly, None, [0, 0])


# --------------------------------------------------------------------------- runner


class _ListSink:
    def __init__(self):
        self.messages = []

    def write(self, topic, t, step, data):
        self.messages.append((topic, t, step, data))


class _FakeBackend:
    def __init__(self, done_at):
        self.done_at, self.k = done_at, 0

    def reset(self, seed=None):
        self.k = 0
        return np.zeros(1), {"x": np.zeros(1), "delta": np.zeros(1), "omega": np.zeros(1),
                             "topics": {"/fake/state": {"k": 0}}}

    def advance(self, u, until):
        self.k += 1
        info = {"x": np.zeros(1), "delta": np.zeros(1), "omega": np.zeros(1), "u_applied": u,
                "segment": (np.array([until - 1, until]), np.zeros((2, 1))), "events": [],
                "topics": {"/fake/state": {"k": self.k}},
                "interval_topics": {"/fake/command": {"k": self.k - 1}}}
        if self.k == self.done_at:
            info.update(done=True, done_reason="stop rule met (test)")
        return np.zeros(1), info


class _FakeController:
    def reset(self, seed=None):
        pass

    def step(self, t, y):
        return Command(u=np.zeros(1), t_next=t + 1.0)


def _loop(done_at):
    scn = SimpleNamespace(logging=SimpleNamespace(prediction=True), duration=10.0, seed=0)
    sink = _ListSink()
    comp = SimpleNamespace(plant=None, controller=_FakeController(), backend=_FakeBackend(done_at))
    steps = closed_loop(scn, comp, sink, StopFlag())
    return steps, sink.messages


def test_runner_stops_early_when_the_backend_is_done_and_writes_its_topics():
    steps, msgs = _loop(done_at=3)
    assert steps == 3
    events = [d["message"] for tp, _, _, d in msgs if tp == "/controller/event"]
    assert events == ["stop rule met (test) at t=3.000 s: the run ends early"]
    state = [(t, s, d["k"]) for tp, t, s, d in msgs if tp == "/fake/state"]
    assert state == [(0.0, 0, 0), (1.0, 1, 1), (2.0, 2, 2), (3.0, 3, 3)]  # the final state too
    command = [(t, d["k"]) for tp, t, _, d in msgs if tp == "/fake/command"]
    assert command == [(0.0, 0), (1.0, 1), (2.0, 2)]  # stamped with the interval's start
    steps, msgs = _loop(done_at=None)  # never done: the full duration
    assert steps == 10 and not [m for m in msgs if m[0] == "/controller/event"]


# --------------------------------------------------------------------------- rerun 3-D


def test_rerun_sink_logs_3d_fields_and_a_3d_blueprint(tmp_path):
    from rerun.chunk import RrdReader

    rrd = tmp_path / "recording.rrd"
    sink = RerunSink("save", rrd)
    sink.open(RunMeta("r3d", "unit", tmp_path, {}, signals={}))
    for k in range(3):
        sink.write("/arm/links", k * 0.5, k, {"strip3d": ARM.points([0.1 * k, 0, 0, 0])})
        sink.write("/arm/gripper", k * 0.5, k, {"path3d": [float(k), 0.0, 1.0]})
        sink.write("/arm/joints", k * 0.5, k, {"q": [0.1 * k, 0, 0, 0], "q_target": [0, 0, 0, 0]})
    sink.write("/arm/target", 0.0, 0, {"points3d": [[35.0, 0.0, 269.45]]})
    sink.close()
    reader = RrdReader(rrd)
    last = {}
    for c in reader.stream().filter(content="/arm/**").to_chunks():
        rb = c.to_record_batch()
        for name in rb.schema.names:
            if ":" in name:
                last[(c.entity_path, name)] = rb.column(name).to_pylist()[-1]
    np.testing.assert_allclose(np.array(last[("/arm/links", "LineStrips3D:strips")][0]),
                               ARM.points([0.2, 0, 0, 0]), rtol=1e-6)
    assert np.array(last[("/arm/gripper", "LineStrips3D:strips")][0]).shape == (3, 3)  # trail
    np.testing.assert_allclose(last[("/arm/target", "Points3D:positions")], [[35.0, 0.0, 269.45]],
                               rtol=1e-6)
    assert ("/arm/joints/q", "Scalars:scalars") in last
    assert _blueprint_has_3d(rrd)


def _blueprint_has_3d(rrd) -> bool:
    from rerun.chunk import RrdReader

    reader = RrdReader(rrd)
    for store in reader.blueprints():
        for c in reader.stream(store=store).to_chunks():
            rb = c.to_record_batch()
            for name in rb.schema.names:
                if "class" in name.lower() and "3D" in str(rb.column(name).to_pylist()):
                    return True
    return False


def test_max_violation_uses_the_asymmetric_box(tmp_path):
    scn = load_scenario(str(REACH))
    resolved = scn.resolved()
    from rampc_cli.analysis.metrics import compute_metrics

    # z 250 mm below the target: 35 mm under the workspace floor (x_min = −215)
    log = RunLog(tmp_path, messages={
        "/truth/segment": [{"t": [0.0, 1.0], "x": [[0.0, 0.0, 0.0], [0.0, 0.0, -250.0]]}],
        "/plant/u": [{"u": [0.0, 0.0, 0.0]}]}, times={"/plant/u": [0.0]},
        metadata={"scenario": {"json": json.dumps(resolved)}, "signals": {"json": "{}"}})
    m = compute_metrics(log)
    assert m["max_violation.x3"] == pytest.approx(35.0)
    assert m["max_violation.x1"] == 0.0 and m["max_violation.x2"] == 0.0


# --------------------------------------------------------------------------- the headline run


@pytest.mark.slow
def test_pincherx_reach_runs_to_the_stop_rule_with_the_3d_recording(tmp_path):
    env = {**os.environ, "RAMPC_CACHE_DIR": str(tmp_path / "cache")}  # a fresh machine
    proc = subprocess.run(rampc_cmd("run", REACH, "--rerun", "save", "--out", tmp_path / "runs"),
                          capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr
    run_dir = Path(proc.stdout.strip().splitlines()[-1])
    if not run_dir.is_absolute():
        run_dir = tmp_path / run_dir
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["status"] == "completed" and manifest["steps"] < 50
    log = read_mcap(run_dir / "log.mcap")
    events = log.field("/controller/event", "message")
    assert any(e.startswith("stop rule met") for e in events), events
    # the separable law: three complete per-axis partitions, every update explicit, no warning
    assert any("3 independent blocks" in e and e.endswith("complete") for e in events), events
    warnings = [e["message"] for e in log.messages["/controller/event"] if e["level"] == "warning"]
    # only the monitors warn: the servo-level truth breaks Ch. 4 Lemmas 1–2 of the task-space
    # model (the model–plant mismatch the headline's description names)
    assert warnings and all(": monitor sigma_error: " in m or ": monitor model_mismatch: " in m
                            for m in warnings), warnings
    assert set(log.field("/controller/status", "path")) == {"explicit"}
    _, q = log.series("/arm/joints", "q")
    _, q_star = log.series("/arm/joints", "q_target")
    _, q_true = log.series("/arm/joints", "q_true")
    assert np.abs(q[-1] - q_star[-1]).max() <= 0.0012  # the stop tolerance
    plant = load_scenario(str(REACH)).plant.build()
    assert all(plant.arm.within_limits(v) for v in q_true)  # no joint limit violated
    assert all(plant.arm.within_limits(v) for v in log.field("/arm/command", "q_goal"))
    metrics = json.loads((run_dir / "metrics.json").read_text())
    viol = {k: v for k, v in metrics.items() if k.startswith("max_violation")}
    assert len(viol) == 6 and all(v == 0.0 for v in viol.values()), viol  # workspace and U
    assert metrics["explicit_share"] == 1.0
    _, p = log.series("/arm/position", "p")
    assert np.linalg.norm(p[-1] - plant.target) < 0.5  # mm
    rrd = run_dir / "recording.rrd"
    assert rrd.is_file() and (run_dir / "log.mcap").is_file()
    from rerun.chunk import RrdReader

    kinds = {(c.entity_path, n) for c in RrdReader(rrd).stream().filter(content="/arm/**").to_chunks()
             for n in c.to_record_batch().schema.names if ":" in n}
    assert {("/arm/links", "LineStrips3D:strips"), ("/arm/gripper", "LineStrips3D:strips"),
            ("/arm/target", "Points3D:positions"), ("/arm/joints/q", "Scalars:scalars")} <= kinds
    assert _blueprint_has_3d(rrd)


@pytest.mark.slow
def test_pincherx_reach_is_deterministic_across_fresh_partition_builds(tmp_path):
    """The explicit partition is complete (no region or time limit decides it), so two
    machines (here: two empty caches) log the same signals and the same solve paths."""
    logs = []
    for i in range(2):
        env = {**os.environ, "RAMPC_CACHE_DIR": str(tmp_path / f"cache{i}")}
        proc = subprocess.run(rampc_cmd("run", REACH, "--out", tmp_path / f"r{i}", "--rerun", "off",
                                        "-q"), capture_output=True, text=True, timeout=300, env=env)
        assert proc.returncode == 0, proc.stderr
        logs.append(read_mcap(Path(proc.stdout.strip().splitlines()[-1]) / "log.mcap"))
    timing = {"/controller/solve_time", "/controller/event"}
    a, b = logs
    assert a.topics() == b.topics()
    for topic in a.topics():
        if topic not in timing:
            assert a.messages[topic] == b.messages[topic], topic
