"""Backend ``dynamixel``: the real PincherX-100 over DYNAMIXEL servos (Protocol 2.0, U2D2).

Gymnasium's shape, like ``sim``: ``reset(seed) -> (y, info)``, ``advance(u, until) ->
(y, info)``, ``close()``. The controller works in task space (``x`` = gripper − target in mm,
``u`` the gripper velocity in mm/s: the ``pincherx`` plant); this backend maps it to the
joints with the arm's kinematics (:mod:`rampc_cli.plants.pincherx`: ``PincherArm.fk`` for
the measurement ``y = FK(q) − p_ref``, :func:`~rampc_cli.plants.pincherx.joint_goal` for the
command) — the same functions and the same ``/arm/...`` signals as the ``pincherx_sim``
backend.

**Moving the arm needs ``rampc run --armed``**, which sets the environment variable
``RAMPC_ARMED=1`` (see :data:`ARMED_ENV`). Without it the backend opens the port, pings the
servos, checks them and reads where the arm is — all read-only — and then refuses: the run
fails with ``refusing to move the arm without --armed: …``; torque is never enabled.

On start (``reset``):

1. open the port at ``baud_rate``; ping every ID in ``ids`` (the first four are the arm
   joints waist, shoulder, elbow, wrist angle; a fifth, the gripper, is held where it is);
2. check Model Number 1060 (XL430-W250), Operating Mode 3 (position), Drive Mode
   direction bits as the PincherX is configured, no Hardware Error Status; read the Min/Max
   Position Limits (the joint limits used are the tighter of those and ``joint_lower``/
   ``joint_upper``) and the present positions, which must lie inside the limits and give a
   gripper position inside the plant's workspace box;
3. (armed) write Profile Velocity / Acceleration, Goal Position = present position, arm the
   Bus Watchdog if ``watchdog_ms`` is set, torque on, each write confirmed by its status
   packet;
4. (``move_to_start``, default on) bring the arm to the scenario's ``plant.q0`` along the
   straight joint-space path at ``start_speed`` rad/s, streamed as small goal steps, each
   checked (joint limits, gripper inside the workspace box) and followed (a joint lagging
   more than ``max_step`` behind its goal, or not settling, stops the run): the real arm
   then starts where the simulation does. The wall clock of the run starts after this
   (``t = 0``).

Each cycle (``advance``): the IK step (least joint motion, posture pull toward ``q*``)
turns ``u`` held for ``T = until - t`` into joint goals; they are made safe *before
anything is written* — clipped to the joint limits (the plant's, tightened by
``joint_lower``/``joint_upper`` and by the servos' own Min/Max Position Limits), the step
from the measured angles scaled down to at most ``max_step`` rad on every joint, and scaled
back further (bisection along the step) until the gripper stays inside the workspace box;
the goals are rounded to ticks and clamped to the servos' limits; then
ONE sync write of the goal positions (GroupSyncWrite, no reply), a sleep until ``until`` on
the wall clock of the run, and ONE sync read of the present positions (GroupSyncRead).
``y = FK(q) − p_ref``. The stop rule of the plant ends the run (``info["done"]``) when
every measured joint is within ``stop_tolerance`` of ``q*``, as in simulation. Each cycle
logs (an ``info`` event) the loop latency (sync read start → goals written: read +
controller + IK + write), its parts, and a deadline miss (a warning) when the latency
exceeds ``latency_budget`` or the cycle woke up later than that after its deadline; the
same numbers are in ``info["timing"]``.

Safety on failure: a failed sync read / write (no status packet, corrupt packet) is
retried up to ``retries`` times; then — and on a hardware alert (status bit 7: overload,
overheating …), when a servo that missed replies answers again with torque off (it lost
power or rebooted), or when a joint stops following its goals (a miss of more than
``max_tracking_error`` in one cycle, or misses summing to more than half its commanded
motion over ``follow_window`` cycles: blocked, limp, or its Bus Watchdog tripped — the
message says which, from the torque, hardware-error and watchdog registers) — the arm is
made safe as ``on_fault`` says (default ``torque_off``) and
:class:`HardwareError` is raised, which the runner records as a failed run with the reason.
Every exit path leaves torque off or the arm holding, as ``on_exit`` says: the runner calls
``close()`` after a normal end, an exception or SIGINT/SIGTERM (which it turns into a
stop after the current cycle); ``close`` is also registered with ``atexit``, and SIGHUP
(terminal closed) is routed to the runner's SIGTERM handler. A SIGKILL runs no code: set
``watchdog_ms`` to arm each servo's Bus Watchdog (control table 98, unit 20 ms), and the
servos stop and hold on their own when no packet arrives within that time (it must exceed
the control period, since the bus is quiet between the write and the read of a cycle).

``torque_off`` on a real PincherX lets the arm drop (the shoulder and elbow carry its
weight): ``on_exit: rest`` first takes it back to the sleep pose (the checked, streamed
path of the start move; Ctrl-C during it turns torque off at once), ``hold`` keeps it
where it is. After a fault the arm is never moved: ``on_fault`` is ``torque_off`` or
``hold``. ``close`` prints the outcome (``rampc: arm: …``) on stderr.

The truth ``x`` in ``info`` is the measurement itself (there is no other), ``Δ`` is the
model mismatch over the interval, ``(y_{k+1} − y_k − T u_k)/T``, as ``pincherx_sim``
reports it. ``info["topics"]``: ``/arm/links``, ``/arm/gripper``, ``/arm/position``,
``/arm/joints`` (``q`` measured; ``q_true`` is the same, there is no other), ``/arm/target``
(first sample); ``info["interval_topics"]``: ``/arm/command`` {q_goal, qdot}, ``/arm/ik``
and ``/hardware/timing`` {latency, read, compute, write, wake, deadline_miss} (s).
A ``disturbance`` other than ``none`` is refused (the real world supplies it).
"""

from __future__ import annotations

import atexit
import math
import os
import signal
import statistics
import sys
import threading
import time
from typing import Literal

