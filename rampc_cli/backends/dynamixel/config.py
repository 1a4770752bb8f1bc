"""The ``dynamixel`` backend's scenario block (``backend: {type: dynamixel, …}``)."""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field, NonNegativeInt, PositiveFloat, field_validator, model_validator

from rampc_cli.config.base import Strict
from rampc_cli.dxl import pincherx as px


class DynamixelConfig(Strict):
    """Real PincherX-100 over DYNAMIXEL SDK (Protocol 2.0); moves only with `rampc run --armed`."""

    type: Literal["dynamixel"] = "dynamixel"
    # a run moves a real robot: `rampc run` refuses it without --armed before touching the bus
    moves_hardware: ClassVar[bool] = True
    knows: ClassVar[str] = "measurement"  # rampc_cli.guarantees.monitors: y only, never Δ
    model_mismatch: ClassVar[str] = "the real PincherX-100 under the task-space integrator model"
    port: str = Field(default="/dev/ttyUSB0",
                      description="serial port of the U2D2 (Linux /dev/ttyUSB0; an emulator prints its /dev/pts/N)")
    baud_rate: Literal[57600, 115200, 1000000, 2000000, 3000000, 4000000] = Field(
        default=1000000, description="bus baud rate in bit/s (PincherX-100: 1 000 000)")
    ids: list[int] = Field(default=list(px.IDS), min_length=4, max_length=5,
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
        description="arm each servo's Bus Watchdog (98) with this timeout, ms (multiple of 20, > the control period): the servos stop by themselves if the host dies; an armed run without it needs `rampc run --no-watchdog`")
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
            self.reverse = list(px.REVERSE[:len(self.ids)])
        if len(self.reverse) != len(self.ids):
            problems.append(f"[reverse] needs one entry per ID ({len(self.ids)})")
        if self.joint_lower is not None and self.joint_upper is not None and any(
                lo >= hi for lo, hi in zip(self.joint_lower, self.joint_upper)):
            problems.append("[joint_lower] every lower limit must be below its upper limit")
        if problems:
            raise ValueError("\n".join(problems))
        return self

    def measurement_radius(self, plant) -> float:
        """ω̄ with ``‖y − FK(q) + p_ref‖₂ ≤ ω̄`` for the encoder rounding (``|q_enc − q| ≤``
        half a tick per joint): turning joint i by e moves the gripper by a chord
        ``≤ R_i |e|``, ``R_i`` the largest distance from its axis to the gripper (waist and
        shoulder: ``reach()``; elbow: forearm + wrist-to-gripper; wrist: wrist-to-gripper),
        so by the triangle inequality ``ω̄ = (tick/2) Σ_i R_i`` (analytic, in mm). The
        kinematic model itself is taken as exact (a link-length error is not in it)."""
        from rampc_cli.dxl.xl430 import RAD_PER_TICK

        arm = plant.arm
        R = (arm.reach(), arm.reach(), arm.l_fore + arm.l_ee, arm.l_ee)
        return 0.5 * RAD_PER_TICK * float(sum(R))

    def build(self, plant, disturbance, x0):
        from rampc_cli.backends.dynamixel.backend import DynamixelBackend

        return DynamixelBackend(self, plant, disturbance, x0)
