"""Safety of the ``dynamixel`` backend: the pure goal limiter (unit-tested without
hardware) and the checks on the servos (:func:`check_servos`, on a :class:`~.bus.Bus`), the
pose (:func:`check_pose`) and the tracking of every cycle (:class:`TrackingCheck`)."""

from __future__ import annotations

import math

import numpy as np

from rampc_cli.backends.dynamixel.arming import HardwareError
from rampc_cli.backends.dynamixel.bus import ids_text
from rampc_cli.dxl import pincherx as px
from rampc_cli.dxl import xl430 as xl
from rampc_cli.dxl.protocol import describe_hw_error

# The waist stops one tick short of ±180° so that a goal never wraps to the other side.
WAIST_MARGIN = xl.RAD_PER_TICK


def box_violation(p, lower, upper) -> float:
    p = np.asarray(p, float)
    return float(np.max(np.maximum(np.maximum(p - upper, lower - p), 0.0)))


def safe_goal(q_meas, q_goal, lower, upper, max_step, fk, x_lower, x_upper):
    """Make a joint goal safe: joint limits, bounded step, gripper inside the workspace box.

    Returns ``(q_safe, notes)``; ``notes`` says what was limited. The step is scaled as a
    whole (its direction is kept). When the measured pose is itself outside the box, only a
    goal that reduces the violation is accepted; otherwise the arm holds."""
    q_meas = np.asarray(q_meas, float)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    notes = []
    q = np.asarray(q_goal, float).copy()
    if not np.all(np.isfinite(q)):
        return q_meas.copy(), ["non-finite joint goal from the IK step: holding"]
    clipped = np.clip(q, lower, upper)
    if np.any(np.abs(clipped - q) > 1e-12):
        names = [px.ARM_JOINTS[i] for i in np.flatnonzero(np.abs(clipped - q) > 1e-12)]
        notes.append(f"joint limit: {', '.join(names)} clipped")
        q = clipped
    dq = q - q_meas
    biggest = float(np.max(np.abs(dq))) if dq.size else 0.0
    if biggest > max_step:
        q = q_meas + dq * (max_step / biggest)
        notes.append(f"step limit: largest joint step {biggest:.3f} rad scaled to {max_step:g} rad")
    q = np.clip(q, lower, upper)
    v_meas = box_violation(fk(q_meas), x_lower, x_upper)
    v_goal = box_violation(fk(q), x_lower, x_upper)
    if v_goal > 0.0 and v_goal >= v_meas:
        if v_meas > 0.0:
            notes.append(f"workspace: gripper outside X by {v_meas:.1f} mm and the step does not reduce it: holding")
            return q_meas.copy(), notes
        lo_s, hi_s = 0.0, 1.0
        dq = q - q_meas
        for _ in range(30):
            mid = 0.5 * (lo_s + hi_s)
            if box_violation(fk(q_meas + mid * dq), x_lower, x_upper) > 0.0:
                hi_s = mid
            else:
                lo_s = mid
        q = q_meas + lo_s * dq
        notes.append(f"workspace: step scaled to {lo_s:.3f} to keep the gripper inside X")
    return q, notes


def joint_limits(plant, cfg) -> tuple[np.ndarray, np.ndarray]:
    """The plant's joint limits, the waist kept off ±180°, tightened by ``joint_lower``/``joint_upper``."""
    lower, upper = plant.arm.q_lower.copy(), plant.arm.q_upper.copy()
    lower[0], upper[0] = max(lower[0], -math.pi + WAIST_MARGIN), min(upper[0], math.pi - WAIST_MARGIN)
    if cfg.joint_lower is not None:
        lower = np.maximum(lower, cfg.joint_lower)
    if cfg.joint_upper is not None:
        upper = np.minimum(upper, cfg.joint_upper)
    return lower, upper