import numpy as np
from pydantic import Field, NonNegativeInt, PositiveFloat, field_validator, model_validator

from rampc_cli.config import Strict
from rampc_cli.dxl.servo import RAD_PER_TICK, V_NO_LIMIT, VEL_UNIT, rad_to_ticks, ticks_to_rad

ARMED_ENV = "RAMPC_ARMED"
MODEL_XL430_W250 = 1060
JOINTS = ("waist", "shoulder", "elbow", "wrist_angle")

# Control table (XL430-W250)
ADDR_MODEL = 0
ADDR_DRIVE_MODE = 10
ADDR_OPERATING_MODE = 11
ADDR_HOMING_OFFSET = 20
ADDR_MAX_POS = 48
ADDR_MIN_POS = 52
ADDR_TORQUE = 64
ADDR_HW_ERROR = 70
ADDR_WATCHDOG = 98
ADDR_PROFILE_ACC = 108
ADDR_PROFILE_VEL = 112
ADDR_GOAL_POS = 116
ADDR_PRESENT_POS = 132

# The waist stops one tick short of ±180° so that a goal never wraps to the other side.
WAIST_MARGIN = RAD_PER_TICK


class HardwareError(RuntimeError):
    """A hardware run could not start or had to stop; the arm was made safe first."""


class NotArmedError(HardwareError):
    """The run would move the arm but ``--armed`` (``RAMPC_ARMED=1``) was not given."""


def armed() -> bool:
    return os.environ.get(ARMED_ENV, "") == "1"


def load_sdk():
    """Import dynamixel_sdk lazily (it is the optional extra ``hardware``)."""
    try:
        import dynamixel_sdk
    except ImportError as exc:
        raise HardwareError(
            "the dynamixel backend needs the DYNAMIXEL SDK: pip install 'rampc[hardware]' "
            "(or pip install dynamixel-sdk)") from exc
    return dynamixel_sdk


class DynamixelConfig(Strict):
    """Real PincherX-100 over DYNAMIXEL SDK (Protocol 2.0); moves only with `rampc run --armed`."""

    type: Literal["dynamixel"] = "dynamixel"
    port: str = Field(default="/dev/ttyUSB0",
                      description="serial port of the U2D2 (Linux /dev/ttyUSB0; an emulator prints its /dev/pts/N)")
    baud_rate: Literal[57600, 115200, 1000000, 2000000, 3000000, 4000000] = Field(
        default=1000000, description="bus baud rate in bit/s (PincherX-100: 1 000 000)")
    ids: list[int] = Field(default=[1, 2, 3, 4, 5], min_length=4, max_length=5,
                           description="servo IDs: waist, shoulder, elbow, wrist angle[, gripper (held)]")
    reverse: list[bool] | None = Field(
        default=None,
        description="expected Drive Mode direction bit per ID, checked at start (default: Interbotix px100.yaml, shoulder, elbow and wrist reversed: [false, true, true, true, false])")
    profile_velocity: NonNegativeInt = Field(
        default=60, le=32767, description="Profile Velocity (112), unit 0.229 rev/min (60 ≈ 1.44 rad/s); 0 = no limit")
    profile_acceleration: NonNegativeInt = Field(
        default=20, le=32767, description="Profile Acceleration (108), unit 214.577 rev/min² (20 ≈ 7.5 rad/s²); 0 = no limit")
    joint_lower: list[float] | None = Field(
        default=None, min_length=4, max_length=4,
        description="tighter joint lower limits for the real arm, rad (default: the plant's; the servos' Min Position Limits also apply)")
    joint_upper: list[float] | None = Field(
        default=None, min_length=4, max_length=4,
        description="tighter joint upper limits for the real arm, rad (default: the plant's; the servos' Max Position Limits also apply)")
    max_step: PositiveFloat = Field(default=0.3, le=1.0,
                                    description="largest change of any joint goal per cycle, rad (the plant's max_step applies too)")
    move_to_start: bool = Field(
        default=True, description="armed: first move the arm slowly to plant.q0 (straight joint-space path, checked), then start the clock")
    start_speed: PositiveFloat = Field(default=0.4, le=2.0,
                                       description="joint speed of the move to the start pose, rad/s")
    retries: NonNegativeInt = Field(default=3, le=20,
                                    description="retries of a failed sync read/write before the safe stop")
    latency_budget: PositiveFloat = Field(
        default=0.05, description="s: a cycle whose measurement→command latency or wake-up lateness exceeds this is a deadline miss")
    on_exit: Literal["torque_off", "hold", "rest"] = Field(
        default="torque_off", description="what the servos do when the run ends (torque_off: limp; hold: keep the last position; rest: back to the sleep pose at start_speed — Ctrl-C aborts — then torque off)")
    on_fault: Literal["torque_off", "hold"] = Field(
        default="torque_off", description="what the servos do after a communication or hardware fault")
    watchdog_ms: int | None = Field(
        default=None, ge=20, le=2540,
        description="arm each servo's Bus Watchdog (98) with this timeout, ms (multiple of 20, > the control period): the servos stop by themselves if the host dies")
    max_tracking_error: PositiveFloat = Field(
        default=0.2, description="rad: a joint ending a cycle farther than this from its goal (beyond what the profile velocity allows in T) stops the run")
    follow_window: int = Field(
        default=3, ge=1, le=50, description="cycles over which a joint must follow its goals: it stops the run when its misses sum to more than half of its commanded steps and more than follow_tolerance (blocked, limp, Bus Watchdog tripped)")
    follow_tolerance: PositiveFloat = Field(
        default=0.05, description="rad: the smallest summed miss over follow_window cycles that counts as not following")
    start_tolerance: PositiveFloat = Field(
        default=20.0, description="mm: warn when the measured start is farther than this from plant.x0")

    @field_validator("watchdog_ms")
    @classmethod
    def _wd_multiple(cls, v):
        if v is not None and v % 20:
            raise ValueError(f"the Bus Watchdog counts in 20 ms units: use a multiple of 20 (got {v})")
        return v

    @model_validator(mode="after")
    def _check(self):
        problems = []
        if len(set(self.ids)) != len(self.ids) or not all(0 <= i <= 252 for i in self.ids):
            problems.append("[ids] must be distinct servo IDs in 0..252")
        if self.reverse is None:
            self.reverse = [False, True, True, True, False][:len(self.ids)]
        if len(self.reverse) != len(self.ids):
            problems.append(f"[reverse] needs one entry per ID ({len(self.ids)})")
        if self.joint_lower is not None and self.joint_upper is not None and any(
                lo >= hi for lo, hi in zip(self.joint_lower, self.joint_upper)):
            problems.append("[joint_lower] every lower limit must be below its upper limit")
        if problems:
            raise ValueError("\n".join(problems))
        return self

    def build(self, plant, disturbance, x0) -> DynamixelBackend:
        return DynamixelBackend(self, plant, disturbance, x0)


