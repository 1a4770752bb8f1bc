"""Controllers ``ampc`` (adaptive min-max MPC) and ``minmax`` (classic min-max MPC, W ≡ Ω).

Yang (2021) Chapter 2, Table 2.1; docs/algorithms.md §2. ``ampc``:

1. at ``t = 0`` compute the bounds (:mod:`rampc_cli.controllers.uncertainty`: θ, r, γ(T_s), ξ, Υ) and
   start the piecewise-constant adaptive estimator (:mod:`rampc_cli.controllers.estimators`);
2. every ``T_s`` (the controller asks the runner for ``t_next = t + T_s``) update the
   estimator from the measurement ``y`` and the input it held;
3. every ``δ = period`` (a whole number of samples) predict ``W_k(t)`` over the horizon
   (2.15)–(2.16), as one outer ball per δ-interval, and solve Problem 2: on a linear plant
   with the exact condensed QP of :mod:`rampc_cli.solvers.minmax`, otherwise (or with
   ``solver: nlp``) with the scenario NLP of :mod:`rampc_cli.solvers.minmax_nlp` on the
   nonlinear prediction model (exactness stated in each); apply the first input and hold
   it until the next re-plan.

``minmax`` is the same problem with ``W_k(t) ≡ Ω = B(θ)`` and no estimator; it asks for
``t + δ``. A failed solve falls back to the previous plan shifted (as ``nmpc``).

Logged (``Command.info``), every estimator sample (``ampc``): ``/estimator/sigma_hat``
``{sigma_hat}`` (the value held on ``[t, t + T_s)``), ``/estimator/x_tilde`` ``{x_tilde}``;
once at ``t = 0``: ``/estimator/gamma`` ``{gamma, upsilon}``, ``/controller/bounds``
(every constant) and an ``info`` event listing θ, r, γ, ξ, Υ. Every re-plan only:
``/controller/cost``, ``/controller/solve_time`` (DAQP or IPOPT time of all solves of the update),
``/controller/status``, ``/controller/prediction`` (centre scenario), and
``/controller/uncertainty`` ``{t: [N+1] grid t_k + iδ, centre: [N][n], radius: [N]}``
(the outer ball of ``W_k(t)`` on interval i) with ``what_radius: [N+1]`` (the radius
φ(x_k, iδ) of ``Ŵ_k`` on the grid), ``what_centre`` (σ̂(t_k)), ``xk_norm``, ``theta``;
``/controller/minmax`` ``{scenarios, solves, cost_nominal, cost_scenario_max,
cost_worst_found, violation}`` (violation: largest slack of a softened node constraint,
0 when the robust problem was feasible).
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, NonNegativeFloat, NonNegativeInt, PositiveFloat, model_validator

from rampc_cli.config.base import Strict
from rampc_cli.config.capabilities import Capability as C
from rampc_cli.controllers.nmpc import MpcConfigBase, NmpcController
from rampc_cli.controllers.uncertainty import Bounds, DeltaConstants, PlantConstants, SetPredictor
from rampc_cli.guarantees.ampc import AMPC, MINMAX
from rampc_cli.guarantees.check import Theory
from rampc_cli.interfaces import Command
from rampc_cli.plants.base import Plant
from rampc_cli.solvers.ocp import OcpSpec


class UncertaintyConfig(Strict):
    """Constants of Assumption 1 (2.4)–(2.5) for the scenario's Δ; optional plant overrides."""

    l_delta: NonNegativeFloat = Field(description="l_Δ: ‖Δ(t,x) − Δ(τ,y)‖ ≤ l_Δ‖x − y‖ + l_t|t − τ| (2.4)")
    l_t: NonNegativeFloat = Field(description="l_t [1/s]: Lipschitz constant of Δ in t (2.4)")
    b_delta: NonNegativeFloat = Field(description="b_Δ ≥ ‖Δ(t, 0)‖ (2.5)")
    l_delta_t: NonNegativeFloat = Field(description="l_Δt: ‖∂Δ/∂t‖ ≤ l_Δt‖x‖ + b_Δt (2.5)")
    b_delta_t: NonNegativeFloat = Field(description="b_Δt (2.5)")
    l_delta_x: NonNegativeFloat = Field(description="l_Δx: ‖∂Δ/∂x‖ ≤ l_Δx‖x‖ + b_Δx (2.5)")
    b_delta_x: NonNegativeFloat = Field(description="b_Δx (2.5)")
    l_x: PositiveFloat | None = Field(default=None, description="override the plant's l_x (2.3)")
    l_u: PositiveFloat | None = Field(default=None, description="override the plant's l_u (2.3)")
    X_bar: PositiveFloat | None = Field(default=None, description="override X̄ = max_X ‖x‖")
    F_bar: PositiveFloat | None = Field(default=None, description="override F̄ = max_{X×U} ‖f(x,u)‖")
    U_bar: PositiveFloat | None = Field(default=None, description="override Ū = max_U ‖u‖")

    def constants(self) -> DeltaConstants:
        return DeltaConstants(self.l_delta, self.l_t, self.b_delta, self.l_delta_t,
                              self.b_delta_t, self.l_delta_x, self.b_delta_x)

    def plant_constants(self, plant: Plant) -> PlantConstants:
        return PlantConstants.from_plant(plant, l_x=self.l_x, l_u=self.l_u, X_bar=self.X_bar,
                                         F_bar=self.F_bar, U_bar=self.U_bar)