def check_servos(bus, cfg) -> tuple[dict[int, tuple[int, int]], list[tuple[str, str]]]:
    """Every servo of ``bus`` answers, is an XL430-W250 in position mode with the expected
    drive direction and no hardware error (:class:`HardwareError` naming each that is not).
    Returns ``({ID: (Min, Max Position Limit)} in ticks, events)`` (a Homing Offset warns)."""
    missing, wrong = [], []
    for i in bus.ids:
        for _ in range(cfg.retries + 1):
            model, comm, err = bus.ping(i)
            if comm == bus.sdk.COMM_SUCCESS:
                break
        if comm != bus.sdk.COMM_SUCCESS:
            missing.append(i)
        elif model != xl.MODEL_NUMBER:
            wrong.append(f"ID {i} is model {model}")
    if missing:
        found, _ = bus.broadcast_ping()  # ~0.8 s, only on this error path
        seen = ", ".join(f"{i} (model {m[0]})" for i, m in sorted(found.items())) or "none"
        raise HardwareError(
            f"no answer from servo(s) {ids_text(missing)} on {cfg.port} at {cfg.baud_rate} "
            f"bit/s (IDs found by a broadcast ping: {seen}); check power (12 V), the cable, "
            "the baud rate and the IDs")
    if wrong:
        raise HardwareError(f"expected XL430-W250 servos (model {xl.MODEL_NUMBER}): "
                            + "; ".join(wrong))
    problems, events = [], []
    tick_limits = {}
    for k, i in enumerate(bus.ids):
        mode, _ = bus.read(i, xl.OPERATING_MODE.addr, 1)
        if mode != xl.POSITION_MODE:
            problems.append(f"ID {i} is in operating mode {mode}, not 3 (position control)")
        drive, _ = bus.read(i, xl.DRIVE_MODE.addr, 1)
        if bool(drive & 1) != cfg.reverse[k]:
            problems.append(f"ID {i} has Drive Mode {drive} (direction {'reverse' if drive & 1 else 'normal'}), "
                            f"the configuration expects {'reverse' if cfg.reverse[k] else 'normal'}")
        hw, _ = bus.read(i, xl.HW_ERROR.addr, 1)
        if hw:
            problems.append(f"ID {i} reports a hardware error: {describe_hw_error(hw)} (0x{hw:02X}); "
                            "power-cycle it after fixing the cause")
        offset, _ = bus.read(i, xl.HOMING_OFFSET.addr, 4)
        if offset:
            events.append(("warning", f"servo {i} has Homing Offset {offset} ticks: "
                           "joint angles include it"))
        hi, _ = bus.read(i, xl.MAX_POS.addr, 4)
        lo, _ = bus.read(i, xl.MIN_POS.addr, 4)
        tick_limits[i] = (lo, hi)
    if problems:
        raise HardwareError("servo configuration: " + "; ".join(problems))
    return tick_limits, events


def check_pose(q, what: str, lower, upper, fk, workspace) -> None:
    """The arm joints ``q`` inside ``[lower, upper]`` and the gripper ``fk(q)`` inside the
    ``workspace`` box, else :class:`HardwareError` saying where the arm ``what`` (starts,
    would end, would pass)."""
    tol = 1e-6
    bad = [f"{px.ARM_JOINTS[k]} {q[k]:.3f} rad outside [{lower[k]:.3f}, {upper[k]:.3f}]"
           for k in range(4) if not (lower[k] - tol <= q[k] <= upper[k] + tol)]
    if bad:
        raise HardwareError(f"the arm {what} outside its joint limits: " + "; ".join(bad)
                            + ("; move it by hand (torque off) into range" if what == "starts" else ""))
    p = fk(q)
    v = box_violation(p, workspace.lower, workspace.upper)
    if v > 0:
        raise HardwareError(f"the gripper {what} at {np.round(p, 1).tolist()} mm, {v:.1f} mm outside "
                            f"the workspace box [{workspace.lower.tolist()}, {workspace.upper.tolist()}]")


class TrackingCheck:
    """Each joint must follow its goals: a gross miss in one cycle, or misses summing to
    more than half the commanded motion over ``follow_window`` cycles (the IK starts every
    step from the measured angles, so a joint that stopped following shows up as misses
    equal to its steps, never as a growing error)."""

    def __init__(self, cfg):
        self.cfg = cfg
        self.window: list[tuple[np.ndarray, np.ndarray]] = []  # (miss, step) of the last cycles

    def problems(self, q_before, q_written, q_measured, T) -> list[str]:
        """What did not follow in the cycle of ``T`` s that wrote ``q_written`` from
        ``q_before`` and ended at ``q_measured`` (empty: every joint followed)."""
        cfg = self.cfg
        v = cfg.profile_velocity * xl.VEL_UNIT if cfg.profile_velocity else xl.V_NO_LIMIT
        step = np.abs(q_written - q_before)
        miss = np.abs(q_measured - q_written)
        self.window.append((miss, step))
        self.window = self.window[-cfg.follow_window:]
        gross = miss > cfg.max_tracking_error + np.maximum(0.0, step - v * T)
        bad = [f"{px.ARM_JOINTS[k]} {miss[k]:.3f} rad from its goal" for k in np.flatnonzero(gross)]
        if len(self.window) == cfg.follow_window:
            sum_miss = np.sum([m for m, _ in self.window], axis=0)
            sum_step = np.sum([d for _, d in self.window], axis=0)
            lazy = (sum_miss > 0.5 * sum_step) & (sum_miss > cfg.follow_tolerance) & ~gross
            bad += [f"{px.ARM_JOINTS[k]} missed {sum_miss[k]:.3f} of {sum_step[k]:.3f} rad commanded over "
                    f"{cfg.follow_window} cycles" for k in np.flatnonzero(lazy)]
        return bad
