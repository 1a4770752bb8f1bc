"""Controller ``nmpc``: nominal sampled-data MPC, the baseline with ``Δ̂ ≡ 0`` (docs/algorithms.md §2).

Every ``δ`` (``period``) it solves the problem of :mod:`rampc_cli.solvers.ocp` over ``N = T/δ``
held inputs from the measurement ``y`` and applies the first input. Linear plants use the
exact condensed QP (DAQP), others the multiple-shooting NLP (IPOPT); ``solver:`` forces
either. A failed or infeasible solve falls back to the previous plan shifted by the time
elapsed (an event is logged); the run goes on.

Logged per update (``Command.info``): ``/controller/cost``, ``/controller/solve_time``,
``/controller/status`` (status, success, iterations, path: ``qp`` | ``nlp`` |
``shifted_fallback`` | ``unsolved_clipped``), ``/controller/prediction``.
"""

from __future__ import annotations

from typing import ClassVar, Literal, Union

import numpy as np
from pydantic import Field, PositiveFloat, PositiveInt, StrictBool, model_validator

from rampc_cli.capabilities import Capability as C
from rampc_cli.config import BoxSpec, HorizonPeriod
from rampc_cli.controllers.costs import QuadraticCostConfig
from rampc_cli.interfaces import Command
from rampc_cli.plants.base import Box, Plant
from rampc_cli.solvers.ocp import OcpSpec, riccati_terminal_weight, shifted_plan

try:  # the ufunc np.clip ends in
    from numpy._core.umath import clip as _clip
except ImportError:  # numpy < 2
    from numpy.core.umath import clip as _clip


class MpcConfigBase(HorizonPeriod):
    """Fields every sampled-data MPC shares: horizon, period, cost, constraints."""

    needs: ClassVar[frozenset[C]] = frozenset()  # rampc_cli.capabilities
    solver_needs: ClassVar[dict] = {"qp": frozenset({C.LINEAR})}

    horizon: PositiveFloat = Field(description="prediction horizon T in s (docs/algorithms.md §5 aircraft: 1.5)")
    period: PositiveFloat = Field(description="MPC period δ in s; N = T/δ held inputs (aircraft: 0.1)")
    cost: QuadraticCostConfig = Field(description="stage and terminal cost")
    terminal_set: Union[Literal["X", "none"], BoxSpec] = Field(
        default="X", description="X_f: 'X' (X_f = X, docs/algorithms.md §5), 'none', or a box")
    state_constraints: StrictBool = Field(default=True, description="impose x ∈ X at the nodes")
    input_constraints: StrictBool = Field(default=True, description="impose u ∈ U")
    solver: Literal["auto", "qp", "nlp"] = Field(
        default="auto", description="auto: exact condensed QP for linear plants, NLP otherwise")
    substeps: PositiveInt = Field(default=4, description="RK4 steps per δ on the NLP path")

    def ocp_spec(self, plant: Plant) -> OcpSpec:
        Q, R = self.cost.matrices(plant.n, plant.m)
        P = self.cost.P
        if P == "none":
            Pm = None
        elif P == "riccati":
            Pm = riccati_terminal_weight(plant, Q, R, self.period)
        else:
            Pm = np.diag(P) if not isinstance(P[0], list) else np.asarray(P, float)
        X = plant.X if self.state_constraints else None
        if self.terminal_set == "X":
            Xf = plant.X
        elif self.terminal_set == "none":
            Xf = None
        else:
            Xf = Box(self.terminal_set.lower, self.terminal_set.upper)
        U = plant.U if self.input_constraints else None
        return OcpSpec(plant, self.N, self.period, Q, R, Pm, X, U, Xf)

    def uses_qp(self, linear: bool) -> bool:
        """``solver:`` resolved: the exact condensed QP (``auto`` on a linear plant) or the NLP."""
        return self.solver == "qp" or (self.solver == "auto" and linear)

    def build_solver(self, plant: Plant, spec: OcpSpec | None = None):
        from rampc_cli.solvers.nlp import MultipleShootingNLP
        from rampc_cli.solvers.qp import CondensedQP

        spec = spec or self.ocp_spec(plant)
        return CondensedQP(spec) if self.uses_qp(plant.is_linear) else MultipleShootingNLP(spec, self.substeps)


class QpOnlyConfig(MpcConfigBase):
    """An MPC built on the condensed QP alone (linear plants): ``solver: nlp`` is refused."""

    @model_validator(mode="after")
    def _qp_only(self):
        if self.solver == "nlp":
            raise ValueError(f"[solver] {self.type}: only the QP path exists (linear plants); "
                             "use 'auto' or 'qp'")
        return self