class MinmaxBase(MpcConfigBase):
    """Fields shared by ``ampc`` and ``minmax``: the uncertainty bounds and the min-max solver."""

    needs: ClassVar[frozenset[C]] = frozenset({C.L_X})  # solver qp: LINEAR (MpcConfigBase)

    uncertainty: UncertaintyConfig = Field(description="constants of Assumption 1 for Δ")
    constraints: Literal["auto", "set", "scenarios", "nominal"] = Field(
        default="auto", description="node constraints for: 'set' every disturbance of the outer "
        "sets (exact tightening, linear plants: the QP path), 'scenarios' every scenario, "
        "'nominal' the centre only; 'auto': 'set' on the QP path, 'scenarios' on the NLP path")
    soft_constraints: PositiveFloat | None = Field(
        default=1e3, description="exact ℓ1 penalty per unit violation of a (tightened) node "
        "constraint, so an infeasible robust problem gives the least violation; null: hard")
    cuts: NonNegativeInt = Field(
        default=2, description="adaptive worst-case scenarios per update (cutting planes, minmax.py)")
    cut_tolerance: PositiveFloat | None = Field(
        default=None, description="add a cut and re-solve only when the worst case found beats the "
        "scenario max by more than this (relative); null: 1e-6 on the QP path, 1e-3 on the NLP path")

    def node_constraints(self, linear: bool) -> str:
        """The resolved ``constraints`` mode (``auto`` → ``set`` on the QP path, else ``scenarios``)."""
        if self.constraints != "auto":
            return self.constraints
        return "set" if self.uses_qp(linear) else "scenarios"

    def plant_problems(self, plant) -> list[str]:
        problems = super().plant_problems(plant)
        if self.constraints == "set" and not self.uses_qp(plant.linear):
            problems.append("[constraints] 'set' (the exact support-function tightening) needs "
                            "the QP path of a linear plant; on the NLP path use 'scenarios' "
                            "(robust for the scenarios only) or 'nominal'")
        return problems

    def build_solver(self, plant: Plant, spec: OcpSpec | None = None):
        spec = spec or self.ocp_spec(plant)
        mode = self.node_constraints(plant.is_linear)
        tol = {} if self.cut_tolerance is None else {"cut_tol": self.cut_tolerance}
        if self.uses_qp(plant.is_linear):
            from rampc_cli.solvers.minmax import MinmaxQP

            if not plant.is_linear:
                raise ValueError(f"[solver] {self.type}: the QP path needs a linear plant; "
                                 f"'{plant.name}' is not linear (use solver: nlp or auto)")
            return MinmaxQP(spec, constraints=mode, cuts=self.cuts, soft=self.soft_constraints, **tol)
        from rampc_cli.solvers.minmax_nlp import MinmaxNLP

        return MinmaxNLP(spec, constraints=mode, cuts=self.cuts, soft=self.soft_constraints,
                         substeps=self.substeps, **tol)

    def build(self, plant: Plant) -> AmpcController:
        return self.compensated(AmpcController(self, plant), plant)


