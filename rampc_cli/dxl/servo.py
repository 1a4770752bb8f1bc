"""A position-controlled DYNAMIXEL XL430-W250 servo, as simulated and as emulated.

One model serves the arm's simulation backend and the servo-bus emulator, so a rehearsal
against the emulator sees the same dynamics as a simulated run.

Model (per joint, angles in rad, 0 rad = 2048 ticks):

1. **Profile generator** (the firmware's velocity-based trapezoidal profile): the profile
   position ``q_p`` moves toward the goal with ``|q̇_p| ≤ v_max`` and ``|q̈_p| ≤ a_max``,
   braking so it stops at the goal (time-optimal bang–coast–bang).
2. **Tracking lag**: the horn follows the profile through a first-order lag with time
   constant ``tau`` (the position PID's closed loop, approximately).
3. **Vibration** (optional): a damped-free sinusoid of amplitude ``vibration`` (rad) and
   frequency ``vibration_hz`` added to the horn angle, decaying with ``vibration_decay`` (s).
4. **Encoder**: present position quantised to 4096 ticks per turn.

Units of the control table (Profile Velocity 0.229 rev/min, Profile Acceleration
214.577 rev/min² per unit; 0 means "no limit"): :mod:`rampc_cli.dxl.xl430`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from rampc_cli.dxl.xl430 import (  # noqa: F401 - the units, re-exported for the backends
    A_NO_LIMIT,
    ACC_UNIT,
    CENTER_TICK,
    RAD_PER_TICK,
    TICKS_PER_REV,
    V_NO_LIMIT,
    VEL_UNIT,
    rad_to_ticks,
    ticks_to_rad,
)


@dataclass
class ServoModel:
    q: float = 0.0  # horn angle without vibration, rad
    v_max: float = V_NO_LIMIT  # rad/s
    a_max: float = A_NO_LIMIT  # rad/s²
    tau: float = 0.02  # s, tracking lag
    vibration: float = 0.0  # rad
    vibration_hz: float = 8.0
    vibration_decay: float = 1.5  # s
    goal: float = field(default=None)  # rad
    q_profile: float = field(default=None)
    v_profile: float = 0.0
    t: float = 0.0

    def __post_init__(self):
        self.goal = self.q if self.goal is None else self.goal
        self.q_profile = self.q if self.q_profile is None else self.q_profile

    def set_profile(self, velocity_units: int, acceleration_units: int) -> None:
        """Apply control-table Profile Velocity / Acceleration (0 = no limit)."""
        self.v_max = velocity_units * VEL_UNIT if velocity_units > 0 else V_NO_LIMIT
        self.a_max = acceleration_units * ACC_UNIT if acceleration_units > 0 else A_NO_LIMIT

    def set_goal(self, q_goal: float) -> None:
        self.goal = float(q_goal)

    def advance(self, dt: float, substep: float = 1e-3) -> None:
        """Integrate the profile and the lag over ``dt`` seconds."""
        n = max(1, int(math.ceil(dt / substep)))
        h = dt / n
        for _ in range(n):
            err = self.goal - self.q_profile
            v = self.v_profile
            # speed that still lets us stop at the goal: v² ≤ 2 a |err|
            v_stop = math.sqrt(2.0 * self.a_max * abs(err))
            v_target = math.copysign(min(self.v_max, v_stop), err)
            dv = max(-self.a_max * h, min(self.a_max * h, v_target - v))
            v += dv
            step = v * h
            if abs(step) >= abs(err) and (err == 0 or step * err > 0):
                self.q_profile, v = self.goal, 0.0
            else:
                self.q_profile += step
            self.v_profile = v
            self.q += (self.q_profile - self.q) * (1.0 - math.exp(-h / self.tau))
            self.t += h

    def angle(self) -> float:
        """The horn angle including vibration, rad."""
        if self.vibration == 0.0:
            return self.q
        env = math.exp(-self.t / self.vibration_decay)
        return self.q + self.vibration * env * math.sin(2 * math.pi * self.vibration_hz * self.t)

    def rate(self) -> float:
        """The horn's true angular velocity, rad/s: the lag ``(q_profile − q)/τ`` plus the
        derivative of the vibration term of :meth:`angle`."""
        v = (self.q_profile - self.q) / self.tau
        if self.vibration == 0.0:
            return v
        env = self.vibration * math.exp(-self.t / self.vibration_decay)
        w = 2 * math.pi * self.vibration_hz
        return v + env * (w * math.cos(w * self.t) - math.sin(w * self.t) / self.vibration_decay)

    def present_ticks(self) -> int:
        return rad_to_ticks(self.angle())

    def present_velocity(self) -> float:
        return self.v_profile
