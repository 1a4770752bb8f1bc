"""Plant ``pincherx``: the PincherX-100 arm (Interbotix) in task space (docs/algorithms.md §5, Yang 2021 §5.3).

Four revolute joints driven by DYNAMIXEL XL430-W250 servos (IDs 1–4: waist, shoulder,
elbow, wrist angle; ID 5, the gripper, does not move the gripper point). The controller
works in task space on the gripper position ``p`` (mm, in the arm's ``base_link`` frame:
x forward at waist = 0, z up, origin on the table under the waist axis).

**State and model** (what EAMPC sees). The state is the gripper position *relative to the
reference* ``x = p − p_ref`` (EAMPC regulates to the origin), the input the gripper velocity
``u = ṗ`` (mm/s)::

    ẋ = f(x) + B u,   f ≡ 0,   B = I₃        so, sampled every T:  x_{k+1} = x_k + T u_k + T σ_k

with ``σ_k`` the estimate of everything the model leaves out (servo lag and profile,
vibration, encoder quantisation, the linearisation of the velocity IK). The workspace box
of docs/algorithms.md §5 (``x1, x2 ∈ (−300, 300)``, ``x3 ∈ (54.45, 389.45)`` mm) becomes, in these
coordinates, ``X = [x_min, x_max] = workspace − p_ref`` (not symmetric); the plant config
exposes ``x0 = FK(q0) − p_ref``, ``x_min`` and ``x_max`` as derived fields.

=====  ==========================================  =======  ===========================
name   meaning                                     unit     bound (X / U)
=====  ==========================================  =======  ===========================
e_x    gripper x − target x (forward)               mm       workspace − target
e_y    gripper y − target y (left)                  mm       workspace − target
e_z    gripper z − target z (up)                    mm       workspace − target
v_x    commanded gripper velocity, x                mm/s     |v_i| ≤ u_max_i
v_y    commanded gripper velocity, y                mm/s     |v_i| ≤ u_max_i
v_z    commanded gripper velocity, z                mm/s     |v_i| ≤ u_max_i
=====  ==========================================  =======  ===========================

**Geometry** — from the arm's URDF, Interbotix/interbotix_ros_manipulators,
``interbotix_ros_xsarms/interbotix_xsarm_descriptions/urdf/px100.urdf.xacro`` (commit
11e71cd8feac63a5fbc3651acc6cf9318204dd2b), joint origins (m, all ``rpy = 0``):

=============  ======  ======================  ========================================
joint          axis    origin xyz (parent)      meaning
=============  ======  ======================  ========================================
waist          z       (0, 0, 0.05085)          base_link → shoulder_link
shoulder       y       (0, 0, 0.04225)          → upper_arm_link: shoulder 93.1 mm high
elbow          y       (0.035, 0, 0.1)          upper arm: 100 mm up with a 35 mm offset
wrist_angle    y       (0.1, 0, 0)              forearm 100 mm
ee_arm         fixed   (0.063, 0, 0)            gripper_link → ee_arm_link
gripper_bar    fixed   (0, 0, 0)                ee_arm_link → gripper_bar_link
ee_bar         fixed   (0.023, 0, 0)            → fingers_link
ee_gripper     fixed   (0.027575, 0, 0)         → ee_gripper_link (the gripper point)
=============  ======  ======================  ========================================

(The ``gripper`` joint, origin (0.0055, 0, 0) on ``ee_arm_link``, leads to the gripper's
propeller link, a side branch: it is not on the path to ``ee_gripper_link``.) So: base to
shoulder **93.1 mm** (0.05085 + 0.04225), upper arm **100 mm with a 35 mm** forward
offset, forearm **100 mm**, wrist to gripper point **113.575 mm** (0.063 + 0.023 +
0.027575). Cross-checks: the Modern Robotics description Interbotix ships for the arm
(Interbotix/interbotix_ros_toolboxes,
``interbotix_xs_toolbox/interbotix_xs_modules/interbotix_xs_modules/xs_robot/mr_descriptions.py``,
class ``px100``) has the home pose of ``ee_gripper_link`` at (0.248575, 0, 0.1931) m and the
shoulder, elbow and wrist screw axes through z = 0.0931 m and (x, z) = (0.035, 0.1931),
(0.135, 0.1931) — the same numbers; the older URDF (Interbotix/interbotix_ros_arms,
``interbotix_descriptions/urdf/px100.urdf.xacro``) has the waist at 0.0508 m (93.05 mm)
and the same links. The dissertation's chain (§5.3: base to shoulder 89.45 mm, the
wrist-to-gripper translation printed as a second 100 mm) differs by 3.65 mm in height and
13.575 mm in the last link; this model uses the URDF (the servos' zero, 2048 ticks, is the
URDF's zero pose: upper arm vertical, forearm and gripper horizontal). the workspace box of docs/algorithms.md §5
is the dissertation's (54.45 = 89.45 − 35, 389.45 = 89.45 + 300) and is kept as printed.

Forward kinematics, with ``c2 = cos q2``, ``s23 = sin(q2+q3)``, ``c234 = cos(q2+q3+q4)``::

    r = 35 c2 + 100 s2 + 100 c23 + 113.575 c234          (reach from the waist axis)
    z = 93.1 − 35 s2 + 100 c2 − 100 s23 − 113.575 s234
    p = (r cos q1, r sin q1, z)

(a positive pitch angle turns the arm forward and down: rotation about +y.) Home
``q = 0``: ``p = (248.575, 0, 193.1)``; sleep ``q = (0, −1.88, 1.5, 0.8)`` (Interbotix's
``sleep_positions`` for the px100): ``p ≈ (90.66, 0, 86.79)``.

**Joint limits** (rad). Table 5.3: waist ±180°, shoulder −111..107°, elbow −121..92°,
wrist ±180°, gripper 30–74 mm. The URDF agrees except for the wrist, −100..123°, and the
waist, ±(180° − 0.00057°). The default (``joint_limits: urdf``) is the **URDF's**: those
are also the servos' own Min/Max Position Limit registers that Interbotix writes (px100
``interbotix_xsarm_control/config/px100.yaml``: wrist 910..3447 ticks = −100..123°), so a
goal beyond them would be refused by the firmware anyway. ``table_5_3`` gives the table's.

**Servo speed**: ``omega_max = 6.28 rad/s`` (the dissertation's ω, the XL430's no-load
speed). Interbotix configures ``Velocity_Limit: 131`` (30 rev/min = π rad/s, the URDF's
``velocity``) on its arms; a scenario may lower ``omega_max`` to that.

**Velocity IK** (:func:`joint_goal`, the one path the simulation backend and the hardware
backend use): from the measured joints ``q``, the commanded gripper velocity ``u`` and the
period ``T``, the joint step ``Δq`` solves the bounded damped least-squares problem::

    min ‖J(q) Δq − T u‖² + λ² ‖Δq − d‖²
    s.t. q_lo − q ≤ Δq ≤ q_hi − q,   |Δq_i| ≤ min(omega_max T, max_step)

(the damping term is ``‖W(Δq − d)‖²`` with ``W = λ_0 I + Σ_i λ_i v_i v_iᵀ``: see below).
``d = g N (q* − q)`` is the posture pull toward the target joint angles ``q*`` projected
on the null space ``N = I − J⁺J`` (the arm has one redundant degree of freedom: the
gripper pitch), so with ``λ → 0`` the solution is the least joint motion that realises
``T u`` exactly, ``Δq = J⁺ T u + d`` (the dissertation's "minimum movement of each joint"),
and the arm ends at ``q*`` rather than somewhere on the self-motion curve. The damping is a
floor ``λ_0 = 1e-3`` mm/rad away from singularities; along each right-singular vector
``v_i`` of ``J`` whose singular value ``s_i`` drops below ``s_0`` it grows as
``λ_i = λ_max √(1 − (s_i/s_0)²)`` (damped least squares, Nakamura–Hanafusa, applied to the
near-singular directions only): near a singularity the step stays bounded, the velocity
component the arm cannot produce is not realised (the rest is), and the step reports
``singular``, ``λ = max λ_i`` and its residual. The goal is
``q + Δq``: inside the joint limits and the largest-step bound by construction.

**Targets** are checked when the scenario is validated: the reference must lie inside the
workspace box and be reachable within the joint limits; ``q*`` is the reachable joint
vector nearest to ``q0`` (``min ‖q − q0‖`` s.t. ``FK(q) = p_ref``) — the dissertation's
rule of least joint motion: the closed-form solutions along the self-motion curve (gripper
pitch every 0.25°, both elbow branches, both waist directions; :meth:`PincherArm.ik_solutions`)
give the nearest one, SLSQP refines it. An unreachable target (beyond the reach of
319.5 mm from the shoulder axis, or not reachable within the joint limits) is refused with
the distance to the nearest reachable point. The **stop rule** (§5.3): the run ends when
every measured joint angle is within ``stop_tolerance`` (0.0012 rad) of ``q*`` (checked by
the backend after every cycle).

**For backends** (simulated or real): ``plant.measure(q)`` is the state ``FK(q) − p_ref``;
``plant.command(q, u, T)`` the :class:`IKStep` of :func:`joint_goal` with this plant's
posture target, gain and step bound; ``plant.stop_reason(q)`` the stop rule's message or
None; ``plant.X`` is in task-space (relative) coordinates, ``plant.workspace`` absolute;
module-level :func:`fk` and :func:`ik_step` are the same kinematics for the URDF arm.

The dissertation writes the command as ``u = ∂P/∂θ [±ω …]`` with each servo at ±6.28 rad/s
and picks the angles in ``Θ`` (its own angle convention) minimising the change from the
previous ones; here the velocity is the controller's, and the least-motion choice is the
null-space-resolved least-squares step above, inside the URDF's limits.

Constants (``plant.constants``): ``l_x = 0.01`` 1/s — not a property of ``f ≡ 0`` but a
budget for the unmodelled mismatch that ``σ_k`` estimates; EAMPC reads it when a scenario
gives no ``l_x`` (and then takes ``f_max = l_x max_X ‖x‖``); ``f_max = 2`` mm/s is the
matching mismatch bound a scenario should give (``pincherx_reach.yaml`` gives both).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, PrivateAttr, model_validator

from rampc_cli.config.base import BoxSpec, Vector
from rampc_cli.config.capabilities import Capability as C
from rampc_cli.config.lazy import lazy
from rampc_cli.plants.base import Box, ControlAffinePlant, PlantConfigBase, TheoryConstants
from rampc_cli.plants.pincherx.kinematics import (
    OMEGA_MAX,
    TABLE_5_3_LIMITS,
    URDF_LIMITS,
    WORKSPACE,
    IKStep,
    PincherArm,
    joint_goal,
)

ca = lazy("casadi")


@dataclass
class PincherxPlant(ControlAffinePlant):
    """The task-space plant plus the arm it stands for."""

    arm: PincherArm | None = None
    target: np.ndarray | None = None  # p_ref, mm
    q0: np.ndarray | None = None
    q_target: np.ndarray | None = None  # q*, IK of the target nearest to q0
    stop_tolerance: float = 0.0012
    posture_gain: float = 1.0
    max_step: float | None = None
    workspace: Box | None = None  # absolute, mm

    # The task-space interface a backend (simulated or real) needs, in one place:
    def measure(self, q) -> np.ndarray:
        """The state from joint angles: ``y = FK(q) − p_ref`` (mm)."""
        return self.arm.fk(q) - self.target

    def command(self, q, u, T: float) -> IKStep:
        """Joint goals for the gripper velocity ``u`` over ``T`` from the measured ``q``:
        :func:`joint_goal` with this plant's posture target, gain and step bound."""
        return joint_goal(self.arm, q, u, T, q_posture=self.q_target,
                          posture_gain=self.posture_gain, max_step=self.max_step)

    def stop_reason(self, q) -> str | None:
        """The stop rule (§5.3) on measured joints: a message when every joint is within
        ``stop_tolerance`` of ``q_target``, else None."""
        err = float(np.max(np.abs(np.asarray(q, float) - self.q_target)))
        if err > self.stop_tolerance:
            return None
        return (f"stop rule met (every joint within {self.stop_tolerance:g} rad of its target; "
                f"largest error {err:.5f} rad, gripper {np.linalg.norm(self.measure(q)):.3f} mm "
                "from the target)")


