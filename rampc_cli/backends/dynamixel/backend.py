"""Backend ``dynamixel``: the real PincherX-100 over DYNAMIXEL servos (Protocol 2.0, U2D2):
reset, the cycle, close. It owns its :class:`~rampc_cli.backends.dynamixel.bus.Bus` (the
SDK I/O) and its :class:`~rampc_cli.backends.dynamixel.safe_stop.SafeStop` (every exit), and
checks with :mod:`~rampc_cli.backends.dynamixel.safety`.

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
:class:`HardwareError` is raised. The safe stop then asks every servo for Torque Enable and
Hardware Error Status (a read no other read resembles; a late reply is awaited once for
0.6 s), so the exit report says per servo "torque off", "holding" or "no reply: torque
state unknown" — never a guess. Every exit path makes the arm safe: the runner calls
``close()`` after a normal end (``on_exit``) or SIGINT/SIGTERM (which it turns into a
stop after the current cycle), and ``abort()`` after any failure (``on_fault``: the arm is
never moved after a failure); ``close`` is also registered with ``atexit``, and SIGHUP
(terminal closed) is routed to the runner's SIGTERM handler. Both return the exit report
(:mod:`~rampc_cli.backends.dynamixel.safe_stop`): the runner logs it on
``/hardware/safe_stop`` and ``/hardware/fault``, stores it as ``hardware`` in the manifest,
and ends the run ``aborted_safe`` (a fault, every servo confirmed safe) or ``failed`` (a
fault and a servo unconfirmed, or any other error) — a run whose move back to rest fails,
or whose final torque check is not confirmed by every servo, is never ``completed``.

A SIGKILL runs no code: set ``watchdog_ms`` to arm each servo's Bus Watchdog (control
table 98, unit 20 ms), and the servos stop and hold on their own when no packet arrives
within that time (it must exceed the control period, since the bus is quiet between the
write and the read of a cycle). An armed run without it is refused unless ``rampc run
--no-watchdog`` says so (``hardware.no_watchdog`` in the manifest).

``torque_off`` on a real PincherX lets the arm drop (the shoulder and elbow carry its
weight): ``on_exit: rest`` first takes it back to the sleep pose (the checked, streamed
path of the start move; Ctrl-C during it turns torque off at once), ``hold`` keeps it
where it is. ``close`` prints the outcome (``rampc: arm: …``) on stderr.

The truth ``x`` in ``info`` is the measurement itself (there is no other), ``Δ`` is the
model mismatch over the interval, ``(y_{k+1} − y_k − T u_k)/T``, as ``pincherx_sim``
reports it. ``info["topics"]``: ``/arm/links``, ``/arm/frames``, ``/arm/gripper``, ``/arm/position``,
``/arm/joints`` (``q`` measured; ``q_true`` is the same, there is no other), ``/arm/target``
(first sample); ``info["interval_topics"]``: ``/arm/command`` {q_goal, qdot}, ``/arm/ik``
and ``/hardware/timing`` {latency, read, compute, write, wake, deadline_miss} (s).
A ``disturbance`` other than ``none`` is refused (the real world supplies it).
"""

from __future__ import annotations

import atexit
import math
import statistics
import sys
import threading
import time

import numpy as np

from rampc_cli.backends.dynamixel.arming import (
    ARMED_ENV,
    HardwareError,
    NotArmedError,
    armed,
    load_sdk,
    no_watchdog,
)
from rampc_cli.backends.dynamixel.bus import Bus, ids_text
from rampc_cli.backends.dynamixel.safe_stop import SafeStop
from rampc_cli.backends.dynamixel.safety import (
    TrackingCheck,
    check_pose,
    check_servos,
    joint_limits,
    safe_goal,
)
from rampc_cli.dxl import xl430 as xl