# --- pure safety helpers (unit-tested without hardware) ------------------------------------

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
        names = [JOINTS[i] for i in np.flatnonzero(np.abs(clipped - q) > 1e-12)]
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


# --- the backend ------------------------------------------------------------------------------

class DynamixelBackend:
    def __init__(self, cfg: DynamixelConfig, plant, disturbance, x0):
        from rampc_cli.backends.disturbances import Zero

        if getattr(plant, "arm", None) is None:
            raise ValueError(f"backend dynamixel needs the pincherx plant (got '{plant.name}')")
        if disturbance is not None and not isinstance(disturbance, Zero):
            raise ValueError("backend dynamixel drives the real arm: the world supplies the "
                             "disturbance; set `disturbance: {type: none}`")
        self.cfg, self.plant = cfg, plant
        self.n = plant.n
        self.arm_ids = list(cfg.ids[:4])
        self.all_ids = list(cfg.ids)
        self.target = np.asarray(plant.target, float)
        self.q_start = np.asarray(plant.q0, float)
        self.q_star = np.asarray(plant.q_target, float)
        self.workspace = plant.workspace
        self.x0 = np.asarray(x0, float) if x0 is not None else None
        self.max_step = min(cfg.max_step, plant.max_step or cfg.max_step)
        lower, upper = plant.arm.q_lower.copy(), plant.arm.q_upper.copy()
        lower[0], upper[0] = max(lower[0], -math.pi + WAIST_MARGIN), min(upper[0], math.pi - WAIST_MARGIN)
        if cfg.joint_lower is not None:
            lower = np.maximum(lower, cfg.joint_lower)
        if cfg.joint_upper is not None:
            upper = np.minimum(upper, cfg.joint_upper)
        self.lower, self.upper = lower, upper
        self.arm = None  # the plant's arm with the hardware limits, made in reset
        self.sdk = None
        self.port = self.ph = None
        self._sync_read = self._sync_write = None
        self.tick_limits: dict[int, tuple[int, int]] = {}
        self._touched = False  # we wrote something that moves/holds the arm
        self._safe_done = False
        self._closed = False
        self._close_lock = threading.Lock()
        self._pending_events: list[tuple[str, str]] = []
        self._restore_signals: dict = {}
        self._ik_state = None
        self._follow: list = []
        self.t = 0.0
        self.k = 0
        self.q = None  # measured arm joints, rad
        self.q_hold: dict[int, int] = {}  # ID -> ticks to hold (gripper)
        self.ticks: dict[int, int] = {}
        self.p = self.y = None
        self.latencies: list[float] = []
        self.misses = 0
        self.retry_count = 0
        self._last_read = (0.0, 0.0)
        self.report: dict = {}

    def _sdk_err(self, comm, err=0) -> str:
        parts = []
        if comm != self.sdk.COMM_SUCCESS:
            parts.append(self.ph.getTxRxResult(comm))
        if err:
            parts.append(self.ph.getRxPacketError(err))
        return " ".join(parts)

    def _read_once(self, dxl_id, addr, size):
        """One unicast READ whose status packet is checked to carry ``size`` bytes.

        The SDK returns the first status packet with the right ID: after a timeout, a late
        status of an earlier sync read (4 bytes of position) can arrive in its place, and
        ``read1ByteTxRx`` would return its first byte as the value. The length check
        rejects it. Returns ``(value or None, comm, err)``."""
        sdk = self.sdk
        tx = [0] * 14
        tx[4], tx[5], tx[6], tx[7] = dxl_id, 7, 0, sdk.INST_READ
        tx[8], tx[9], tx[10], tx[11] = addr & 0xFF, addr >> 8, size & 0xFF, size >> 8
        self.port.is_using = False
        rx, comm, err = self.ph.txRxPacket(self.port, tx)
        if comm != sdk.COMM_SUCCESS:
            return None, comm, err
        if (rx[5] | (rx[6] << 8)) != size + 4:  # LEN = INST + ERR + data + CRC
            time.sleep(0.005)  # let the rest of a stale burst arrive: the next send flushes it
            return None, sdk.COMM_RX_CORRUPT, 0
        value = int.from_bytes(bytes(rx[9:9 + size]), "little", signed=(size == 4))
        return value, comm, rx[8]

    def _read(self, dxl_id, addr, size):
        """Unicast read with retries; returns ``(value, err)`` (4-byte values signed) or raises."""
        last = ""
        for _ in range(self.cfg.retries + 1):
            value, comm, err = self._read_once(dxl_id, addr, size)
            if comm == self.sdk.COMM_SUCCESS and not (err & 0x7F):
                return value, err
            last = self._sdk_err(comm, err)
        raise HardwareError(f"servo {dxl_id}: reading address {addr} failed after "
                            f"{self.cfg.retries + 1} tries: {last}")

    def _write(self, dxl_id, addr, size, value):
        fn = {1: self.ph.write1ByteTxRx, 2: self.ph.write2ByteTxRx, 4: self.ph.write4ByteTxRx}[size]
        last = ""
        for _ in range(self.cfg.retries + 1):
            comm, err = fn(self.port, dxl_id, addr, int(value) & ((1 << (8 * size)) - 1))
            if comm == self.sdk.COMM_SUCCESS and not (err & 0x7F):
                return err
            last = self._sdk_err(comm, err)
            if comm == self.sdk.COMM_SUCCESS:  # the servo refused: retrying will not help
                break
        raise HardwareError(f"servo {dxl_id}: writing {value} to address {addr} failed: {last}")

    def _make_group_read(self):
        sdk = self.sdk

        class SyncReadWithErrors(sdk.GroupSyncRead):
            """GroupSyncRead that keeps each status packet's ERR byte (hardware alerts)."""

            def rxPacket(self):
                self.last_result = False
                self.errors, self.failed_id = {}, None
                result = sdk.COMM_RX_FAIL
                for dxl_id in self.data_dict:
                    data, result, err = self.ph.readRx(self.port, dxl_id, self.data_length)
                    self.errors[dxl_id] = err
                    if result != sdk.COMM_SUCCESS:
                        self.failed_id = dxl_id
                        return result
                    self.data_dict[dxl_id] = data
                self.last_result = True
                return result

        group = SyncReadWithErrors(self.port, self.ph, ADDR_PRESENT_POS, 4)
        for i in self.all_ids:
            group.addParam(i)
        return group

    def _read_positions(self) -> dict[int, int]:
        """ONE sync read of Present Position (retried); {ID: ticks}."""
        sdk, g = self.sdk, self._sync_read
        last, failed_ids = "", set()
        for attempt in range(self.cfg.retries + 1):
            if attempt:
                self.retry_count += 1
                time.sleep(0.002)  # let a late or partial status packet arrive, then drop it
                self.port.is_using = False
                self.port.clearPort()
            t_start = time.perf_counter()
            comm = g.txRxPacket()
            if comm == sdk.COMM_SUCCESS:
                self._last_read = (t_start, time.perf_counter())
                alerts = [i for i, e in g.errors.items() if e & 0x80]
                if alerts:
                    self._hardware_alert(alerts)
                out = {}
                for i in self.all_ids:
                    v = g.getData(i, ADDR_PRESENT_POS, 4)
                    out[i] = v - (1 << 32) if v >= 1 << 31 else v
                if attempt:
                    self._pending_events.append(
                        ("warning", f"t={self.t:.3f}s: sync read succeeded on retry {attempt} (after: {last})"))
                    if self._touched and failed_ids:
                        self._check_torque(sorted(failed_ids))
                return out
            if getattr(g, "failed_id", None) is not None:
                failed_ids.add(g.failed_id)
            who = f" (servo {g.failed_id})" if getattr(g, "failed_id", None) is not None else ""
            last = f"{self.ph.getTxRxResult(comm)}{who}"
        self._fail(f"sync read of present positions failed {self.cfg.retries + 1} times: {last}")

    def _write_goals(self, goals: dict[int, int]) -> None:
        """ONE sync write of Goal Position (no reply; retried only on a transmit failure)."""
        sdk, g = self.sdk, self._sync_write
        g.clearParam()
        for i, ticks in goals.items():
            g.addParam(i, list(int(ticks).to_bytes(4, "little", signed=True)))
        last = ""
        for attempt in range(self.cfg.retries + 1):
            if attempt:
                self.retry_count += 1
                self.port.is_using = False
            comm = g.txPacket()
            if comm == sdk.COMM_SUCCESS:
                return
            last = self.ph.getTxRxResult(comm)
        self._fail(f"sync write of goal positions failed {self.cfg.retries + 1} times: {last}")

    def _hardware_alert(self, ids) -> None:
        details = []
        from rampc_cli.dxl.protocol import describe_hw_error

        for i in ids:
            try:
                bits, _ = self._read(i, ADDR_HW_ERROR, 1)
                details.append(f"servo {i}: {describe_hw_error(bits)} (Hardware Error Status 0x{bits:02X})")
            except HardwareError:
                details.append(f"servo {i}: alert bit set, Hardware Error Status unreadable")
        self._fail("hardware error: " + "; ".join(details)
                   + " — the servo has shut its torque off; power-cycle or REBOOT it after fixing the cause")

    def _fail(self, reason: str):
        stop = self._make_safe(self.cfg.on_fault)
        self._safe_done = True
        raise HardwareError(f"{reason}; safe stop: {stop}")

    def _broadcast(self, addr, size, value, ids=None) -> None:
        """A sync write of one value to several servos (no reply: reaches every live one)."""
        g = self.sdk.GroupSyncWrite(self.port, self.ph, addr, size)
        for i in ids or self.all_ids:
            g.addParam(i, list((int(value) & ((1 << (8 * size)) - 1)).to_bytes(size, "little")))
        self.port.is_using = False
        g.txPacket()

    def _make_safe(self, mode: str) -> str:
        """Torque off (confirmed per servo) or hold the last measured position; a report."""
        if self.port is None or not self._touched:
            return "torque was never enabled"
        sdk = self.sdk
        self.port.is_using = False
        try:
            if self.cfg.watchdog_ms:
                self._broadcast(ADDR_WATCHDOG, 1, 0)
            if mode == "hold" and self.ticks:
                g = sdk.GroupSyncWrite(self.port, self.ph, ADDR_GOAL_POS, 4)
                for i, t in self.ticks.items():
                    g.addParam(i, list(int(t).to_bytes(4, "little", signed=True)))
                g.txPacket()
                return f"holding the last measured position (goal = present on IDs {self._ids_text(self.ticks)})"
            for _ in range(2):
                self._broadcast(ADDR_TORQUE, 1, 0)
            confirmed, silent = [], []
            for i in self.all_ids:
                for _ in range(3):
                    value, comm, err = self._read_once(i, ADDR_TORQUE, 1)
                    if comm == sdk.COMM_SUCCESS and value == 0:
                        confirmed.append(i)
                        break
                    if comm == sdk.COMM_SUCCESS:
                        self.ph.write1ByteTxRx(self.port, i, ADDR_TORQUE, 0)
                else:
                    silent.append(i)
            text = f"torque off confirmed on ID(s) {self._ids_text(confirmed)}" if confirmed else "no servo confirmed torque off"
            if silent:
                text += (f"; ID(s) {self._ids_text(silent)} did not confirm (off the bus: torque off "
                         "if it lost power — check the arm)")
            return text
        except Exception as exc:  # noqa: BLE001 - report, the caller is already failing
            return f"safe stop incomplete: {type(exc).__name__}: {exc}"

    @staticmethod
    def _ids_text(ids) -> str:
        return ",".join(str(i) for i in ids) or "none"

    # --- Gymnasium-shaped API ----------------------------------------------------------
    def reset(self, seed: int | None = None):
        import dataclasses

        self.sdk = sdk = load_sdk()
        cfg = self.cfg
        self.port = sdk.PortHandler(cfg.port)
        try:
            opened = self.port.openPort()
        except Exception as exc:  # noqa: BLE001 - pyserial raises SerialException / OSError
            hint = " (add your user to the 'dialout' group)" if "ermission" in str(exc) else ""
            self.port = None
            raise HardwareError(f"cannot open {cfg.port}: {exc}{hint}") from None
        if not opened or not self.port.setBaudRate(cfg.baud_rate):
            raise HardwareError(f"cannot open {cfg.port} at {cfg.baud_rate} bit/s")
        self.ph = sdk.PacketHandler(2.0)
        self._check_servos()  # also tightens self.lower/upper to the servos' own limits
        self.arm = dataclasses.replace(self.plant.arm, q_lower=self.lower.copy(), q_upper=self.upper.copy())
        self._sync_read = self._make_group_read()
        self._sync_write = sdk.GroupSyncWrite(self.port, self.ph, ADDR_GOAL_POS, 4)
        ticks = self._read_positions()
        self._update_measurement(ticks)
        self._check_pose(self.q, "starts")
        if not armed():
            raise NotArmedError(
                f"refusing to move the arm without --armed: servos {self._ids_text(self.all_ids)} "
                f"found on {cfg.port} (XL430-W250, position mode), gripper at "
                f"{np.round(self.p, 1).tolist()} mm, joints {np.round(self.q, 3).tolist()} rad; "
                f"torque was not enabled. Clear the workspace and run again with `rampc run --armed` "
                f"(it sets {ARMED_ENV}=1)")
        self._start_motion(ticks)
        if cfg.move_to_start:
            self._move_to_start()
        elif self.x0 is not None and self.x0.shape == self.y.shape:
            d = float(np.linalg.norm(self.y - self.x0))
            if d > cfg.start_tolerance:
                self._pending_events.append(
                    ("warning", f"the gripper starts at {np.round(self.p, 1).tolist()} mm, {d:.1f} mm "
                                f"from FK(plant.q0) (the controller uses the measurement)"))
        self._t0 = time.perf_counter()
        self.t, self.k = 0.0, 0
        self._t_read_start, self._t_read_end = self._last_read  # the read y comes from
        info = {"x": self.y.copy(), "delta": np.zeros(self.n), "topics": self._topics(first=True)}
        return self.y.copy(), info

    def _check_servos(self) -> None:
        cfg, sdk = self.cfg, self.sdk
        missing, wrong = [], []
        for i in self.all_ids:
            for _ in range(cfg.retries + 1):
                model, comm, err = self.ph.ping(self.port, i)
                if comm == sdk.COMM_SUCCESS:
                    break
            if comm != sdk.COMM_SUCCESS:
                missing.append(i)
            elif model != MODEL_XL430_W250:
                wrong.append(f"ID {i} is model {model}")
        if missing:
            found, _ = self.ph.broadcastPing(self.port)  # ~0.8 s, only on this error path
            seen = ", ".join(f"{i} (model {m[0]})" for i, m in sorted(found.items())) or "none"
            raise HardwareError(
                f"no answer from servo(s) {self._ids_text(missing)} on {cfg.port} at {cfg.baud_rate} "
                f"bit/s (IDs found by a broadcast ping: {seen}); check power (12 V), the cable, "
                "the baud rate and the IDs")
        if wrong:
            raise HardwareError(f"expected XL430-W250 servos (model {MODEL_XL430_W250}): "
                                + "; ".join(wrong))
        problems = []
        self.tick_limits = {}
        for k, i in enumerate(self.all_ids):
            mode, _ = self._read(i, ADDR_OPERATING_MODE, 1)
            if mode != 3:
                problems.append(f"ID {i} is in operating mode {mode}, not 3 (position control)")
            drive, _ = self._read(i, ADDR_DRIVE_MODE, 1)
            if bool(drive & 1) != cfg.reverse[k]:
                problems.append(f"ID {i} has Drive Mode {drive} (direction {'reverse' if drive & 1 else 'normal'}), "
                                f"the configuration expects {'reverse' if cfg.reverse[k] else 'normal'}")
            hw, _ = self._read(i, ADDR_HW_ERROR, 1)
            if hw:
                from rampc_cli.dxl.protocol import describe_hw_error

                problems.append(f"ID {i} reports a hardware error: {describe_hw_error(hw)} (0x{hw:02X}); "
                                "power-cycle it after fixing the cause")
            offset, _ = self._read(i, ADDR_HOMING_OFFSET, 4)
            if offset:
                self._pending_events.append(("warning", f"servo {i} has Homing Offset {offset} ticks: "
                                             "joint angles include it"))
            hi, _ = self._read(i, ADDR_MAX_POS, 4)
            lo, _ = self._read(i, ADDR_MIN_POS, 4)
            self.tick_limits[i] = (lo, hi)
        if problems:
            raise HardwareError("servo configuration: " + "; ".join(problems))
        for k, i in enumerate(self.arm_ids):
            lo, hi = self.tick_limits[i]
            self.lower[k] = max(self.lower[k], ticks_to_rad(lo))
            self.upper[k] = min(self.upper[k], ticks_to_rad(hi))

    def _update_measurement(self, ticks: dict[int, int]) -> None:
        self.ticks = dict(ticks)
        self.q = np.array([ticks_to_rad(ticks[i]) for i in self.arm_ids])
        self.p = self.plant.arm.fk(self.q)
        self.y = self.p - self.target

    def _topics(self, first: bool = False) -> dict:
        q = self.q.copy()
        topics = {
            "/arm/links": {"strip3d": self.plant.arm.points(q)},
            "/arm/gripper": {"path3d": self.p.copy()},
            "/arm/position": {"p": self.p.copy()},
            "/arm/joints": {"q": q, "q_true": q, "q_target": self.q_star},
        }
        if first:
            topics["/arm/target"] = {"points3d": self.target[None, :]}
        return topics

    def _check_pose(self, q, what: str) -> None:
        tol = 1e-6
        bad = [f"{JOINTS[k]} {q[k]:.3f} rad outside [{self.lower[k]:.3f}, {self.upper[k]:.3f}]"
               for k in range(4) if not (self.lower[k] - tol <= q[k] <= self.upper[k] + tol)]
        if bad:
            raise HardwareError(f"the arm {what} outside its joint limits: " + "; ".join(bad)
                                + ("; move it by hand (torque off) into range" if what == "starts" else ""))
        p = self.plant.arm.fk(q)
        v = box_violation(p, self.workspace.lower, self.workspace.upper)
        if v > 0:
            raise HardwareError(f"the gripper {what} at {np.round(p, 1).tolist()} mm, {v:.1f} mm outside "
                                f"the workspace box [{self.workspace.lower.tolist()}, {self.workspace.upper.tolist()}]")

    def _start_motion(self, ticks) -> None:
        cfg = self.cfg
        self._touched = True  # from the first write on, every exit path makes the arm safe
        atexit.register(self.close)
        self._route_signals()
        try:
            for i in self.all_ids:
                if cfg.watchdog_ms:
                    self._write(i, ADDR_WATCHDOG, 1, 0)  # clear a previous Bus Watchdog Error
                self._write(i, ADDR_PROFILE_ACC, 4, cfg.profile_acceleration)
                self._write(i, ADDR_PROFILE_VEL, 4, cfg.profile_velocity)
                self._write(i, ADDR_GOAL_POS, 4, ticks[i])  # no jump when torque comes on
            for i in self.all_ids:
                self._write(i, ADDR_TORQUE, 1, 1)
            if cfg.watchdog_ms:
                for i in self.all_ids:
                    self._write(i, ADDR_WATCHDOG, 1, cfg.watchdog_ms // 20)
        except HardwareError as exc:
            self._fail(f"start-up failed: {exc}")
        self.q_hold = {i: ticks[i] for i in self.all_ids[4:]}
        self._pending_events.append(
            ("info", f"torque on: IDs {self._ids_text(self.all_ids)} on {cfg.port}; profile velocity "
                     f"{cfg.profile_velocity}, acceleration {cfg.profile_acceleration}; joint limits "
                     f"{np.round(self.lower, 3).tolist()}..{np.round(self.upper, 3).tolist()} rad; "
                     f"largest step {self.max_step:g} rad; bus watchdog {cfg.watchdog_ms or 'off'} ms"))

    def _goal_ticks(self, q) -> dict[int, int]:
        goals = {i: rad_to_ticks(q[k]) for k, i in enumerate(self.arm_ids)}
        goals.update(self.q_hold)
        for i, tk in goals.items():  # final guard: the servo's own EEPROM limits
            lo, hi = self.tick_limits[i]
            goals[i] = min(max(tk, lo), hi)
        return goals

    def _move_to_start(self) -> None:
        try:
            n, dist, took = self._stream_to(self.q_start, "the start pose plant.q0")
        except HardwareError as exc:
            self._fail(str(exc))
        self._pending_events.append(
            ("info", f"moved to the start pose plant.q0 in {took:.2f} s ({n} steps, {dist:.3f} rad "
                     f"on the farthest joint); gripper at {np.round(self.p, 1).tolist()} mm"))

    def _stream_to(self, q_to, what: str, dt: float = 0.05, settle_timeout: float = 3.0,
                   abort=None) -> tuple[int, float, float]:
        """Move along the straight joint-space path to ``q_to`` at ``start_speed``: the path
        is checked first (joint limits, workspace box), then streamed as goal steps every
        ``dt`` s, each followed. Raises :class:`HardwareError` (the caller makes it safe)."""
        q_from, q_to = self.q.copy(), np.asarray(q_to, float)
        try:
            self._check_pose(q_to, "would end")
            for s in np.linspace(0.0, 1.0, 101):
                self._check_pose(q_from + s * (q_to - q_from), "would pass")
        except HardwareError as exc:
            raise HardwareError(f"cannot move to {what} {np.round(q_to, 4).tolist()}: {exc}") from None
        dist = float(np.max(np.abs(q_to - q_from)))
        n = max(1, int(math.ceil(dist / (self.cfg.start_speed * dt))))
        t_begin = time.perf_counter()
        for j in range(1, n + 1):
            if abort is not None and abort():
                raise HardwareError(f"moving to {what}: aborted")
            q_goal = q_from + (j / n) * (q_to - q_from)
            self._write_goals(self._goal_ticks(q_goal))
            self._sleep_until(t_begin + j * dt)
            self._update_measurement(self._read_positions())
            lag = float(np.max(np.abs(q_goal - self.q)))
            if lag > max(self.max_step, 0.1) + 0.1:
                raise HardwareError(f"moving to {what}: a joint lags {lag:.3f} rad behind its goal "
                                    f"(blocked or not following) at {np.round(self.q, 3).tolist()} rad")
        t_end = time.perf_counter() + settle_timeout
        tol = 2.5 * RAD_PER_TICK
        while float(np.max(np.abs(self.q - q_to))) > tol:
            if time.perf_counter() > t_end:
                raise HardwareError(f"the arm did not settle at {what} within {settle_timeout:g} s: "
                                    f"{np.round(self.q, 4).tolist()} rad, target {np.round(q_to, 4).tolist()}")
            time.sleep(dt)
            self._update_measurement(self._read_positions())
        return n, dist, time.perf_counter() - t_begin

    def _go_to_rest(self) -> str:
        """on_exit = rest: back to the sleep pose (Ctrl-C aborts), then torque off."""
        from rampc_cli.plants.pincherx.kinematics import SLEEP_POSE

        aborted = []
        restore = None
        if threading.current_thread() is threading.main_thread():
            restore = signal.signal(signal.SIGINT, lambda s, f: aborted.append(s))
        try:
            if self.cfg.watchdog_ms:
                self._broadcast(ADDR_WATCHDOG, 1, 0)  # the move may outlast a quiet controller
            n, _, took = self._stream_to(SLEEP_POSE, "the sleep pose", abort=lambda: bool(aborted))
            text = f"moved to the sleep pose in {took:.2f} s; "
        except Exception as exc:  # noqa: BLE001 - whatever happened, torque goes off now
            text = f"going to rest failed ({exc}); "
        finally:
            if restore is not None:
                signal.signal(signal.SIGINT, restore)
        return text + self._make_safe("torque_off")

    def _route_signals(self) -> None:
        """SIGHUP → the SIGTERM handler (the runner's stop flag); when nobody handles
        SIGTERM (backend used outside the runner), SIGTERM/SIGHUP raise KeyboardInterrupt so
        that ``finally``/``atexit`` run ``close``."""
        if threading.current_thread() is not threading.main_thread():
            return

        def to_interrupt(signum, frame):
            raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

        term = signal.getsignal(signal.SIGTERM)
        for sig in (signal.SIGTERM, signal.SIGHUP):
            if signal.getsignal(sig) in (signal.SIG_DFL, None):
                handler = term if (sig == signal.SIGHUP and callable(term)) else to_interrupt
                self._restore_signals[sig] = signal.signal(sig, handler)

    def advance(self, u, until: float):
        from rampc_cli.plants.pincherx.kinematics import joint_goal

        t_enter = time.perf_counter()
        cfg, plant = self.cfg, self.plant
        events, self._pending_events = self._pending_events, []
        u_req = np.asarray(u, float).reshape(-1)
        u = u_req
        if not plant.U.contains(u, tol=1e-9):
            events.append(("warning", f"t={self.t:.3f}s: input {u.tolist()} saturated to U"))
            u = plant.U.clip(u)
        T = float(until) - self.t
        if T <= 0:
            self._fail(f"advance to {until} s is not after t = {self.t} s")
        if cfg.watchdog_ms and cfg.watchdog_ms <= 1000 * T + 20:
            self._fail(f"watchdog_ms = {cfg.watchdog_ms} would trip between two cycles of {1000 * T:.0f} ms "
                       "(the bus is quiet from the write to the next read): use more than the period")
        # --- command: the shared IK step, made safe, then ONE sync write
        q_before = self.q.copy()
        step = joint_goal(self.arm, q_before, u, T, q_posture=self.q_star,
                          posture_gain=plant.posture_gain, max_step=self.max_step)
        q_safe, notes = safe_goal(q_before, step.q_goal, self.lower, self.upper, self.max_step,
                                  self.plant.arm.fk, self.workspace.lower, self.workspace.upper)
        self._ik_events(step, T, u, events)
        for note in notes:
            events.append(("warning", f"t={self.t:.3f}s: {note}"))
        goals = self._goal_ticks(q_safe)
        q_written = np.array([ticks_to_rad(goals[i]) for i in self.arm_ids])
        t_w0 = time.perf_counter()
        self._write_goals(goals)
        t_w1 = time.perf_counter()
        latency = t_w1 - self._t_read_start
        compute = t_enter - self._t_read_end
        read_prev = self._t_read_end - self._t_read_start
        # --- wait for the deadline on the run's wall clock, then ONE sync read
        deadline = self._t0 + float(until)
        late_enter = t_w1 - deadline
        self._sleep_until(deadline)
        t_r0 = time.perf_counter()
        ticks = self._read_positions()
        t_r1 = time.perf_counter()
        wake = t_r0 - deadline
        y_prev = self.y.copy()
        self._update_measurement(ticks)
        self._check_tracking(q_before, q_written, T)
        miss = []
        if latency > cfg.latency_budget:
            miss.append(f"latency {1e3 * latency:.1f} ms > budget {1e3 * cfg.latency_budget:.0f} ms")
        if late_enter > 0:
            miss.append(f"command written {1e3 * late_enter:.1f} ms after the next deadline")
        if wake > cfg.latency_budget:
            miss.append(f"woke {1e3 * wake:.1f} ms after the deadline")
        self.latencies.append(latency)
        timing = {"latency": latency, "read": read_prev, "compute": compute, "write": t_w1 - t_w0,
                  "wake": wake, "deadline_miss": bool(miss)}
        if miss:
            self.misses += 1
            events.append(("warning", f"t={self.t:.3f}s: deadline miss (cycle {self.k}): " + "; ".join(miss)))
        events.append(("info", f"t={self.t:.3f}s: loop latency {1e3 * latency:.2f} ms (read {1e3 * read_prev:.2f}, "
                               f"compute {1e3 * compute:.2f}, write {1e3 * (t_w1 - t_w0):.2f}); "
                               f"wake-up {1e3 * wake:+.2f} ms"))
        if notes:  # the velocity the safe goal realises, not the one asked for
            u = (self.plant.arm.fk(q_safe) - (y_prev + self.target)) / T
        t_prev = self.t
        self._t_read_start, self._t_read_end = t_r0, t_r1
        self.t, self.k = float(until), self.k + 1
        delta = (self.y - y_prev - T * u) / T
        info = {
            "x": self.y.copy(), "delta": delta, "u_applied": np.asarray(u, float), "u_requested": u_req,
            "segment": (np.array([t_prev, self.t]), np.vstack([y_prev, self.y])),
            "events": events, "q": self.q.copy(), "q_goal": q_written, "timing": timing,
            "topics": self._topics(),
            "interval_topics": {"/arm/command": {"q_goal": q_written, "qdot": (q_written - q_before) / T},
                                "/arm/ik": step.report(), "/hardware/timing": timing},
        }
        err = np.abs(self.q - self.q_star)
        if float(err.max()) <= plant.stop_tolerance:
            info["done"] = True
            info["done_reason"] = (f"stop rule met (every joint within {plant.stop_tolerance:g} rad of its "
                                   f"target; largest error {err.max():.5f} rad, gripper "
                                   f"{np.linalg.norm(self.y):.3f} mm from the target)")
        return self.y.copy(), info

    def _check_tracking(self, q_before, q_written, T) -> None:
        """Each joint must follow its goals: a gross miss in one cycle, or misses summing to
        more than half the commanded motion over ``follow_window`` cycles (the IK starts
        every step from the measured angles, so a joint that stopped following shows up as
        misses equal to its steps, never as a growing error)."""
        cfg = self.cfg
        v = cfg.profile_velocity * VEL_UNIT if cfg.profile_velocity else V_NO_LIMIT
        step = np.abs(q_written - q_before)
        miss = np.abs(self.q - q_written)
        self._follow.append((miss, step))
        self._follow = self._follow[-cfg.follow_window:]
        gross = miss > cfg.max_tracking_error + np.maximum(0.0, step - v * T)
        bad = [f"{JOINTS[k]} {miss[k]:.3f} rad from its goal" for k in np.flatnonzero(gross)]
        if len(self._follow) == cfg.follow_window:
            sum_miss = np.sum([m for m, _ in self._follow], axis=0)
            sum_step = np.sum([d for _, d in self._follow], axis=0)
            lazy = (sum_miss > 0.5 * sum_step) & (sum_miss > cfg.follow_tolerance) & ~gross
            bad += [f"{JOINTS[k]} missed {sum_miss[k]:.3f} of {sum_step[k]:.3f} rad commanded over "
                    f"{cfg.follow_window} cycles" for k in np.flatnonzero(lazy)]
        if bad:
            self._fail(f"t={self.t:.3f}s: the arm does not follow its goals ({'; '.join(bad)}): "
                       + self._diagnose())

    def _diagnose(self) -> str:
        """Why servos might not follow: torque, hardware error and watchdog registers."""
        found = []
        for i in self.arm_ids:
            regs = {}
            for name, addr in (("torque", ADDR_TORQUE), ("hw", ADDR_HW_ERROR), ("wd", ADDR_WATCHDOG)):
                value, comm, _ = self._read_once(i, addr, 1)
                regs[name] = value if comm == self.sdk.COMM_SUCCESS else None
            if regs["torque"] is None:
                found.append(f"ID {i} does not answer")
            elif regs["wd"] == 0xFF:
                found.append(f"ID {i}: Bus Watchdog tripped (the host was silent longer than "
                             f"watchdog_ms = {self.cfg.watchdog_ms}; it holds and refuses goals)")
            elif regs["hw"]:
                from rampc_cli.dxl.protocol import describe_hw_error

                found.append(f"ID {i}: hardware error {describe_hw_error(regs['hw'])}")
            elif regs["torque"] == 0:
                found.append(f"ID {i}: torque is off (rebooted or power-cycled?)")
        return "; ".join(found) if found else "the servos report no fault: blocked or stalled?"

    def _check_torque(self, ids) -> None:
        """After a servo missed replies: did it come back rebooted (torque off)?"""
        off = []
        for i in ids:
            for _ in range(self.cfg.retries + 1):
                value, comm, _ = self._read_once(i, ADDR_TORQUE, 1)
                if comm == self.sdk.COMM_SUCCESS:
                    break
            if comm == self.sdk.COMM_SUCCESS and value == 0:
                off.append(i)
        if off:
            self._fail(f"servo(s) {self._ids_text(off)} answer again but with torque off: they "
                       "lost power or rebooted")

    def _ik_events(self, step, T, u, events) -> None:
        from rampc_cli.plants.pincherx.kinematics import ik_events

        new, self._ik_state = ik_events(step, T, u, self.t, self._ik_state)
        events += new

    @staticmethod
    def _sleep_until(deadline: float) -> None:
        while True:
            rem = deadline - time.perf_counter()
            if rem <= 0:
                return
            time.sleep(rem - 0.001 if rem > 0.002 else 0)

    def timing_report(self) -> dict:
        lat = sorted(self.latencies)
        if not lat:
            return {"cycles": 0}
        p95 = lat[min(len(lat) - 1, int(math.ceil(0.95 * len(lat))) - 1)]
        return {"cycles": len(lat), "latency_median_ms": 1e3 * statistics.median(lat),
                "latency_p95_ms": 1e3 * p95, "latency_max_ms": 1e3 * lat[-1],
                "deadline_misses": self.misses, "retries": self.retry_count}

    def close(self) -> None:
        """Leave the arm safe (``on_exit``) and release the port. Idempotent, re-entry safe."""
        if not self._close_lock.acquire(blocking=False):
            return
        try:
            if self._closed:
                return
            self._closed = True
            if self.port is not None and self._touched and not self._safe_done:
                self._safe_done = True
                if self.cfg.on_exit == "rest":
                    self.report["exit"] = self._go_to_rest()
                else:
                    self.report["exit"] = self._make_safe(self.cfg.on_exit)
                print(f"rampc: arm: {self.report['exit']}", file=sys.stderr)
            self.report.update(self.timing_report())
            if self.port is not None:
                try:
                    self.port.is_using = False
                    self.port.closePort()
                except Exception:  # noqa: BLE001 - closing a dead port must not mask the cause
                    pass
            try:
                atexit.unregister(self.close)
            except Exception:  # noqa: BLE001
                pass
            for sig, handler in self._restore_signals.items():
                try:
                    signal.signal(sig, handler)
                except (ValueError, TypeError):
                    pass
            self._restore_signals = {}
        finally:
            self._close_lock.release()