def _zero_drift(x: np.ndarray) -> np.ndarray:
    return np.zeros(3)


class PincherxConfig(PlantConfigBase):
    """PincherX-100 arm in task space: x = gripper − target (mm), u = gripper velocity (Yang 2021 §5.3)."""

    type: Literal["pincherx"] = "pincherx"
    target: Vector = Field(
        default=[35.0, 0.0, 269.45],
        description="reference gripper position p_ref in base_link, mm (docs/algorithms.md §5 prints [35; 269.45]: "
                    "35 mm forward of the waist axis, 269.45 mm high, in the arm's plane y = 0)")
    q0: Vector = Field(description="initial joint angles [waist, shoulder, elbow, wrist_angle], rad (URDF convention)")
    workspace: BoxSpec = Field(
        default_factory=lambda: BoxSpec(lower=WORKSPACE[0], upper=WORKSPACE[1]),
        description="workspace box of the gripper point, absolute mm (docs/algorithms.md §5)")
    u_max: Vector = Field(default=[6.0, 6.0, 6.0], description="gripper velocity bound |u_i| ≤ u_max_i, mm/s")
    joint_limits: Literal["urdf", "table_5_3"] = Field(
        default="urdf", description="urdf: the URDF's (wrist −100..123°); table_5_3: Table 5.3 (wrist ±180°)")
    omega_max: float = Field(default=OMEGA_MAX, gt=0, description="servo speed limit, rad/s (§5.3: 6.28)")
    max_step: float | None = Field(
        default=0.3, gt=0, description="largest joint goal change per cycle, rad (also ≤ omega_max·T)")
    stop_tolerance: float = Field(
        default=0.0012, gt=0, description="stop rule: every joint within this of its target angle, rad (§5.3)")
    posture_gain: float = Field(
        default=1.0, ge=0, le=1, description="share of the null-space posture error toward q* removed per cycle")
    damping_threshold: float = Field(default=10.0, gt=0, description="s_0: damp the IK below this singular value, mm/rad")
    damping_max: float = Field(default=20.0, ge=0, description="λ_max of the damped least squares, mm/rad")
    x0: Vector | None = Field(default=None, description="derived: FK(q0) − target, mm (leave out)")
    x_min: Vector | None = Field(default=None, description="derived: workspace.lower − target, mm (leave out)")
    x_max: Vector | None = Field(default=None, description="derived: workspace.upper − target, mm (leave out)")

    n_states: ClassVar[int] = 3
    n_inputs: ClassVar[int] = 3
    linear: ClassVar[bool] = False
    provides: ClassVar[frozenset[C]] = frozenset({C.CONTROL_AFFINE, C.L_X})

    _q_target: np.ndarray | None = PrivateAttr(default=None)

    def arm(self) -> PincherArm:
        lo, hi = URDF_LIMITS if self.joint_limits == "urdf" else TABLE_5_3_LIMITS
        return PincherArm(lo.copy(), hi.copy(), float(self.omega_max),
                          damping_threshold=self.damping_threshold, damping_max=self.damping_max)

    @model_validator(mode="after")
    def _derive_and_check(self):
        problems = []
        for name, v, n in (("target", self.target, 3), ("q0", self.q0, 4), ("u_max", self.u_max, 3),
                           ("workspace.lower", self.workspace.lower, 3),
                           ("workspace.upper", self.workspace.upper, 3)):
            if len(v) != n:
                problems.append(f"[{name}] must have {n} entries (got {len(v)})")
        if any(v <= 0 for v in self.u_max):
            problems.append("[u_max] every bound must be positive")
        if problems:
            raise ValueError("\n".join(problems))
        arm = self.arm()
        lo, hi = np.asarray(self.workspace.lower, float), np.asarray(self.workspace.upper, float)
        tgt, q0 = np.asarray(self.target, float), np.asarray(self.q0, float)
        if np.any(lo >= hi):
            raise ValueError("[workspace] lower must be below upper in every coordinate")
        bad = arm.limit_problems(q0)
        if bad:
            raise ValueError(f"[q0] outside the joint limits ({self.joint_limits}): " + "; ".join(bad))
        p0 = arm.fk(q0)
        if np.any(p0 < lo) or np.any(p0 > hi):
            raise ValueError(f"[q0] puts the gripper at {np.round(p0, 2).tolist()} mm, outside the "
                             f"workspace box [{lo.tolist()}, {hi.tolist()}]")
        if np.any(tgt <= lo) or np.any(tgt >= hi):
            raise ValueError(f"[target] {tgt.tolist()} mm is outside the workspace box "
                             f"[{lo.tolist()}, {hi.tolist()}]")
        dist = math.dist((0.0, 0.0, arm.h), (math.hypot(tgt[0], tgt[1]), 0.0, tgt[2]))
        if dist > arm.reach() + 1e-9:
            raise ValueError(f"[target] {tgt.tolist()} mm is unreachable: {dist:.2f} mm from the "
                             f"shoulder axis, beyond the arm's reach of {arm.reach():.2f} mm")
        sol = arm.ik_position(tgt, q0)
        if not sol.ok:
            raise ValueError(f"[target] {tgt.tolist()} mm is unreachable within the joint limits "
                             f"({self.joint_limits}): {sol.message}")
        self._q_target = sol.q
        derived = {"x0": p0 - tgt, "x_min": lo - tgt, "x_max": hi - tgt}
        for name, value in derived.items():
            given = getattr(self, name)
            if given is not None and (len(given) != 3 or not np.allclose(given, value, atol=1e-6)):
                raise ValueError(f"[{name}] is derived ({np.round(value, 6).tolist()} from q0, target "
                                 f"and workspace): leave it out")
            setattr(self, name, [float(v) for v in value])
        return self

    def q_target(self) -> np.ndarray:
        if self._q_target is None:
            self._q_target = self.arm().ik_position(self.target, self.q0).q
        return self._q_target.copy()

    @classmethod
    def example(cls) -> PincherxConfig:
        """The start pose of ``scenarios/pincherx_reach.yaml`` (the origin, the target, is
        the one pose the arm has nowhere to go from)."""
        return cls(q0=[-0.5, -1.3, 0.35, 1.0])

    def boxes(self) -> tuple[Box, Box]:
        """``X = workspace − target`` (= ``[x_min, x_max]``), ``U = {|u_i| ≤ u_max_i}``."""
        um = np.asarray(self.u_max, float)
        return Box(self.x_min, self.x_max), Box(-um, um)

    def build(self) -> PincherxPlant:
        arm = self.arm()
        tgt = np.asarray(self.target, float)
        um = np.asarray(self.u_max, float)
        x = ca.SX.sym("x", 3)
        u = ca.SX.sym("u", 3)
        drift = ca.Function("drift", [x], [ca.DM.zeros(3)], ["x"], ["f"])
        f = ca.Function("f", [x, u], [u + 0 * x], ["x", "u"], ["xdot"])
        ws = Box(self.workspace.lower, self.workspace.upper)
        X = Box(ws.lower - tgt, ws.upper - tgt)
        return PincherxPlant(
            "pincherx", ["e_x", "e_y", "e_z"], ["v_x", "v_y", "v_z"], ["mm"] * 3, ["mm/s"] * 3,
            X, Box(-um, um), f, None, None,
            TheoryConstants(l_x=0.01, f_max=2.0,
                            parameters={"reach_mm": arm.reach(), "omega_max": arm.omega_max}),
            drift=drift, input_matrix=np.eye(3), drift_fast=_zero_drift,
            arm=arm, target=tgt, q0=np.asarray(self.q0, float), q_target=self.q_target(),
            stop_tolerance=float(self.stop_tolerance), posture_gain=float(self.posture_gain),
            max_step=self.max_step, workspace=ws)