class MinmaxConfig(MinmaxBase):
    """Classic min-max MPC baseline: Problem 2 with W_k(t) ≡ Ω = B(θ) (Yang 2021 §2.2)."""

    type: Literal["minmax"] = "minmax"
    theory: ClassVar[Theory] = MINMAX  # rampc_cli.guarantees.ampc: its check and monitors


class AmpcConfig(MinmaxBase):
    """Adaptive min-max MPC: piecewise-constant estimator + predicted sets W_k(t) (Yang 2021 Ch. 2)."""

    type: Literal["ampc"] = "ampc"
    theory: ClassVar[Theory] = AMPC  # rampc_cli.guarantees.ampc: its check and monitors
    a: PositiveFloat = Field(description="estimator gain a > 0 in (2.8) [1/s]")
    T_s: PositiveFloat = Field(description="estimator sample period T_s in s (T_s ≪ δ); δ/T_s whole")
    estimator: Literal["auto", "exact", "rk4"] = Field(
        default="auto", description="z propagation: exact matrix exponential (linear f) or RK4")

    @model_validator(mode="after")
    def _sample_period(self):
        if self.T_s > self.period:
            raise ValueError(f"[T_s] the estimator period must be ≤ the MPC period δ "
                             f"(got T_s={self.T_s} > δ={self.period})")
        k = self.period / self.T_s
        if abs(k - round(k)) > 1e-9 * max(1.0, k):
            raise ValueError(f"[T_s] δ must be a whole number of estimator periods (δ/T_s = {k:g})")
        return self