class DynamixelBackend:
    """The real arm (see the module docstring); ``close()`` returns the exit report.

    It owns ``bus`` (a :class:`Bus`, once ``reset`` opened the port) and ``safe_stop`` (its
    :class:`SafeStop`); everything else is the state of the run: the joint limits
    (``lower``, ``upper``, the servos' ``tick_limits``), the last measurement (``ticks``,
    ``q``, ``p``, ``y`` at ``t``, cycle ``k``) and the cycle timing."""

    def __init__(self, cfg, plant, disturbance, x0):  # cfg: config.DynamixelConfig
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
        self.lower, self.upper = joint_limits(plant, cfg)
        self.arm = None  # the plant's arm with the hardware limits, made in reset
        self.bus: Bus | None = None  # opened in reset
        self.safe_stop = SafeStop(cfg, cfg.ids, last_ticks=lambda: self.ticks)
        self.tracking = TrackingCheck(cfg)
        self.tick_limits: dict[int, tuple[int, int]] = {}
        self._closed = False
        self._close_lock = threading.Lock()
        self._pending_events: list[tuple[str, str]] = []
        self._idle = None  # called once per cycle between the goal write and the deadline
        self._ik_state = None
        self.t = 0.0
        self.k = 0
        self.q = None  # measured arm joints, rad
        self.q_hold: dict[int, int] = {}  # ID -> ticks to hold (gripper)
        self.ticks: dict[int, int] = {}
        self.p = self.y = None
        self.latencies: list[float] = []
        self.misses = 0

    @property
    def report(self) -> dict:
        """The exit report (:mod:`~rampc_cli.backends.dynamixel.safe_stop`)."""
        return self.safe_stop.report

    @property
    def fault(self) -> str | None:
        """The hardware fault that stopped the run (or its exit), or None."""
        return self.safe_stop.fault

    def _fail(self, reason: str):
        """A hardware fault: the safe stop as ``on_fault`` says (once), then HardwareError."""
        self.safe_stop.fail(reason)

    def _warn(self, message: str) -> None:
        """A recovered fault of the bus, as a warning of the next cycle."""
        self._pending_events.append(("warning", f"t={self.t:.3f}s: {message}"))

    def set_idle(self, work) -> None:
        """``work()`` is called once per ``advance`` after the goals are written, while the
        cycle waits for its deadline (the runner logs the update just applied): time it
        takes past the deadline shows as a late wake-up, a deadline miss."""
        self._idle = work

    def reset(self, seed: int | None = None):
        import dataclasses

        sdk = load_sdk()
        cfg = self.cfg
        if armed() and cfg.watchdog_ms is None:
            if not no_watchdog():
                raise HardwareError(
                    "refusing an armed run with the Bus Watchdog off (backend.watchdog_ms is not set): "
                    "if rampc is killed, nothing would stop the arm. Set backend.watchdog_ms "
                    "(e.g. 1000, more than the control period), or accept the risk with "
                    "`rampc run --armed --no-watchdog` (recorded in the manifest)")
            self.report["no_watchdog"] = True
        self.bus = bus = Bus.open(sdk, cfg.port, cfg.baud_rate, self.all_ids, cfg.retries,
                                  on_fault=self._fail, warn=self._warn)
        self.safe_stop.attach(bus)
        self.tick_limits, events = check_servos(bus, cfg)
        self._pending_events += events
        for k, i in enumerate(self.arm_ids):  # the servos' own limits tighten the joint limits
            lo, hi = self.tick_limits[i]
            self.lower[k] = max(self.lower[k], xl.ticks_to_rad(lo))
            self.upper[k] = min(self.upper[k], xl.ticks_to_rad(hi))
        self.arm = dataclasses.replace(self.plant.arm, q_lower=self.lower.copy(), q_upper=self.upper.copy())
        ticks = self._read_positions()
        self._update_measurement(ticks)
        self._check_pose(self.q, "starts")
        if not armed():
            raise NotArmedError(
                f"refusing to move the arm without --armed: servos {ids_text(self.all_ids)} "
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
        self._t_read_start, self._t_read_end = bus.last_read  # the read y comes from
        info = {"x": self.y.copy(), "delta": np.zeros(self.n), "topics": self._topics(first=True)}
        return self.y.copy(), info

    def _update_measurement(self, ticks: dict[int, int]) -> None:
        self.ticks = dict(ticks)
        self.q = np.array([xl.ticks_to_rad(ticks[i]) for i in self.arm_ids])
        self.p = self.plant.arm.fk(self.q)
        self.y = self.p - self.target

    def _check_pose(self, q, what: str) -> None:
        check_pose(q, what, self.lower, self.upper, self.plant.arm.fk, self.workspace)

    def _read_positions(self) -> dict[int, int]:
        return self.bus.read_positions(recheck_torque=self.safe_stop.touched)

    def _topics(self, first: bool = False) -> dict:
        q = self.q.copy()
        topics = {
            "/arm/links": {"strip3d": self.plant.arm.points(q)},
            "/arm/frames": self.plant.arm.frames(q),
            "/arm/gripper": {"path3d": self.p.copy()},
            "/arm/position": {"p": self.p.copy()},
            "/arm/joints": {"q": q, "q_true": q, "q_target": self.q_star},
        }
        if first:
            topics["/arm/target"] = {"points3d": self.target[None, :]}
        return topics

    def _start_motion(self, ticks) -> None:
        cfg = self.cfg
        bus = self.bus
        self.safe_stop.touched = True  # from the first write on, every exit path makes the arm safe
        atexit.register(self.close)
        self.safe_stop.route_signals()
        try:
            for i in self.all_ids:
                if cfg.watchdog_ms:
                    bus.write(i, xl.WATCHDOG.addr, 1, 0)  # clear a previous Bus Watchdog Error
                bus.write(i, xl.PROFILE_ACC.addr, 4, cfg.profile_acceleration)
                bus.write(i, xl.PROFILE_VEL.addr, 4, cfg.profile_velocity)
                bus.write(i, xl.GOAL_POS.addr, 4, ticks[i])  # no jump when torque comes on
            for i in self.all_ids:
                bus.write(i, xl.TORQUE.addr, 1, 1)
            if cfg.watchdog_ms:
                for i in self.all_ids:
                    bus.write(i, xl.WATCHDOG.addr, 1, cfg.watchdog_ms // xl.WATCHDOG_UNIT_MS)
        except HardwareError as exc:
            self._fail(f"start-up failed: {exc}")
        self.q_hold = {i: ticks[i] for i in self.all_ids[4:]}
        self._pending_events.append(
            ("info", f"torque on: IDs {ids_text(self.all_ids)} on {cfg.port}; profile velocity "
                     f"{cfg.profile_velocity}, acceleration {cfg.profile_acceleration}; joint limits "
                     f"{np.round(self.lower, 3).tolist()}..{np.round(self.upper, 3).tolist()} rad; "
                     f"largest step {self.max_step:g} rad; bus watchdog {cfg.watchdog_ms or 'off'} ms"))

    def _goal_ticks(self, q) -> dict[int, int]:
        goals = {i: xl.rad_to_ticks(q[k]) for k, i in enumerate(self.arm_ids)}
        goals.update(self.q_hold)
        for i, tk in goals.items():  # final guard: the servo's own EEPROM limits
            lo, hi = self.tick_limits[i]
            goals[i] = min(max(tk, lo), hi)
        return goals

    def _move_to_start(self) -> None:
        try:
            n, dist, took = self._stream_to(self.q_start, "the start pose plant.q0")
        except HardwareError as exc:
            self._fail(str(exc))  # (once: a fault inside the move already stopped the arm)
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
            self.bus.write_goals(self._goal_ticks(q_goal))
            self._sleep_until(t_begin + j * dt)
            self._update_measurement(self._read_positions())
            lag = float(np.max(np.abs(q_goal - self.q)))
            if lag > max(self.max_step, 0.1) + 0.1:
                raise HardwareError(f"moving to {what}: a joint lags {lag:.3f} rad behind its goal "
                                    f"(blocked or not following) at {np.round(self.q, 3).tolist()} rad")
        t_end = time.perf_counter() + settle_timeout
        tol = 2.5 * xl.RAD_PER_TICK
        while float(np.max(np.abs(self.q - q_to))) > tol:
            if time.perf_counter() > t_end:
                raise HardwareError(f"the arm did not settle at {what} within {settle_timeout:g} s: "
                                    f"{np.round(self.q, 4).tolist()} rad, target {np.round(q_to, 4).tolist()}")
            time.sleep(dt)
            self._update_measurement(self._read_positions())
        return n, dist, time.perf_counter() - t_begin

    def advance(self, u, until: float):
        from rampc_cli.plants.pincherx.kinematics import joint_goal

        t_enter = time.perf_counter()
        cfg, plant = self.cfg, self.plant
        events, self._pending_events = self._pending_events, []
        u_req = np.asarray(u, float).reshape(-1)
        u = u_req
        if not np.all(np.isfinite(u_req)):
            self._fail(f"t={self.t:.3f}s: the controller gave a non-finite input u = {u_req.tolist()}")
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
        q_written = np.array([xl.ticks_to_rad(goals[i]) for i in self.arm_ids])
        t_w0 = time.perf_counter()
        self.bus.write_goals(goals)
        t_w1 = time.perf_counter()
        latency = t_w1 - self._t_read_start
        compute = t_enter - self._t_read_end
        read_prev = self._t_read_end - self._t_read_start
        # --- wait for the deadline on the run's wall clock, then ONE sync read
        deadline = self._t0 + float(until)
        late_enter = t_w1 - deadline
        if self._idle is not None:  # the runner logs the update just applied while the arm moves
            self._idle()
        self._sleep_until(deadline)
        t_r0 = time.perf_counter()
        ticks = self._read_positions()
        t_r1 = time.perf_counter()
        wake = t_r0 - deadline
        y_prev = self.y.copy()
        self._update_measurement(ticks)
        bad = self.tracking.problems(q_before, q_written, self.q, T)
        if bad:
            self._fail(f"t={self.t:.3f}s: the arm does not follow its goals ({'; '.join(bad)}): "
                       + self.bus.diagnose(self.arm_ids, cfg.watchdog_ms))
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
                "deadline_misses": self.misses, "retries": self.bus.retry_count if self.bus else 0}

    def _move_to_rest(self, abort) -> float:
        """The checked, streamed move to the sleep pose (``on_exit: rest``); its seconds."""
        from rampc_cli.plants.pincherx.kinematics import SLEEP_POSE

        return self._stream_to(SLEEP_POSE, "the sleep pose", abort=abort)[2]

    def abort(self) -> dict:
        """The run failed (any reason): make the arm safe as ``on_fault`` says — it is never
        moved after a failure — and close. Returns :attr:`report`."""
        self.safe_stop.aborting = True
        return self.close()

    def close(self) -> dict:
        """Leave the arm safe (``on_exit``; ``on_fault`` after a failure) and release the
        port. Idempotent, re-entry safe. Returns :attr:`report` (see
        :mod:`~rampc_cli.backends.dynamixel.safe_stop`)."""
        if not self._close_lock.acquire(blocking=False):
            return self.report
        try:
            if self._closed:
                return self.report
            self._closed = True
            self.safe_stop.at_exit(self._move_to_rest)
            self.report["fault"] = self.fault
            if self.safe_stop.touched:  # once, whatever ended the run (quiet or not: it is about the arm)
                print(f"rampc: arm: {self.report['exit']}", file=sys.stderr)
            self.report.update(self.timing_report())
            if self.bus is not None:
                self.bus.close()
            try:
                atexit.unregister(self.close)
            except Exception:  # noqa: BLE001
                pass
            self.safe_stop.restore_signals()
        finally:
            self._close_lock.release()
        return self.report
