"""Controller ``tube``: tube MPC for linear plants (Mayne, Seron, Raković 2005) — a robust baseline.

At build: the exact ZOH discretisation at ``δ`` (:class:`~rampc_cli.solvers.ocp.ExactDiscretisation`);
the ancillary gain ``K`` (``feedback: lqr``: the LQR of the nominal cost on that exact
discretisation, cross term included; or a given ``m×n`` matrix); a zonotope ``W̄`` (the
octagon for n = 2, else the box) provably containing the disturbance one period receives
from ``Δ(t) ∈ Ω = B(θ)``, θ from the ``uncertainty``
constants as for ``minmax`` ((2.6)–(2.7)); the RKKM outer ε-approximation ``Z`` of the mRPI
set of ``e⁺ = (A_d + B_d K)e + w`` (:mod:`rampc_cli.solvers.invariant_sets`); the tightened
sets ``X ⊖ Z``, ``U ⊖ KZ``; with ``terminal_invariant: mpi`` (the default for hard
constraints) the terminal set ``O_∞``, the maximal positively invariant set of
``A_d + B_d K`` inside ``(X_f ⊖ Z) ∩ {Kz ∈ U ⊖ KZ}`` (Gilbert–Tan,
:mod:`rampc_cli.solvers.positive_invariance`): control invariant for the nominal system,
which recursive feasibility needs (``X_f ⊖ Z`` alone need not be). With ``constraints: hard`` empty tightened sets are a
validation error that says by how much; ``constraints: soft`` softens them (exact ℓ1).

Every ``δ``: solve the nominal QP (:mod:`rampc_cli.solvers.tube_qp`, DAQP) with the initial
nominal state ``z_0`` free in ``x − Z``; apply ``u = v_0 + K(x − z_0)``.

State constraints are guaranteed at the sampling instants only (``x_k ∈ z_k ⊕ Z ⊆ X`` when
the hard problem is solved and Δ ∈ Ω), not between them, like every node-constrained MPC
of rampc. Noise is not modelled by the tube (``y`` is taken as ``x``).

Logged: at t = 0 an ``info`` event with ``s, α, ε``, ``W̄``'s bounding box, ``K``, Z's half-widths and the
tightened bounds, and ``/controller/tube_sets`` with the same numbers; every update
``/controller/cost`` (nominal cost), ``/controller/solve_time``, ``/controller/status``
(``path``: ``qp``; ``soft`` when a slack is positive, then also ``relaxed: true`` and the
``slack``; ``shifted_fallback`` after a failed solve: the previous nominal plan shifted, with
its feedback), ``/controller/prediction`` (the nominal plan ``z``, ``v``) and
``/controller/tube`` ``{z0, slack}``.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal, Union

import numpy as np
from pydantic import Field, PositiveFloat

from rampc_cli.config.base import Matrix
from rampc_cli.config.capabilities import Capability as C
from rampc_cli.controllers.ampc import UncertaintyConfig
from rampc_cli.controllers.nmpc import QpOnlyConfig
from rampc_cli.controllers.uncertainty import Bounds
from rampc_cli.guarantees.check import Theory
from rampc_cli.guarantees.tube import TUBE
from rampc_cli.interfaces import Command, SolvePath
from rampc_cli.plants.base import Plant
from rampc_cli.solvers.invariant_sets import (
    MrpiApproximation,
    lqr_gain,
    mrpi_outer,
    period_disturbance_zonotope,
)
from rampc_cli.solvers.ocp import ExactDiscretisation, shifted_plan


class TubeConfig(QpOnlyConfig):
    """Tube MPC (Mayne et al. 2005) with the RKKM mRPI outer approximation, linear plants."""

    type: Literal["tube"] = "tube"
    theory: ClassVar[Theory] = TUBE  # rampc_cli.guarantees.tube: its check and monitors
    needs: ClassVar[frozenset[C]] = frozenset({C.LINEAR, C.L_X})
    solver_needs: ClassVar[dict] = {"nlp": None}  # only the QP path exists
    uncertainty: UncertaintyConfig = Field(description="constants of Assumption 1 for Δ: Ω = B(θ), (2.6)")
    feedback: Union[Literal["lqr"], Matrix] = Field(
        default="lqr", description="ancillary gain K (u = v + K(x − z)): 'lqr' of the nominal "
        "cost on the exact discretisation, or an m×n matrix")
    epsilon: PositiveFloat = Field(default=1e-3, description="RKKM accuracy ε: Z ⊆ F_∞ ⊕ B_∞(ε)")
    w_directions: int = Field(
        default=4, ge=2, le=16, description="n = 2: generators of the zonotope W̄ ⊇ W (a 2k-gon; "
        "2 = the bounding box); other n: always the box")
    constraints: Literal["hard", "soft"] = Field(
        default="hard", description="hard: tightened sets must be non-empty; soft: exact ℓ1 "
        "penalty on the tightened state and input rows")
    soft_penalty: PositiveFloat = Field(default=1e3, description="ρ per unit slack (constraints: soft)")
    terminal_invariant: Literal["mpi", "none"] | None = Field(
        default=None, description="z_N's terminal set: mpi = also in the maximal positively "
        "invariant set of A_d + B_d K inside (X_f ⊖ Z) ∩ {Kz ∈ U ⊖ KZ} (Gilbert–Tan: control "
        "invariant, what recursive feasibility needs); none = X_f ⊖ Z only (in general not "
        "invariant); default: mpi with constraints: hard, none with soft")

    @property
    def terminal_mode(self) -> str:
        """``mpi`` or ``none`` (the default resolved: mpi for hard constraints)."""
        if self.terminal_invariant is not None:
            return self.terminal_invariant
        return "mpi" if self.constraints == "hard" else "none"


    def size_problems(self, n: int, m: int) -> list[str]:
        held = super().size_problems(n, m)
        if held:
            return held
        if isinstance(self.feedback, list):
            shape = (len(self.feedback), *{len(r) for r in self.feedback})
            if shape != (m, n):
                return [f"[feedback] K must be {m}×{n} (got {shape})"]
        return []

    def plant_problems(self, plant_cfg) -> list[str]:
        """Checks that need the plant (linear: ``needs``): non-empty tightened sets (hard)."""
        held = super().plant_problems(plant_cfg)
        if held:
            return held
        try:
            design = TubeDesign.compute(self, plant_cfg.build())
        except ValueError as exc:
            key = "terminal_invariant" if "terminal invariant" in str(exc) else "feedback"
            return [f"[{key}] {exc}"]
        if self.constraints == "hard" and design.empty:
            return [f"[constraints] the tightened sets are empty: "
                    f"{'; '.join(design.empty)} (θ = {design.theta:.4g}); use constraints: soft, "
                    f"a smaller Ω or another feedback"]
        if self.constraints == "hard":
            from rampc_cli.solvers.tube_qp import TubeQP

            res = TubeQP(design.spec, design.K, design.Z, terminal=design.terminal).solve(
                np.asarray(plant_cfg.x0, float), x_ref=self.cost.x_ref, u_ref=self.cost.u_ref)
            if not res.success:
                return [f"[plant.x0] tube MPC with hard constraints has no feasible nominal plan "
                        f"from x0 = {plant_cfg.x0} (QP {res.status}; X ⊖ Z = "
                        f"[{design.x_lo[0].round(4).tolist()}, {design.x_hi[0].round(4).tolist()}], "
                        f"U ⊖ KZ = [{design.u_lo.round(4).tolist()}, {design.u_hi.round(4).tolist()}]"
                        f"{design.terminal_phrase()}); use constraints: soft or another x0"]
        return []

    def design(self, plant: Plant) -> TubeDesign:
        """``K``, ``W̄``, ``Z``, the tightened and terminal sets on ``plant``."""
        return TubeDesign.compute(self, plant)

    def build(self, plant: Plant) -> TubeController:
        return self.compensated(TubeController(self, plant), plant)


class TubeDesign:
    """``K``, ``W̄``, ``Z`` and the tightened sets of a tube config on a plant."""

    def __init__(self, cfg: TubeConfig, plant: Plant, spec, K, theta, mrpi: MrpiApproximation,
                 Ad=None, Bd=None):
        from rampc_cli.solvers.tube_qp import empty_rows, tightened_bounds

        self.cfg, self.plant, self.spec, self.K, self.theta, self.mrpi = cfg, plant, spec, K, theta, mrpi
        self.Ad, self.Bd = Ad, Bd
        self.Z = mrpi.Z
        (self.x_lo, self.x_hi), (self.u_lo, self.u_hi) = tightened_bounds(spec, K, self.Z)
        self.empty = empty_rows(spec, K, self.Z)
        self.terminal, self.mpi_steps = None, None
        if cfg.terminal_mode == "mpi" and not self.empty:
            self.terminal, self.mpi_steps = self._mpi()

    def _mpi(self):
        """O_∞ of ``A_d + B_d K`` in ``(X_f ⊖ Z) ∩ {Kz ∈ U ⊖ KZ}`` (finite rows only)."""
        from rampc_cli.solvers.positive_invariance import Polytope, mpi_set

        lo, hi = self.x_lo[-1], self.x_hi[-1]
        n = lo.size
        H = np.vstack([np.eye(n), -np.eye(n), self.K, -self.K])
        h = np.r_[hi, -lo, self.u_hi, -self.u_lo]
        keep = np.isfinite(h)
        try:
            m = mpi_set(self.Ad + self.Bd @ self.K, Polytope(H[keep], h[keep]))
        except ValueError as exc:
            raise ValueError(f"no terminal invariant set ({exc}); use terminal_invariant: none") from exc
        return m.P, m.steps

    def terminal_phrase(self) -> str:
        if self.terminal is None:
            return ""
        return (f"; z_N in the invariant set O_∞ of A + BK ({len(self.terminal.h)} facets, "
                f"determined after {self.mpi_steps} steps)")

    @classmethod
    def compute(cls, cfg: TubeConfig, plant: Plant) -> TubeDesign:
        if not plant.is_linear:
            raise ValueError(f"tube MPC needs a linear plant ('{plant.name}' is not)")
        spec = cfg.ocp_spec(plant)
        d = ExactDiscretisation.build(plant.A, plant.B, spec.Q, cfg.period)
        if cfg.feedback == "lqr":
            Qd, Rd, Nd = d.lqr_weights(spec.R, cfg.period)
            K = lqr_gain(d.Ad, d.Bd, Qd, Rd, Nd)
        else:
            K = np.asarray(cfg.feedback, float)
        theta = Bounds.compute(cfg.uncertainty.constants(), cfg.uncertainty.plant_constants(plant),
                               math.nan, math.nan).theta
        W, facets = period_disturbance_zonotope(plant.A, theta, cfg.period, cfg.w_directions)
        mrpi = mrpi_outer(d.Ad + d.Bd @ K, W, facets, cfg.epsilon)
        return cls(cfg, plant, spec, K, theta, mrpi, d.Ad, d.Bd)

    def summary(self) -> dict:
        m = self.mrpi
        return {"theta": self.theta, "s": m.s, "alpha": m.alpha, "epsilon": m.epsilon,
                "w_box": m.w_box.tolist(), "K": self.K.tolist(),
                "z_half_widths": self.Z.half_widths().tolist(),
                "kz_half_widths": self.Z.linear_map(self.K).half_widths().tolist(),
                "x_lo": self.x_lo[0].tolist(), "x_hi": self.x_hi[0].tolist(),
                "u_lo": self.u_lo.tolist(), "u_hi": self.u_hi.tolist(),
                "generators": int(self.Z.G.shape[1]), "empty": "; ".join(self.empty),
                "terminal_H": [] if self.terminal is None else self.terminal.H.tolist(),
                "terminal_h": [] if self.terminal is None else self.terminal.h.tolist()}

    def message(self) -> str:
        s = self.summary()
        f = lambda v: "[" + ", ".join(f"{x:.4g}" for x in v) + "]"  # noqa: E731
        msg = (f"tube: Ω = B(θ), θ = {self.theta:.4g}; W̄ ⊆ {{|w| ≤ {f(s['w_box'])}}} per δ; "
               f"K = {f(self.K.reshape(-1))}; Z (RKKM, s = {s['s']}, α = {s['alpha']:.3g}, "
               f"ε = {s['epsilon']:.3g}) spans ±{f(s['z_half_widths'])}, KZ ±{f(s['kz_half_widths'])}; "
               f"X ⊖ Z = [{f(s['x_lo'])}, {f(s['x_hi'])}], U ⊖ KZ = [{f(s['u_lo'])}, {f(s['u_hi'])}]")
        msg += self.terminal_phrase()
        if self.empty:
            msg += f"; EMPTY: {s['empty']} — softened ({self.cfg.constraints})"
        return msg


class TubeController:
    def __init__(self, cfg: TubeConfig, plant: Plant):
        from rampc_cli.solvers.tube_qp import TubeQP

        self.cfg, self.plant = cfg, plant
        self.design = TubeDesign.compute(cfg, plant)
        if cfg.constraints == "hard" and self.design.empty:
            raise ValueError("tube: the tightened sets are empty: " + "; ".join(self.design.empty))
        self.K = self.design.K
        soft = cfg.soft_penalty if cfg.constraints == "soft" else None
        self.solver = TubeQP(self.design.spec, self.K, self.design.Z, soft, terminal=self.design.terminal)
        self.x_ref, self.u_ref = cfg.cost.references(plant.n, plant.m)
        self.dt, self.N = cfg.period, cfg.N
        self.U = plant.U
        self._t_grid = np.arange(self.N + 1) * self.dt
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self._plan = None  # (t, v_seq, z_pred)
        self._i = 0

    def step(self, t: float, y: np.ndarray) -> Command:
        info: dict = {}
        events: list[tuple[str, str]] = []
        if self._i == 0:
            events.append(("info", self.design.message()))
            info["/controller/tube_sets"] = self.design.summary()
        self._i += 1
        y = np.asarray(y, float)
        res = self.solver.solve(y, x_ref=self.x_ref, u_ref=self.u_ref)
        slack = float(res.extra.get("slack", 0.0))
        if res.success:
            v_seq, z_pred, path = res.u_seq, res.x_pred, (SolvePath.SOFT if slack > 1e-7 else SolvePath.QP)
            self._plan = (t, v_seq, z_pred)
        elif self._plan is not None and int(round((t - self._plan[0]) / self.dt)) < self.N:
            k = int(round((t - self._plan[0]) / self.dt))
            v_seq = shifted_plan(self._plan[1], k)
            z_pred = np.vstack([self._plan[2][k:], np.repeat(self._plan[2][-1:], k, 0)])
            path = SolvePath.SHIFTED_FALLBACK
            events.append(("warning", f"t={t:.3f}s: tube QP {res.status}; applying the nominal "
                                      f"plan of t={self._plan[0]:.3f}s shifted by {k} step(s) with its feedback"))
        else:
            v_seq, z_pred, path = (np.zeros((self.N, self.plant.m)), np.repeat(y[None], self.N + 1, 0),
                                   SolvePath.UNSOLVED_CLIPPED)
            events.append(("error", f"t={t:.3f}s: tube QP {res.status} and no plan left; applying K x clipped to U"))
        u = self.U.clip(v_seq[0] + self.K @ (y - z_pred[0]))
        info.update({
            "/controller/cost": {"cost": float(res.cost)},
            "/controller/solve_time": {"solve_time": float(res.solve_time)},
            "/controller/status": {"status": res.status, "success": bool(res.success),
                                   "iterations": int(res.iterations), "path": path,
                                   "relaxed": path is SolvePath.SOFT, "slack": slack},
            "/controller/prediction": {"t": (t + self._t_grid).tolist(),
                                       "x": np.asarray(z_pred).tolist(),
                                       "u": np.asarray(v_seq).tolist()},
            "/controller/tube": {"z0": np.asarray(z_pred[0]).tolist(), "slack": slack},
        })
        return Command(u=u, t_next=t + self.dt, info=info, events=events)
