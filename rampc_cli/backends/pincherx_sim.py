"""Backend ``pincherx_sim``: the PincherX-100 simulated at servo level (no hardware).

Needs the ``pincherx`` plant (task space: ``x`` = gripper − target in mm, ``u`` = gripper
velocity in mm/s). Each joint is a :class:`rampc_cli.dxl.servo.ServoModel` (the model the
servo-bus emulator answers with): velocity-based trapezoidal profile (Profile Velocity /
Acceleration in control-table units), a first-order tracking lag, an optional decaying
vibration of the horn, a 4096-tick encoder. Each cycle, as the hardware backend does:

1. the commanded ``u`` (saturated to ``U``, reported) held for ``T = until − t`` becomes
   joint goals through :func:`rampc_cli.plants.pincherx.joint_goal` from the *measured*
   joints — least joint motion, joint limits and the largest-step bound enforced, the
   null-space pull toward the target posture ``q*``;
2. the goals are quantised to ticks (``quantize_goals``: Goal Position is an integer
   register) and written; the servos run over the interval;
3. the measurement is the FK of the encoder readings: ``y = FK(q_enc) − p_ref`` (what
   the controller sees). With ``vibration`` the readings carry the horns' oscillation,
   which ``σ_k`` then has to absorb (Yang 2021 §5.3: "a big disturbance … caused by the
   vibration from the servo motors").

Truth in ``info``: ``x = FK(q_true) − p_ref`` (true horn angles, vibration included);
``delta`` the mismatch of the task-space model over the interval just run,
``(x_{k+1} − x_k − T u_k)/T`` — what ``σ_{k+1}`` estimates — logged as ``/truth/delta`` at
``t_{k+1}`` (zero at ``t = 0``); ``segment``: the true gripper path at ``dense_points``
times of the interval, ``segment_xdot`` its true velocity ``J(q) q̇`` there (the monitors'
``f + Δ`` of the plant actually simulated, :mod:`rampc_cli.guarantees.monitors`). ``info["topics"]`` (the arm at the sample time) feeds
``/arm/links`` {strip3d: the chain base → gripper, 6 points, true angles},
``/arm/frames`` {the URDF link frames of ``PincherArm.frames``, true angles},
``/arm/gripper`` {path3d: measured gripper position}, ``/arm/position`` {p: measured, mm},
``/arm/joints`` {q: encoder angles, q_true, q_target}, ``/arm/target`` {points3d} (at
``t = 0``); ``info["interval_topics"]`` (the command of the interval) ``/arm/command``
{q_goal: the goal written (rad), qdot: its joint velocity (rad/s)} and ``/arm/ik``
{residual mm, sigma_min mm/rad, damping mm/rad, singular, limited}.

**Stop rule** (§5.3): after each cycle, when every encoder angle is within
``plant.stop_tolerance`` (0.0012 rad) of ``q*``, ``info["done"]`` is set and the runner
ends the run early (status ``completed``, with an event). 1 tick = 0.00153 rad, so this
means every joint reads the tick nearest to ``q*`` (or a neighbour that happens to lie
within the tolerance).

A scenario ``disturbance`` other than ``none`` is refused: this backend's disturbance is
the servos' own (``vibration``).
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, NonNegativeFloat, NonNegativeInt, PositiveFloat, PositiveInt

from rampc_cli.backends.delay import COMPUTE_DELAY_FIELD, ComputeDelay
from rampc_cli.backends.disturbances import Zero
from rampc_cli.config.base import Strict
from rampc_cli.dxl.servo import ServoModel, rad_to_ticks, ticks_to_rad
from rampc_cli.plants.base import saturate
from rampc_cli.plants.pincherx.kinematics import ik_events


class PincherxSimConfig(Strict):
    """PincherX-100 at servo level: 4 simulated XL430 servos, IK from the task-space command, FK of the encoders."""

    type: Literal["pincherx_sim"] = "pincherx_sim"
    knows: ClassVar[str] = "truth"  # rampc_cli.guarantees.monitors: the monitors see the truth
    # what differs from the controller's model (rampc_cli.guarantees.mismatch samples it)
    model_mismatch: ClassVar[str] = ("four simulated XL430 servos (profile, lag, vibration, 4096-tick "
                                     "encoders, IK) under the task-space integrator model")
    mismatch_samplable: ClassVar[bool] = True  # simulated: the check may run it open loop
    profile_velocity: NonNegativeInt = Field(
        default=60, le=32767, description="Profile Velocity, unit 0.229 rev/min (60 ≈ 1.44 rad/s); 0 = no limit (6.28 rad/s)")
    profile_acceleration: NonNegativeInt = Field(
        default=20, le=32767, description="Profile Acceleration, unit 214.577 rev/min² (20 ≈ 7.5 rad/s²); 0 = no limit")
    lag: PositiveFloat = Field(default=0.02, description="tracking-lag time constant of the position loop, s")
    vibration: list[NonNegativeFloat] = Field(
        default=[0.0, 0.0, 0.0, 0.0], min_length=4, max_length=4,
        description="horn vibration amplitude per joint at t = 0, rad (0 = off)")
    vibration_hz: list[PositiveFloat] = Field(
        default=[7.3, 9.1, 6.7, 11.3], min_length=4, max_length=4,
        description="vibration frequency per joint, Hz (avoid multiples of 1/T: the samples would miss it)")
    vibration_decay: PositiveFloat = Field(default=1.5, description="vibration decay time constant, s")
    quantize_goals: bool = Field(default=True, description="write goals as integer ticks, as the bus does")
    dense_points: PositiveInt = Field(default=11, ge=2, description="samples of the true path logged per cycle")
    compute_delay: ComputeDelay = COMPUTE_DELAY_FIELD

    def build(self, plant, disturbance, x0):
        return self.compute_delay.wrap(PincherxSimBackend(self, plant, disturbance, x0), plant)


class PincherxSimBackend:
    """The PincherX-100 at servo level (a Backend, rampc_cli.interfaces): IK in, FK of the encoders out."""

    delta_is_interval_mismatch = True  # ``delta`` is the model's mismatch over the interval

    def __init__(self, cfg: PincherxSimConfig, plant, disturbance, x0):
        if getattr(plant, "arm", None) is None:
            raise ValueError(f"backend pincherx_sim needs the pincherx plant (got '{plant.name}')")
        if not isinstance(disturbance, Zero):
            raise ValueError("backend pincherx_sim models its own disturbance (servo vibration: "
                             "backend.vibration); set `disturbance: {type: none}`")
        self.cfg, self.plant, self.arm = cfg, plant, plant.arm
        self.target = np.asarray(plant.target, float)
        self.q0 = np.asarray(plant.q0, float)
        self.q_star = np.asarray(plant.q_target, float)
        self.servos: list[ServoModel] = []
        self.t = 0.0

    # -- helpers ----------------------------------------------------------------------
    def _q_true(self) -> np.ndarray:
        return np.array([s.angle() for s in self.servos])

    def _q_meas(self) -> np.ndarray:
        return np.array([ticks_to_rad(s.present_ticks()) for s in self.servos])

    def _xdot(self) -> np.ndarray:
        """The gripper's true velocity ``J(q) q̇``, mm/s (true angles and rates)."""
        qt = self._q_true()
        return self.arm.jacobian(qt) @ np.array([s.rate() for s in self.servos])

    def _snapshot(self, first: bool = False) -> tuple[np.ndarray, np.ndarray, dict]:
        qt, qm = self._q_true(), self._q_meas()
        p_meas = self.arm.fk(qm)
        x = self.plant.measure(qt)
        topics = {
            "/arm/links": {"strip3d": self.arm.points(qt)},
            "/arm/frames": self.arm.frames(qt),
            "/arm/gripper": {"path3d": p_meas},
            "/arm/position": {"p": p_meas},
            "/arm/joints": {"q": qm, "q_true": qt, "q_target": self.q_star},
        }
        if first:
            topics["/arm/target"] = {"points3d": self.target[None, :]}
        self.q_meas = qm
        return p_meas - self.target, x, topics

    # -- backend interface --------------------------------------------------------------
    def reset(self, seed: int | None = None):
        """Servos at ``q0``, at rest, at ``t = 0`` (no random source: the vibration is a
        deterministic decaying sinusoid, so the seed has nothing to reseed)."""
        c = self.cfg
        self.servos = []
        for i, q in enumerate(self.q0):
            s = ServoModel(q=float(q), tau=c.lag, vibration=c.vibration[i],
                           vibration_hz=c.vibration_hz[i], vibration_decay=c.vibration_decay)
            s.set_profile(c.profile_velocity, c.profile_acceleration)
            s.set_goal(float(q))
            self.servos.append(s)
        self.t = 0.0
        self._ik_state = None
        y, x, topics = self._snapshot(first=True)
        self.x = x
        return y, {"x": x.copy(), "delta": np.zeros(3), "topics": topics}

    def advance(self, u, until: float):
        u, events = saturate(self.plant.U, u, self.t)
        T = float(until) - self.t
        if T <= 0:
            raise RuntimeError(f"advance to {until} s is not after t = {self.t} s")
        p = self.plant
        q_before = self.q_meas.copy()
        step = p.command(self.q_meas, u, T)
        goal = step.q_goal
        if self.cfg.quantize_goals:
            goal = np.array([ticks_to_rad(rad_to_ticks(g)) for g in goal])
            goal = np.clip(goal, self.arm.q_lower, self.arm.q_upper)  # a tick past a limit: back
        ik_ev, self._ik_state = ik_events(step, T, u, self.t, self._ik_state)
        events += ik_ev
        for s, g in zip(self.servos, goal):
            s.set_goal(float(g))
        k = self.cfg.dense_points
        ts = np.linspace(self.t, float(until), k)
        xs, xdot = np.empty((k, 3)), np.empty((k, 3))
        xs[0] = self.x
        xdot[0] = self._xdot()
        for j in range(1, k):
            h = ts[j] - ts[j - 1]
            for s in self.servos:
                s.advance(h)
            xs[j] = self.arm.fk(self._q_true()) - self.target
            xdot[j] = self._xdot()
        x_prev = self.x
        self.t = float(until)
        y, x, topics = self._snapshot()
        self.x = x
        delta = (x - x_prev - T * u) / T
        qt = self._q_true()
        bad = self.arm.limit_problems(qt)
        if bad:
            events.append(("error", f"t={self.t:.3f}s: joint limit violated: " + "; ".join(bad)))
        info = {"x": x.copy(), "delta": delta, "u_applied": u, "segment": (ts, xs),
                "segment_xdot": xdot, "events": events,
                "topics": topics,
                "interval_topics": {"/arm/command": {"q_goal": goal, "qdot": (goal - q_before) / T},
                                    "/arm/ik": step.report()}}
        reason = p.stop_reason(self.q_meas)
        if reason:
            info["done"], info["done_reason"] = True, reason
        return y, info

    def close(self) -> None:
        pass