class AmpcController(NmpcController):
    """Adaptive (and classic) min-max MPC (a Controller, rampc_cli.interfaces): estimator every T_s, Problem 2 every δ."""

    def __init__(self, cfg: MinmaxBase, plant: Plant):
        super().__init__(cfg, plant)
        # the state a re-plan solves from, given y (None: y itself); the estimator always
        # gets y. Set by rampc_cli.controllers.compensation (delay_compensation: predict).
        self.start_state = None
        from rampc_cli.controllers.estimators import PiecewiseConstantEstimator

        self.adaptive = isinstance(cfg, AmpcConfig)
        dc = cfg.uncertainty.constants()
        pc = cfg.uncertainty.plant_constants(plant)
        if self.adaptive:
            self.bounds = Bounds.compute(dc, pc, cfg.a, cfg.T_s)
            self.T_clock = cfg.T_s
            self.estimator = PiecewiseConstantEstimator(plant, cfg.a, cfg.T_s, cfg.estimator)
        else:
            self.bounds = Bounds.compute(dc, pc, math.nan, math.nan)
            self.T_clock = cfg.period
            self.estimator = None
        self.ratio = int(round(cfg.period / self.T_clock))
        self.sets = SetPredictor(self.bounds, self.N, self.dt, plant.n, self.adaptive)
        self._static_events = self._tube_report()
        self.reset()

    def _tube_report(self) -> list[tuple[str, str]]:
        """Warn once if the robust tube for Ω already empties the box (min-max is then
        infeasible from every state in 'set' mode)."""
        if self.cfg.node_constraints(self.plant.is_linear) != "set":
            return []
        bad = self.solver.empty_tube_nodes(np.full(self.N, self.bounds.theta))
        if not bad:
            return []
        where = ", ".join(f"node {k} x{l + 1} (by {e:.3g})" for k, l, e in bad[:6])
        what = ("so min-max (W ≡ Ω) is infeasible from every state" if not self.adaptive
                else "wherever W_k reaches Ω early enough")
        soft = ("; soft constraints give the least violation there"
                if self.cfg.soft_constraints else "; hard constraints: the solve fails")
        return [("warning", f"the robust tube for Ω exceeds X at {where}: the open-loop robust "
                 f"problem with constraints 'set' is infeasible there, {what}{soft}")]

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        if getattr(self, "estimator", None) is not None:
            self.estimator.reset()
        if hasattr(self, "sets"):
            self.sets.reset()
            self.solver.reset()
        self._i, self._t0, self._u = 0, 0.0, np.zeros(self.plant.m)
        self._warned_violation = bool(getattr(self, "_static_events", [])) and not self.adaptive

    def _first_messages(self, info, events) -> None:
        b = self.bounds
        info["/controller/bounds"] = {k: (v if isinstance(v, bool) else float(v))
                                      for k, v in b.as_dict().items()
                                      if isinstance(v, bool) or math.isfinite(v)}
        if self.adaptive:
            info["/estimator/gamma"] = {"gamma": b.gamma, "upsilon": b.upsilon}
            events.append(("info", b.summary()))
        else:
            p = b.plant
            events.append(("info", f"min-max bounds: W ≡ Ω = B(θ), θ = {b.theta:.6g} "
                           f"(r = {b.r:.6g}, ξ = {b.xi:.6g}; X̄ = {p.X_bar:.6g}, "
                           f"F̄ = {p.F_bar:.6g}, Ū = {p.U_bar:.6g})"))
        events.extend(self._static_events)

    def step(self, t: float, y: np.ndarray) -> Command:
        info: dict = {}
        events: list[tuple[str, str]] = []
        if self._i == 0:
            self._t0 = t
            self._first_messages(info, events)
        sigma_hat = np.zeros(self.plant.n)
        if self.adaptive:
            est = self.estimator.update(t, y, self._u)
            sigma_hat = est.sigma_hat
            info["/estimator/sigma_hat"] = {"sigma_hat": est.sigma_hat.tolist()}
            info["/estimator/x_tilde"] = {"x_tilde": est.x_tilde.tolist()}
        if self._i % self.ratio == 0:
            x0 = y if self.start_state is None else self.start_state(y)  # delay_compensation
            pred = self.sets.predict(t, x0, sigma_hat)
            res, path, ev = self.plan(t, x0, sets=(pred.centres, pred.radii))
            u_seq, x_pred = res.u_seq, res.x_pred
            self._u = u_seq[0] if self.U is None else self.U.clip(u_seq[0])
            info.update({
                "/controller/cost": {"cost": float(res.cost)},
                "/controller/solve_time": {"solve_time": float(res.solve_time)},
                "/controller/status": {"status": res.status, "success": bool(res.success),
                                       "iterations": int(res.iterations), "path": path},
                "/controller/prediction": {"t": (t + self._t_grid).tolist(),
                                           "x": np.asarray(x_pred).tolist(),
                                           "u": np.asarray(u_seq).tolist()},
                "/controller/uncertainty": {
                    "t": (t + self._t_grid).tolist(), "centre": pred.centres.tolist(),
                    "radius": pred.radii.tolist(), "what_radius": pred.what_radius.tolist(),
                    "what_centre": pred.what_centre.tolist(),
                    "xk_norm": float(np.linalg.norm(y)), "theta": self.bounds.theta},
                "/controller/minmax": {k: float(v) for k, v in self.solver.last.items()},
            })
            events += pred.events + ev
            viol = self.solver.last.get("violation", 0.0)
            if res.success and viol > 1e-6 and not self._warned_violation:
                self._warned_violation = True
                events.append(("warning", f"t={t:.3f}s: the robust problem is infeasible; node "
                               f"constraints softened (violation {viol:.3g}; later ones in "
                               f"/controller/minmax.violation)"))
        self._i += 1
        return Command(u=np.array(self._u, float), t_next=self._t0 + self._i * self.T_clock,
                       info=info, events=events)