class NmpcConfig(MpcConfigBase):
    """Nominal MPC baseline (Δ̂ ≡ 0): exact condensed QP or multiple-shooting NLP."""

    type: Literal["nmpc"] = "nmpc"
    soft_constraints: PositiveFloat | None = Field(
        default=1e3, description="QP path: when the hard problem is infeasible, solve it with the node "
                                 "constraints softened by this exact ℓ1 penalty per unit violation and "
                                 "apply that optimum (path 'soft', slack logged); null: hard (a failed "
                                 "solve applies the shifted previous plan)")

    def build_solver(self, plant: Plant, spec: OcpSpec | None = None):
        from rampc_cli.solvers.qp import CondensedQP

        solver = super().build_solver(plant, spec)
        if isinstance(solver, CondensedQP):
            solver.soft = self.soft_constraints
        return solver

    def build(self, plant: Plant) -> NmpcController:
        return NmpcController(self, plant)


class NmpcController:
    """Nominal sampled-data MPC (a Controller, rampc_cli.interfaces): re-solve every δ, apply the first input."""

    def __init__(self, cfg: MpcConfigBase, plant: Plant):
        self.cfg, self.plant = cfg, plant
        self.spec = cfg.ocp_spec(plant)
        self.solver = cfg.build_solver(plant, self.spec)
        self.x_ref, self.u_ref = cfg.cost.references(plant.n, plant.m)
        for ref in (self.x_ref, self.u_ref):  # fixed: the QP writes them into its p only once
            ref.flags.writeable = False
        self.dt, self.N = cfg.period, cfg.N
        self.U = self.spec.U
        self._t_grid = np.arange(self.N + 1) * self.dt
        self._u_lo, self._u_hi = (None, None) if self.U is None else (self.U.lower, self.U.upper)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self._plan = None  # (t_solved, u_seq, x_pred) of the last successful solve

    def plan(self, t: float, y: np.ndarray, w=None, x_bounds=None, **solve_kwargs):
        """Solve the OCP from ``y``; on failure shift the last good plan. Returns
        ``(u_seq, x_pred, result, path, events)``. ``solve_kwargs`` go to the solver
        (e.g. the uncertainty sets of the min-max solver)."""
        warm = self.shifted(t) if self._plan is not None and self.solver.path == "nlp" else None
        res = self.solver.solve(y, x_ref=self.x_ref, u_ref=self.u_ref, w=w,
                                x_bounds=x_bounds, warm=warm, **solve_kwargs)
        if res.success:
            self._plan = (t, res.u_seq, res.x_pred)
            events = [] if res.path != "soft" else [(
                "warning", f"t={t:.3f}s: the hard problem is infeasible ({res.extra['hard_status']}); "
                           f"applied the ℓ1-softened optimum (largest slack {res.extra['slack']:.3g})")]
            return res.u_seq, res.x_pred, res, res.path, events
        if self._plan is not None:
            k = int(round((t - self._plan[0]) / self.dt))
            if k < self.N:
                x_pred, u_seq = self.shifted(t)
                msg = (f"t={t:.3f}s: solver {res.status}; applying the plan of "
                       f"t={self._plan[0]:.3f}s shifted by {k} step(s)")
                return u_seq, x_pred, res, "shifted_fallback", [("warning", msg)]
        msg = f"t={t:.3f}s: solver {res.status} and no previous plan left; applying its iterate clipped to U"
        return res.u_seq, res.x_pred, res, "unsolved_clipped", [("error", msg)]

    def shifted(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(x_pred, u_seq)`` of the last good plan shifted to ``t``, the last node and input
        repeated; always the horizon's shapes, however old the plan (a plan older than the
        horizon is all repeats)."""
        t0, u_prev, x_prev = self._plan
        k = min(max(int(round((t - t0) / self.dt)), 0), self.N)
        return (np.vstack([x_prev[k:], np.repeat(x_prev[-1:], k, 0)]), shifted_plan(u_prev, k))

    def step(self, t: float, y: np.ndarray) -> Command:
        u_seq, x_pred, res, path, events = self.plan(t, y)
        # clip(u, lo, hi) is min(max(u, lo), hi), the ufunc without np.clip's dispatch
        u = u_seq[0] if self._u_lo is None else _clip(u_seq[0], self._u_lo, self._u_hi)
        status = {"status": res.status, "success": res.success, "iterations": res.iterations,
                  "path": path}
        if path == "soft":
            status["relaxed"], status["slack"] = True, res.extra["slack"]
        info = {
            "/controller/cost": {"cost": res.cost},
            "/controller/solve_time": {"solve_time": res.solve_time},
            "/controller/status": status,
            "/controller/prediction": {"t": t + self._t_grid, "x": x_pred, "u": u_seq},
        }
        return Command(u, t + self.dt, info, events)
