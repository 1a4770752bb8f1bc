"""Min-max solver for Problem 2 with the nonlinear prediction model (Yang 2021 §2.2; docs/algorithms.md §2).

The nonlinear twin of :mod:`rampc_cli.solvers.minmax` for ``ampc`` / ``minmax`` on plants
that are not linear. Problem 2 at ``t_k``: ``min_U max_{Δ̂ ∈ W_k} J(U, Δ̂)`` with
``dx̂/dt = f(x̂, u) + Δ̂``. The caller gives one outer ball ``B(c_i, ρ_i) ⊇ W_k(t)`` per
horizon interval ``i`` (:mod:`rampc_cli.controllers.uncertainty`).

**Scenarios** (as the linear solver): the centre ``w_i = c_i``; ``w_i = c_i + ρ_i v`` for
the ``2n²`` unit directions ``v`` of :func:`~rampc_cli.solvers.minmax.unit_directions`,
held along the horizon; and ``cuts`` adaptive ones (below). Every scenario ``j`` has its
own multiple-shooting trajectory ``x^j_0..x^j_N`` (``x^j_0 = x̄``) under the common inputs
``U`` (the open-loop min-max of Problem 2: no recourse), integrated by ``substeps`` RK4
steps per interval (:func:`~rampc_cli.solvers.nlp.rk4_interval`, dynamics and cost
quadrature, O((δ/substeps)⁴)).

**Epigraph NLP** (:class:`~rampc_cli.solvers.scenario_nlp.ScenarioNLP`, IPOPT, built once;
parameters: ``x̄``, every scenario's offsets, the references)::

    min_{U, x^j, s, σ}  s + ρ·1ᵀσ
    s.t.  x^j_{i+1} = Φ(x^j_i, u_i, w^j_i),   J_j(U) ≤ s   (every scenario j),
          u_i ∈ U,   lo_k − σ_k ≤ x^j_k ≤ hi_k + σ_k,   σ ≥ 0

with ``σ`` one slack per node row shared by the scenarios (exact ℓ1 penalty ``ρ``,
``soft``; ``None``: ``σ ≡ 0``, hard). ``constraints: scenarios`` imposes the node rows
for every scenario (robust for those scenarios only, as multi-stage MPC);
``nominal`` for the centre only. The exact support-function tightening (``set``) of the
linear solver has no nonlinear counterpart here and is refused.

**Cuts and the gap.** After a solve, the worst case of the plan ``U*`` over the whole
product of balls is searched from the best scenario by the step
``w_i ← c_i + ρ_i g_i/‖g_i‖`` (``g = ∇_w J`` of the single-shooting cost, CasADi AD),
kept only while ``J`` increases (``J`` is not convex in ``w`` for nonlinear ``f``: a
local ascent, no monotonicity theorem). A worst case beating the scenario max by more than
``cut_tol`` (relative, default 10⁻³: a re-solve is a whole IPOPT solve; on poly2_ampc 10⁻⁶
costs 2.6× the time for 0.04 % of closed-loop cost) is added as a cut and the NLP
re-solved (at most ``cuts`` times). ``cost_worst_found −
cost_scenario_max`` is logged every update: a lower bound on how much the scenario max
underestimates the inner max.

**What is exact, what is approximate.** Approximate: the RK4 prediction, the inner max
(a lower estimate, as for linear plants), the constraints (finite scenarios, at the
nodes) and the optimum itself (IPOPT returns a local solution of a non-convex NLP).
Warm start: the last successful solution (and its multipliers), shifted by the intervals
elapsed.
"""

from __future__ import annotations

import numpy as np

from rampc_cli.config.lazy import lazy
from rampc_cli.interfaces import SolvePath, SolveResult
from rampc_cli.solvers.minmax import (
    ball_sets,
    shifted_directions,
    unit_directions,
    worst_directions,
)
from rampc_cli.solvers.ocp import OcpSpec
from rampc_cli.solvers.scenario_nlp import ScenarioNLP

