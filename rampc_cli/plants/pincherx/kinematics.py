"""PincherX-100 kinematics from the arm's URDF: forward kinematics, Jacobian, the
least-motion velocity IK step with posture pull, and the closed-form IK solutions
(geometry, limits and the IK problem are documented in :mod:`rampc_cli.plants.pincherx.plant`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rampc_cli.config.lazy import lazy
from rampc_cli.dxl import pincherx as bus

optimize = lazy("scipy.optimize")  # imported on first use (not by `rampc validate`)

JOINT_NAMES = bus.ARM_JOINTS  # the one list (servo IDs 1-4; the gripper is ID 5)
SERVO_IDS = bus.ARM_IDS

# URDF joint origins (mm) — see the module docstring for the source.
WAIST_Z = 50.85
SHOULDER_Z = 42.25
BASE_TO_SHOULDER = WAIST_Z + SHOULDER_Z  # 93.1
UPPER_ARM = 100.0
UPPER_ARM_OFFSET = 35.0
FOREARM = 100.0
WRIST_TO_GRIPPER = 63.0 + 23.0 + 27.575  # 113.575 (ee_arm + ee_bar + ee_gripper)
# the URDF's link frames along the chain (``PincherArm.frames``)
LINK_FRAMES = ("base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_link",
               "ee_gripper_link")

# Joint limits, rad.
URDF_LIMITS = (np.array([-math.pi + 1e-5, math.radians(-111), math.radians(-121), math.radians(-100)]),
               np.array([math.pi - 1e-5, math.radians(107), math.radians(92), math.radians(123)]))
TABLE_5_3_LIMITS = (np.array([-math.pi, math.radians(-111), math.radians(-121), -math.pi]),
                    np.array([math.pi, math.radians(107), math.radians(92), math.pi]))
OMEGA_MAX = 6.28  # rad/s
SLEEP_POSE = np.array(bus.SLEEP_POSE[:4])
WORKSPACE = ([-300.0, -300.0, 54.45], [300.0, 300.0, 389.45])  # docs/algorithms.md §5, mm


# --------------------------------------------------------------------------- kinematics


@dataclass
class IKStep:
    """One velocity-IK step (see :func:`joint_goal`)."""

    q_goal: np.ndarray  # rad, inside the limits, |q_goal − q| ≤ the step bound
    dq: np.ndarray  # rad, the joint step over the period
    residual: float  # mm, ‖J Δq − T u‖ (the part of the commanded displacement not realised)
    sigma_min: float  # mm/rad, smallest singular value of J(q)
    damping: float  # mm/rad, λ used
    singular: bool  # s_min < s_0: damped
    limited: tuple[str, ...] = ()  # joints whose limit or step bound is active

    def report(self) -> dict:
        return {"residual": self.residual, "sigma_min": self.sigma_min, "damping": self.damping,
                "singular": self.singular, "limited": ",".join(self.limited)}


@dataclass
class PositionIK:
    q: np.ndarray
    error: float  # mm, ‖FK(q) − p‖
    ok: bool
    message: str = ""


@dataclass
class PincherArm:
    """Kinematics of the PincherX-100 (URDF geometry, mm and rad)."""

    q_lower: np.ndarray = field(default_factory=lambda: URDF_LIMITS[0].copy())
    q_upper: np.ndarray = field(default_factory=lambda: URDF_LIMITS[1].copy())
    omega_max: float = OMEGA_MAX
    h: float = BASE_TO_SHOULDER
    a_up: float = UPPER_ARM
    a_off: float = UPPER_ARM_OFFSET
    l_fore: float = FOREARM
    l_ee: float = WRIST_TO_GRIPPER
    damping_threshold: float = 10.0  # s_0, mm/rad
    damping_max: float = 20.0  # λ_max, mm/rad
    damping_floor: float = 1e-3  # mm/rad

    # -- forward kinematics ----------------------------------------------------------
    def _plane(self, q):
        _, q2, q3, q4 = q
        a, b, c = q2, q2 + q3, q2 + q3 + q4
        r = self.a_off * math.cos(a) + self.a_up * math.sin(a) + self.l_fore * math.cos(b) + self.l_ee * math.cos(c)
        z = (self.h - self.a_off * math.sin(a) + self.a_up * math.cos(a) - self.l_fore * math.sin(b)
             - self.l_ee * math.sin(c))
        return r, z

    def fk(self, q) -> np.ndarray:
        """Gripper point (``ee_gripper_link``) in ``base_link``, mm."""
        q = np.asarray(q, float)
        r, z = self._plane(q)
        return np.array([r * math.cos(q[0]), r * math.sin(q[0]), z])

    def points(self, q) -> np.ndarray:
        """The chain base → waist → shoulder → elbow → wrist → gripper point, (6, 3) mm."""
        q1, q2, q3, q4 = (float(v) for v in q)
        a, b, c = q2, q2 + q3, q2 + q3 + q4
        rs = [0.0, 0.0, 0.0]
        zs = [0.0, WAIST_Z, self.h]
        r, z = self.a_off * math.cos(a) + self.a_up * math.sin(a), self.h - self.a_off * math.sin(a) + self.a_up * math.cos(a)
        rs.append(r), zs.append(z)
        r, z = r + self.l_fore * math.cos(b), z - self.l_fore * math.sin(b)
        rs.append(r), zs.append(z)
        r, z = r + self.l_ee * math.cos(c), z - self.l_ee * math.sin(c)
        rs.append(r), zs.append(z)
        rs, zs = np.array(rs), np.array(zs)
        return np.stack([rs * math.cos(q1), rs * math.sin(q1), zs], axis=1)

    def frames(self, q) -> dict:
        """The URDF's link frames at joints ``q``, each in its parent (``base_link`` →
        ``shoulder_link`` → ``upper_arm_link`` → ``forearm_link`` → ``wrist_link`` →
        ``ee_gripper_link``): ``parent``, ``child``, ``translation`` (5, 3) mm and
        ``rotation`` (5, 4) quaternions ``x, y, z, w`` (waist about z, the others about y).
        Composed from the base, the frames' origins are :meth:`points`."""
        q1, q2, q3, q4 = (float(v) for v in q)

        def about(axis: int, angle: float) -> list[float]:
            r = [0.0, 0.0, 0.0, math.cos(angle / 2)]
            r[axis] = math.sin(angle / 2)
            return r

        return {"parent": list(LINK_FRAMES[:-1]), "child": list(LINK_FRAMES[1:]),
                "translation": np.array([[0.0, 0.0, WAIST_Z], [0.0, 0.0, self.h - WAIST_Z],
                                         [self.a_off, 0.0, self.a_up], [self.l_fore, 0.0, 0.0],
                                         [self.l_ee, 0.0, 0.0]]),
                "rotation": np.array([about(2, q1), about(1, q2), about(1, q3), about(1, q4),
                                      [0.0, 0.0, 0.0, 1.0]])}

    def jacobian(self, q) -> np.ndarray:
        """``∂p/∂q`` (3, 4), mm/rad."""
        q1, q2, q3, q4 = (float(v) for v in q)
        b, c = q2 + q3, q2 + q3 + q4
        r, z = self._plane((q1, q2, q3, q4))
        dr = np.array([0.0, z - self.h, -self.l_fore * math.sin(b) - self.l_ee * math.sin(c),
                       -self.l_ee * math.sin(c)])
        dz = np.array([0.0, -r, -self.l_fore * math.cos(b) - self.l_ee * math.cos(c),
                       -self.l_ee * math.cos(c)])
        c1, s1 = math.cos(q1), math.sin(q1)
        J = np.vstack([c1 * dr, s1 * dr, dz])
        J[0, 0], J[1, 0] = -r * s1, r * c1
        return J

    def reach(self) -> float:
        """Largest distance from the shoulder axis to the gripper point, mm."""
        return math.hypot(self.a_up, self.a_off) + self.l_fore + self.l_ee

    def within_limits(self, q, tol: float = 1e-9) -> bool:
        q = np.asarray(q, float)
        return bool(np.all(q >= self.q_lower - tol) and np.all(q <= self.q_upper + tol))

    def limit_problems(self, q) -> list[str]:
        q = np.asarray(q, float)
        out = []
        for i, name in enumerate(JOINT_NAMES):
            if not self.q_lower[i] - 1e-9 <= q[i] <= self.q_upper[i] + 1e-9:
                out.append(f"{name} = {q[i]:.4f} rad is outside [{self.q_lower[i]:.4f}, "
                           f"{self.q_upper[i]:.4f}]")
        return out

    # -- position IK (validation, stop-rule target) ----------------------------------
    def ik_solutions(self, p, n_pitch: int = 1441) -> np.ndarray:
        """Joint vectors inside the limits with ``FK(q) = p`` (k, 4), sampled along the
        self-motion curve: for each gripper pitch ``ψ = q2+q3+q4`` on a grid of ``n_pitch``
        values over one turn, both waist directions and both elbow branches of the
        closed-form two-link solution (upper arm of length √(100² + 35²) at the angle
        atan(35/100) off its axis, forearm 100 mm) for the wrist point."""
        p = np.asarray(p, float)
        L1, beta = math.hypot(self.a_up, self.a_off), math.atan2(self.a_off, self.a_up)
        L2 = self.l_fore
        psi = np.linspace(-math.pi, math.pi, n_pitch)
        phi = math.atan2(p[1], p[0])
        r0 = math.hypot(p[0], p[1])
        out = []
        for waist in (phi, phi + math.pi, phi - math.pi):
            if not self.q_lower[0] - 1e-3 <= waist <= self.q_upper[0] + 1e-3:
                continue
            # a waist just past its limit (the URDF's ±(π − 1e-5)) is clipped: p is then
            # reached to r·1e-5 mm (≤ 3.2 µm), which ik_position accepts (5 µm)
            waist = min(max(waist, self.q_lower[0]), self.q_upper[0])
            r = r0 * math.cos(waist - phi)  # reach along the arm's plane (±r0)
            wr = r - self.l_ee * np.cos(psi)  # wrist, relative to the shoulder axis
            wz = p[2] + self.l_ee * np.sin(psi) - self.h
            c = (wr ** 2 + wz ** 2 - L1 ** 2 - L2 ** 2) / (2 * L1 * L2)
            ok = np.abs(c) <= 1.0
            for sign in (1.0, -1.0):
                d = sign * np.arccos(np.clip(c, -1.0, 1.0))  # α2 − α1 (angles from the vertical)
                a1 = np.arctan2(wr, wz) - np.arctan2(L2 * np.sin(d), L1 + L2 * np.cos(d))
                q2 = a1 - beta
                q3 = (a1 + d) - math.pi / 2 - q2
                q4 = psi - q2 - q3
                Q = np.stack([np.full_like(psi, waist), q2, q3, q4], axis=1)
                Q[:, 1:] = (Q[:, 1:] + math.pi) % (2 * math.pi) - math.pi  # wrap to (−π, π]
                inside = ok & np.all(Q >= self.q_lower - 1e-12, axis=1) & np.all(Q <= self.q_upper + 1e-12, axis=1)
                out.append(Q[inside])
        return np.concatenate(out) if out else np.zeros((0, 4))

    def ik_position(self, p, q_seed, tol: float = 5e-3) -> PositionIK:
        """The joint vector nearest to ``q_seed`` with ``FK(q) = p`` (to ``tol`` mm) inside
        the limits: the nearest of :meth:`ik_solutions`, refined by SLSQP
        (``min ‖q − q_seed‖`` s.t. ``FK(q) = p``, bounds) from it and the next two."""
        p = np.asarray(p, float)
        q_seed = np.asarray(q_seed, float)
        sols = self.ik_solutions(p)
        if len(sols):
            order = np.argsort(np.linalg.norm(sols - q_seed, axis=1))
            best = None
            cons = [{"type": "eq", "fun": lambda q: self.fk(q) - p, "jac": self.jacobian}]
            for s in sols[order[:3]]:
                res = optimize.minimize(lambda q: 0.5 * float(np.sum((q - q_seed) ** 2)), s,
                               jac=lambda q: q - q_seed, constraints=cons,
                               bounds=list(zip(self.q_lower, self.q_upper)), method="SLSQP",
                               options={"ftol": 1e-14, "maxiter": 200})
                for q in (np.clip(res.x, self.q_lower, self.q_upper), s):
                    if np.linalg.norm(self.fk(q) - p) <= tol:
                        d = float(np.linalg.norm(q - q_seed))
                        if best is None or d < best[0] - 1e-12:
                            best = (d, q)
                        break
            if best is not None:
                return PositionIK(best[1], float(np.linalg.norm(self.fk(best[1]) - p)), True)
        # unreachable: the nearest reachable point, for the message
        seeds = [np.clip(q_seed, self.q_lower, self.q_upper)]
        phi = math.atan2(p[1], p[0])
        for waist in (phi, phi + math.pi, phi - math.pi):
            if self.q_lower[0] <= waist <= self.q_upper[0]:
                for pose in ((0.0, 0.0, 0.0), (-0.8, 0.3, 0.5), (0.5, -0.5, 0.0), (-1.2, 0.8, 0.4),
                             (0.8, -1.5, 1.0)):
                    seeds.append(np.clip(np.array([waist, *pose]), self.q_lower, self.q_upper))
        near = min((optimize.least_squares(lambda q: self.fk(q) - p, s, jac=self.jacobian,
                                  bounds=(self.q_lower, self.q_upper)) for s in seeds),
                   key=lambda r: r.cost)
        q = near.x
        return PositionIK(q, float(np.linalg.norm(self.fk(q) - p)), False,
                          f"nearest reachable point {np.round(self.fk(q), 2).tolist()} mm is "
                          f"{np.linalg.norm(self.fk(q) - p):.2f} mm away")

    # -- velocity IK ------------------------------------------------------------------
    def step_bound(self, T: float, max_step: float | None = None) -> float:
        b = self.omega_max * T
        return b if max_step is None else min(b, float(max_step))

    def velocity_step(self, q, u, T: float, *, q_posture=None, posture_gain: float = 1.0,
                      max_step: float | None = None) -> IKStep:
        q = np.asarray(q, float)
        b = float(T) * np.asarray(u, float)
        J = self.jacobian(q)
        _, s, Vt = np.linalg.svd(J)
        s_min = float(s[-1])
        # damping only along the right-singular directions whose singular value is small
        # (numerical filtering): the other directions keep their exact least-squares motion
        lams = [self.damping_max * math.sqrt(max(0.0, 1.0 - (si / self.damping_threshold) ** 2))
                for si in s]
        singular = s_min < self.damping_threshold
        W = self.damping_floor * np.eye(4)
        for li, v in zip(lams, Vt):
            W += li * np.outer(v, v)
        lam = max([self.damping_floor, *lams])
        d = np.zeros(4)
        if q_posture is not None and posture_gain > 0:
            rank = int(np.sum(s > 1e-9 * max(s[0], 1.0)))
            N = np.eye(4) - Vt[:rank].T @ Vt[:rank]
            d = posture_gain * (N @ (np.asarray(q_posture, float) - q))
        step = self.step_bound(T, max_step)
        lb = np.maximum(self.q_lower - q, -step)
        ub = np.minimum(self.q_upper - q, step)
        lb = np.minimum(lb, 0.0)  # a joint already past a limit may only move back
        ub = np.maximum(ub, 0.0)
        A = np.vstack([J, W])
        rhs = np.concatenate([b, W @ d])
        dq0 = np.linalg.lstsq(A, rhs, rcond=None)[0]
        out = (dq0 < lb - 1e-12) | (dq0 > ub + 1e-12)
        dq = optimize.lsq_linear(A, rhs, bounds=(lb, ub), method="bvls").x if out.any() else dq0
        dq = np.clip(dq, lb, ub)
        limited = tuple(JOINT_NAMES[i] for i in np.flatnonzero(out))
        return IKStep(q + dq, dq, float(np.linalg.norm(J @ dq - b)), s_min, float(lam), bool(singular),
                      limited)


