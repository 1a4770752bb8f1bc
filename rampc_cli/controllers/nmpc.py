"""Controller ``nmpc``: nominal sampled-data MPC, the baseline with ``Δ̂ ≡ 0`` (docs/algorithms.md §2).

Every ``δ`` (``period``) it solves the problem of :mod:`rampc_cli.solvers.ocp` over ``N = T/δ``
held inputs from the measurement ``y`` and applies the first input. Linear plants use the
exact condensed QP (DAQP), others the multiple-shooting NLP (IPOPT, warm-started from the
shifted plan and, with ``nlp_warm_start: primal_dual``, its shifted multipliers); ``solver:``
forces either. A failed or infeasible solve falls back to the previous plan shifted by the time
elapsed (an event is logged); the run goes on.

Logged per update (``Command.info``): ``/controller/cost``, ``/controller/solve_time``,
``/controller/status`` (status, success, iterations, path: ``qp`` | ``nlp`` |
``shifted_fallback`` | ``unsolved_clipped``), ``/controller/prediction``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar, Literal, Union

import numpy as np
from pydantic import Field, PositiveFloat, PositiveInt, StrictBool, model_validator

from rampc_cli.config.base import BoxSpec, HorizonPeriod, problem_size_problems
from rampc_cli.config.capabilities import Capability as C
from rampc_cli.controllers.compensation import DelayCompensation
from rampc_cli.controllers.costs import QuadraticCostConfig
from rampc_cli.guarantees.check import Theory
from rampc_cli.guarantees.nmpc import NMPC
from rampc_cli.interfaces import Command, SolvePath, SolveResult
from rampc_cli.plants.base import Box, Plant
from rampc_cli.solvers.ocp import OcpSpec, riccati_terminal_weight, shifted_plan

try:  # the ufunc np.clip ends in
    from numpy._core.umath import clip as _clip
except ImportError:  # numpy < 2
    from numpy.core.umath import clip as _clip

_QP = SolvePath.QP  # a module global: one lookup on the per-update path


class MpcConfigBase(HorizonPeriod, DelayCompensation):
    """Fields every sampled-data MPC shares: horizon, period, cost, constraints."""

    needs: ClassVar[frozenset[C]] = frozenset()  # rampc_cli.config.capabilities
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
    nlp_warm_start: Literal["primal_dual", "primal"] = Field(
        default="primal_dual", description="NLP path: IPOPT starts from the shifted plan and its "
        "shifted multipliers (primal_dual: fewer iterations) or from the plan only (primal)")

    def problem_size(self, n: int, m: int) -> tuple[int, int]:
        """(variables, constraints) of one solve, estimated: the condensed QP's N inputs, N
        predicted states and parameters; the state and input boxes at every node."""
        N = self.N
        return N * (n + m) + 2 * n + m, N * (n + m) + n

    def size_problems(self, n: int, m: int) -> list[str]:
        return super().size_problems(n, m) + problem_size_problems(
            "horizon", *self.problem_size(n, m), "shorten the horizon or lengthen the period")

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
        if self.uses_qp(plant.is_linear):
            return CondensedQP(spec)
        return MultipleShootingNLP(spec, self.substeps, warm_duals=self.nlp_warm_start == "primal_dual")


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
    theory: ClassVar[Theory] = NMPC  # rampc_cli.guarantees.nmpc: its check and monitors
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
        return self.compensated(NmpcController(self, plant), plant)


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
        self._warm = self.solver.path is SolvePath.NLP  # the NLP starts from the shifted plan
        self._m = plant.m
        # the condensed QP's per-update path (CondensedQP.solve_state), with these references
        self._solve_state = getattr(self.solver, "solve_state", None)
        if self._solve_state is not None:
            self.solver.set_references(self.x_ref, self.u_ref)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self._plan = None  # (t_solved, result) of the last successful solve

    def plan(self, t: float, y: np.ndarray, w=None, x_bounds=None, **solve_kwargs):
        """Solve the OCP from ``y``; on failure shift the last good plan. Returns
        ``(plan, path, events)``: ``plan`` is a :class:`~rampc_cli.interfaces.SolveResult`
        whose ``u_seq``/``x_pred`` are the plan to apply — the solve's own, or after a failed
        solve the last good plan shifted (with the failed solve's cost, status, time).
        ``solve_kwargs`` go to the solver (e.g. the uncertainty sets of the min-max solver)."""
        warm = self.shifted(t) if self._warm and self._plan is not None else None
        res = self.solver.solve(y, x_ref=self.x_ref, u_ref=self.u_ref, w=w,
                                x_bounds=x_bounds, warm=warm, **solve_kwargs)
        return self.settle(t, res)

    def settle(self, t: float, res):
        """:meth:`plan`'s answer to the solve ``res`` at ``t``."""
        if res.success:
            self._plan = (t, res)
            path = res.path
            if path is not SolvePath.SOFT:
                return res, path, []
            return res, path, [(
                "warning", f"t={t:.3f}s: the hard problem is infeasible ({res.extra['hard_status']}); "
                           f"applied the ℓ1-softened optimum (largest slack {res.extra['slack']:.3g})")]
        if self._plan is not None:
            k = int(round((t - self._plan[0]) / self.dt))
            if k < self.N:
                x_pred, u_seq = self.shifted(t)
                msg = (f"t={t:.3f}s: solver {res.status}; applying the plan of "
                       f"t={self._plan[0]:.3f}s shifted by {k} step(s)")
                plan = SolveResult(u_seq=u_seq, x_pred=x_pred, cost=res.cost, success=res.success,
                                   status=res.status, iterations=res.iterations,
                                   solve_time=res.solve_time, path=res.path, extra=res.extra)
                return plan, SolvePath.SHIFTED_FALLBACK, [("warning", msg)]
        msg = f"t={t:.3f}s: solver {res.status} and no previous plan left; applying its iterate clipped to U"
        return res, SolvePath.UNSOLVED_CLIPPED, [("error", msg)]

    def shifted(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(x_pred, u_seq)`` of the last good plan shifted to ``t``, the last node and input
        repeated; always the horizon's shapes, however old the plan (a plan older than the
        horizon is all repeats)."""
        t0, res = self._plan
        k = min(max(int(round((t - t0) / self.dt)), 0), self.N)
        x_prev = res.x_pred
        return (np.vstack([x_prev[k:], np.repeat(x_prev[-1:], k, 0)]), shifted_plan(res.u_seq, k))

    def step(self, t: float, y: np.ndarray) -> Command:
        if self._solve_state is not None:  # the condensed QP: y → u in the fewest operations
            res = self._solve_state(y)
            if res.success and res.path is _QP:
                self._plan = (t, res)
                u0 = res.U[:self._m]
                u = u0 if self._u_lo is None else _clip(u0, self._u_lo, self._u_hi)
                return Command(u, t + self.dt, NmpcInfo(t, self._t_grid, res, _QP), [])
            plan, path, events = self.settle(t, res)
        else:
            plan, path, events = self.plan(t, y)
        u_seq = plan.u_seq
        # clip(u, lo, hi) is min(max(u, lo), hi), the ufunc without np.clip's dispatch
        u = u_seq[0] if self._u_lo is None else _clip(u_seq[0], self._u_lo, self._u_hi)
        return Command(u, t + self.dt, NmpcInfo(t, self._t_grid, plan, path), events)


class NmpcInfo(Mapping):
    """``Command.info`` of one update: ``/controller/status`` is made when first read (the
    runner's fallback guard reads it before ``u`` is applied), cost, solve time and the
    prediction when the runner logs them, after ``u`` is applied (issue 13)."""

    __slots__ = ("t", "grid", "plan", "path", "_status", "_all")

    def __init__(self, t: float, grid: np.ndarray, plan, path: SolvePath):
        self.t, self.grid, self.plan, self.path = t, grid, plan, path
        self._status = self._all = None

    def status(self) -> dict:
        if self._status is None:
            plan, path = self.plan, self.path
            self._status = {"status": plan.status, "success": plan.success,
                            "iterations": plan.iterations, "path": path}
            if path is SolvePath.SOFT:
                self._status["relaxed"], self._status["slack"] = True, plan.extra["slack"]
        return self._status

    def _full(self) -> dict:
        if self._all is None:
            plan = self.plan
            self._all = {"/controller/cost": {"cost": plan.cost},
                         "/controller/solve_time": {"solve_time": plan.solve_time},
                         "/controller/status": self.status(),
                         "/controller/prediction": {"t": self.t + self.grid, "x": plan.x_pred,
                                                    "u": plan.u_seq}}
        return self._all

    def __getitem__(self, topic: str) -> dict:
        return self.status() if topic == "/controller/status" else self._full()[topic]

    def __iter__(self):
        return iter(self._full())

    def __len__(self) -> int:
        return 4