ca = lazy("casadi")


class MinmaxNLP:
    """Scenario-epigraph NLP of Problem 2 for a nonlinear plant (module docstring)."""

    path = SolvePath.NLP

    def __init__(self, spec: OcpSpec, *, constraints: str = "scenarios", cuts: int = 2,
                 soft: float | None = 1e3, substeps: int = 4, mm_iterations: int = 30,
                 cut_tol: float = 1e-3, options: dict | None = None):
        if constraints not in ("scenarios", "nominal"):
            raise ValueError(f"the nonlinear min-max solver imposes node constraints for "
                             f"'scenarios' or 'nominal' (got {constraints!r}; 'set' needs a linear plant)")
        n, m, N = spec.plant.n, spec.plant.m, spec.N
        self.spec, self.n, self.m, self.N = spec, n, m, N
        self.constraints, self.soft = constraints, None if soft is None else float(soft)
        self.dirs = unit_directions(n)
        self.D = len(self.dirs)
        self.cuts, self.cut_tol = int(cuts), float(cut_tol)
        self.S = 1 + self.D + self.cuts  # scenario 0 = the centre
        self.mm_iterations = int(mm_iterations)
        self.nlp = ScenarioNLP(spec, self.S, objective="max", recourse=False,
                               constrain="all" if constraints == "scenarios" else "first",
                               soft=soft, substeps=substeps, options=options)
        # single-shooting cost of one scenario and its gradient in w (the worst-case search)
        interval, P = self.nlp.interval, self.nlp.P
        x0, xr, ur = ca.SX.sym("x0", n), ca.SX.sym("xr", n), ca.SX.sym("ur", m)
        U1, W1 = ca.SX.sym("U", m, N), ca.SX.sym("w", n, N)
        J, xk, nodes = 0, x0, []
        for i in range(N):
            xk, q = interval(xk, U1[:, i], W1[:, i], xr, ur)
            J += q
            nodes.append(xk)
        if P is not None:
            J += ca.bilin(P, xk - xr, xk - xr)
        self._cost_w = ca.Function("cost_w", [x0, U1, W1, xr, ur], [J, ca.gradient(J, ca.vec(W1))])
        self._nodes = ca.Function("nodes", [x0, U1, W1, xr, ur], [ca.horzcat(*nodes)])
        self.reset()

    def reset(self) -> None:
        """Forget the warm start and the carried worst case (a new run)."""
        self.nlp.reset()
        self._carry = None  # unit directions (N, n) of the last worst case
        self.last: dict = {}

    # ------------------------------------------------------------------ helpers
    def scenario_cost(self, x0, U, W, x_ref=None, u_ref=None) -> tuple[float, np.ndarray]:
        """``(J, ∇_w J (N, n))`` of the plan ``U`` (N, m) under offsets ``W`` (N, n) (RK4)."""
        xr, ur = self._refs(x_ref, u_ref)
        J, g = self._cost_w(x0, np.asarray(U, float).T, np.asarray(W, float).T, xr, ur)
        return float(J), np.asarray(g, float).reshape(self.N, self.n)

    def scenario_nodes(self, x0, U, W, x_ref=None, u_ref=None) -> np.ndarray:
        """Predicted nodes ``x_1..x_N`` (N, n) of the plan ``U`` under offsets ``W`` (RK4)."""
        xr, ur = self._refs(x_ref, u_ref)
        return np.asarray(self._nodes(x0, np.asarray(U, float).T, np.asarray(W, float).T, xr, ur)).T

    def _refs(self, x_ref, u_ref):
        xr = np.zeros(self.n) if x_ref is None else np.asarray(x_ref, float)
        ur = np.zeros(self.m) if u_ref is None else np.asarray(u_ref, float)
        return xr, ur

    def worst_case(self, x0, U, centres, radii, W_start, x_ref=None, u_ref=None):
        """Local max of ``J(U, ·)`` over ``∏ B(c_i, ρ_i)`` from ``W_start`` (module docstring)."""
        rad = np.maximum(radii, 0.0)[:, None]
        W = np.asarray(W_start, float).copy()
        J, g = self.scenario_cost(x0, U, W, x_ref, u_ref)
        for _ in range(self.mm_iterations):
            nrm = np.linalg.norm(g, axis=1, keepdims=True)
            Wn = centres + rad * g / np.maximum(nrm, 1e-300)
            Jn, gn = self.scenario_cost(x0, U, Wn, x_ref, u_ref)
            if Jn <= J * (1 + 1e-10) + 1e-12:
                break
            W, J, g = Wn, Jn, gn
        return W, J

    # ------------------------------------------------------------------ solve
    def solve(self, x0, *, x_ref=None, u_ref=None, w=None, x_bounds=None, warm=None,
              sets=None, shift: int = 1) -> SolveResult:
        """``sets=(centres (N, n), radii (N,))``; without it, the nominal problem with ``w``.
        ``warm`` is ignored: the solver warm-starts every scenario from its own last solution."""
        N, n, S, D = self.N, self.n, self.S, self.D
        x0 = np.asarray(x0, float).reshape(n)
        centres, radii = ball_sets(sets, w, N, n)
        xr, ur = self._refs(x_ref, u_ref)
        uncertain = bool(np.any(radii > 0))
        W = np.repeat(centres[None], S, 0)  # (S, N, n); unused slots duplicate the centre
        used = np.zeros(S, bool)
        used[0] = True
        if uncertain:
            W[1:1 + D] += radii[None, :, None] * self.dirs[:, None, :]
            used[1:1 + D] = True
            if self._carry is not None and self.cuts > 0:
                v = shifted_directions(self._carry, shift)
                W[1 + D] = centres + radii[:, None] * v
                used[1 + D] = True
        guess = self.nlp.guess(x0)
        t_solve, n_solves, worst_W, worst_J, iters = 0.0, 0, None, None, 0
        while True:
            r = self.nlp.solve(x0, W, xr, ur, guess, x_bounds)
            t_solve += r.solve_time
            n_solves += 1
            iters += r.iterations
            z, success = r.z, r.success
            U = self.nlp.inputs(z)[0]
            s = self.nlp.epigraph_value(z)
            if not success or not uncertain:
                break
            # worst case of U* over the whole product of balls, from the best scenario
            costs = [self.scenario_cost(x0, U, W[j], xr, ur)[0] for j in range(S)]
            scen_max = max(costs)
            worst_W, worst_J = self.worst_case(x0, U, centres, radii, W[int(np.argmax(costs))], xr, ur)
            free = [j for j in range(1 + D, S) if not used[j]]
            if worst_J <= scen_max + self.cut_tol * (1.0 + abs(scen_max)) or not free:
                break
            W[free[0]] = worst_W
            used[free[0]] = True
            guess = self.nlp.with_states(z, free[0], self.nlp.states(z, 0))
        J0 = self.scenario_cost(x0, U, W[0], xr, ur)[0]
        if not uncertain:
            worst_J = J0
        elif success and worst_W is not None:
            self._carry = worst_directions(worst_W, centres, radii)
        violation = self.nlp.largest_slack(z) if success else 0.0
        self.scenario_offsets = W[used].copy()  # (scenarios, N, n) of the last solve, cuts included
        x_pred = self.nlp.states(z, 0)
        self.last = {"scenarios": int(used.sum()), "solves": n_solves,
                     "cost_nominal": J0, "cost_scenario_max": s,
                     "cost_worst_found": float(worst_J) if worst_J is not None else float("nan"),
                     "violation": violation}
        return SolveResult(
            u_seq=U, x_pred=x_pred, cost=s, success=success, status=r.status,
            iterations=iters, solve_time=t_solve, path=self.path, extra=dict(self.last))