def ik_events(step: IKStep, T: float, u, t: float, previous) -> tuple[list, tuple]:
    """Events when the IK step's state (singular, limited) changes; returns (events, state)."""
    state = (step.singular, step.limited)
    events: list[tuple[str, str]] = []
    if state == previous:
        return events, state
    if step.singular:
        events.append(("warning", f"t={t:.3f}s: IK near a singularity (s_min = "
                                  f"{step.sigma_min:.2f} mm/rad): damped, λ = {step.damping:.2f}"))
    if step.limited:
        events.append(("warning", f"t={t:.3f}s: IK step bounded on {', '.join(step.limited)} "
                                  f"(joint limit or largest step); {step.residual:.3f} mm of "
                                  f"{np.linalg.norm(T * np.asarray(u)):.3f} mm not realised"))
    if previous is not None and not step.singular and not step.limited:
        events.append(("info", f"t={t:.3f}s: IK step unconstrained again"))
    return events, state


def joint_goal(arm: PincherArm, q, u, T: float, *, q_posture=None, posture_gain: float = 1.0,
               max_step: float | None = None) -> IKStep:
    """Joint goals realising the gripper velocity ``u`` (mm/s) over ``T`` s from joints ``q``.

    The shared command path of the ``pincherx_sim`` and ``dynamixel`` backends: bounded
    damped least squares with least joint motion (see the module docstring); the goal lies
    inside the joint limits and moves no joint by more than ``min(omega_max T, max_step)``.
    Convert with :func:`rampc_cli.dxl.servo.rad_to_ticks` to write it to a servo."""
    return arm.velocity_step(q, u, T, q_posture=q_posture, posture_gain=posture_gain,
                             max_step=max_step)


_DEFAULT_ARM = PincherArm()


def fk(q) -> np.ndarray:
    """Gripper point (mm, ``base_link``) of the URDF arm at joints ``q`` (rad)."""
    return _DEFAULT_ARM.fk(q)


def ik_step(q, u, T: float, lower=None, upper=None, **kw) -> np.ndarray:
    """Joint goals (rad) of :func:`joint_goal` for an arm with the given joint limits
    (default: the URDF's); ``kw``: ``q_posture``, ``posture_gain``, ``max_step``."""
    arm = _DEFAULT_ARM
    if lower is not None or upper is not None:
        arm = PincherArm(np.asarray(lower if lower is not None else URDF_LIMITS[0], float),
                         np.asarray(upper if upper is not None else URDF_LIMITS[1], float))
    return joint_goal(arm, q, u, T, **kw).q_goal

