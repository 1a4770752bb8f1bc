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

**Epigraph NLP** (IPOPT, built once; parameters: ``x̄``, every scenario's offsets, the
references)::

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
local ascent, no monotonicity theorem). A worst case beating the scenario max is added as
a cut and the NLP re-solved (at most ``cuts`` times). ``cost_worst_found −
cost_scenario_max`` is logged every update: a lower bound on how much the scenario max
underestimates the inner max.

**What is exact, what is approximate.** Approximate: the RK4 prediction, the inner max
(a lower estimate, as for linear plants), the constraints (finite scenarios, at the
nodes) and the optimum itself (IPOPT returns a local solution of a non-convex NLP).
Warm start: the last successful solution, shifted by the intervals elapsed.
"""

from __future__ import annotations

import time

import numpy as np

from rampc_cli.lazy import lazy
from rampc_cli.solvers.minmax import unit_directions
from rampc_cli.solvers.nlp import ipopt_options, rk4_interval
from rampc_cli.solvers.ocp import OcpSpec, SolveResult

ca = lazy("casadi")

#: IPOPT warm-started from the last solution's multipliers (about half the iterations of
#: a primal-only warm start here, benchmarks/bench_minmax_nlp.py)
#: expand the NLP to SX (about 2–3× faster evaluations) up to this many nodes of the
#: expanded graph; beyond, its derivatives take minutes to build (two-link arm: 8·10⁵ nodes,
#: 37 s) and the MX form (built in < 1 s) is used
EXPAND_NODES = 100_000
WARM_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4, "ipopt.max_iter": 60}


class MinmaxNLP:
    """Scenario-epigraph NLP of Problem 2 for a nonlinear plant (module docstring)."""

    path = "nlp"

    def __init__(self, spec: OcpSpec, *, constraints: str = "scenarios", cuts: int = 2,
                 soft: float | None = 1e3, substeps: int = 4, mm_iterations: int = 30,
                 options: dict | None = None):
        if constraints not in ("scenarios", "nominal"):
            raise ValueError(f"the nonlinear min-max solver imposes node constraints for "
                             f"'scenarios' or 'nominal' (got {constraints!r}; 'set' needs a linear plant)")
        plant = spec.plant
        n, m, N = plant.n, plant.m, spec.N
        self.spec, self.n, self.m, self.N = spec, n, m, N
        self.constraints, self.soft = constraints, None if soft is None else float(soft)
        self.dirs = unit_directions(n)
        self.D = len(self.dirs)
        self.cuts = int(cuts)
        self.S = 1 + self.D + self.cuts  # scenario 0 = the centre
        self.mm_iterations = int(mm_iterations)
        Q, R = ca.DM(spec.Q), ca.DM(spec.R)

        def stage(x, u, xr, ur):
            return ca.bilin(Q, x - xr, x - xr) + ca.bilin(R, u - ur, u - ur)

        interval = rk4_interval(plant.f, n, m, spec.dt, substeps, stage)
        P = None if spec.P is None else ca.DM(spec.P)

        def rollout(x0, U, W, xr, ur):
            """Single-shooting cost and nodes of one scenario."""
            J, xk, nodes = 0, x0, []
            for i in range(N):
                xk, q = interval(xk, U[:, i], W[:, i], xr, ur)
                J += q
                nodes.append(xk)
            if P is not None:
                J += ca.bilin(P, xk - xr, xk - xr)
            return J, nodes

        S = self.S
        # MX over one mapped interval function, expanded to SX when small (EXPAND_NODES)
        x0, xr, ur = ca.MX.sym("x0", n), ca.MX.sym("xr", n), ca.MX.sym("ur", m)
        Wp = ca.MX.sym("W", n, N * S)  # scenario j: columns j N .. (j+1) N − 1
        Uv = ca.MX.sym("U", m, N)
        Xv = ca.MX.sym("X", n, (N + 1) * S)  # scenario j: columns j (N+1) .. (j+1)(N+1) − 1
        s = ca.MX.sym("s")
        sig = ca.MX.sym("sigma", n, N)
        heads = [j * (N + 1) + i for j in range(S) for i in range(N)]
        tails = [j * (N + 1) + i + 1 for j in range(S) for i in range(N)]
        xn, q = interval.map(N * S)(Xv[:, heads], ca.repmat(Uv, 1, S), Wp, ca.repmat(xr, 1, N * S),
                                    ca.repmat(ur, 1, N * S))
        g_dyn = [Xv[:, [j * (N + 1) for j in range(S)]] - ca.repmat(x0, 1, S), xn - Xv[:, tails]]
        Jsc = ca.sum2(ca.reshape(q, N, S).T)  # (S, 1): the stage integrals of each scenario
        if P is not None:
            last = Xv[:, [j * (N + 1) + N for j in range(S)]] - ca.repmat(xr, 1, S)
            Jsc = Jsc + ca.sum1(last * ca.mtimes(P, last)).T
        g_epi = [Jsc - s]
        blocks = range(S) if constraints == "scenarios" else range(1)
        nodes = [j * (N + 1) + i + 1 for j in blocks for i in range(N)]
        sig_rep = ca.repmat(sig, 1, len(blocks))
        g_up, g_lo = [ca.vec(Xv[:, nodes] - sig_rep)], [ca.vec(Xv[:, nodes] + sig_rep)]
        self.rows_blocks = len(blocks)
        z = ca.vertcat(ca.vec(Uv), ca.vec(Xv), s, ca.vec(sig))
        p = ca.vertcat(x0, ca.vec(Wp), xr, ur)
        g = ca.vertcat(*[ca.vec(e) for e in g_dyn + g_epi + g_up + g_lo])
        expand = interval.n_nodes() * N * S <= EXPAND_NODES
        self._nlp = {"x": z, "p": p, "f": s + (self.soft or 0.0) * ca.sum1(ca.vec(sig)), "g": g}
        self._options = {**ipopt_options(), "expand": expand, **(options or {})}
        self.solver = ca.nlpsol("minmax", "ipopt", self._nlp, {**self._options, **WARM_OPTIONS})
        self._cold = None  # a cold-start twin, built at the first failed warm solve
        # single-shooting cost of one scenario and its gradient in w (the worst-case search)
        x0, xr, ur = ca.SX.sym("x0", n), ca.SX.sym("xr", n), ca.SX.sym("ur", m)
        U1, W1 = ca.SX.sym("U", m, N), ca.SX.sym("w", n, N)
        J1, nodes = rollout(x0, U1, W1, xr, ur)
        self._cost_w = ca.Function("cost_w", [x0, U1, W1, xr, ur], [J1, ca.gradient(J1, ca.vec(W1))])
        self._nodes = ca.Function("nodes", [x0, U1, W1, xr, ur], [ca.horzcat(*nodes)])
        # layout of z and g
        self.nu, self.nX = N * m, n * (N + 1)
        self.i_s = self.nu + S * self.nX
        self.n_dyn = S * n * (N + 1)
        self.nz = self.i_s + 1 + N * n
        lo, hi = spec.node_bounds()
        self.x_lo, self.x_hi = lo, hi
        ulo = spec.U.lower if spec.U is not None else np.full(m, -np.inf)
        uhi = spec.U.upper if spec.U is not None else np.full(m, np.inf)
        self.lbx = np.concatenate([np.tile(ulo, N), np.full(S * self.nX + 1, -np.inf), np.zeros(N * n)])
        self.ubx = np.concatenate([np.tile(uhi, N), np.full(S * self.nX + 1, np.inf),
                                   np.full(N * n, np.inf if self.soft is not None else 0.0)])
        self._z = None  # last successful solution
        self._lam = None
        self._age = 0  # solves since it
        self._carry = None  # unit directions (N, n) of the last worst case
        self.last: dict = {}

    def reset(self) -> None:
        """Forget the warm start and the carried worst case (a new run)."""
        self._z, self._lam, self._age, self._carry = None, None, 0, None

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

    def _guess(self, x0) -> np.ndarray:
        N, n, m = self.N, self.n, self.m
        if self._z is None:
            z = np.zeros(self.nz)
            z[self.nu:self.i_s] = np.tile(x0, (N + 1) * self.S)
            return z
        k = min(self._age, N)
        z = self._z.copy()
        U = z[:self.nu].reshape(N, m)
        z[:self.nu] = np.vstack([U[k:], np.repeat(U[-1:], k, 0)]).reshape(-1)
        for j in range(self.S):
            sl = slice(self.nu + j * self.nX, self.nu + (j + 1) * self.nX)
            X = z[sl].reshape(N + 1, n)
            z[sl] = np.vstack([X[k:], np.repeat(X[-1:], k, 0)]).reshape(-1)
        z[self.i_s + 1:] = 0.0
        return z

    def _ipopt(self, guess, p, lbg, ubg):
        """IPOPT warm-started from the last multipliers; on failure once more from a cold start."""
        kw = {} if self._lam is None else {"lam_x0": self._lam[0], "lam_g0": self._lam[1]}
        sol = self.solver(x0=guess, p=p, lbx=self.lbx, ubx=self.ubx, lbg=lbg, ubg=ubg, **kw)
        stats = self.solver.stats()
        if not stats["success"] and kw:
            if self._cold is None:
                self._cold = ca.nlpsol("minmax_cold", "ipopt", self._nlp, self._options)
            sol = self._cold(x0=guess, p=p, lbx=self.lbx, ubx=self.ubx, lbg=lbg, ubg=ubg)
            retry = self._cold.stats()
            retry["iter_count"] = stats.get("iter_count", 0) + retry.get("iter_count", 0)
            stats = retry
        return sol, stats

    # ------------------------------------------------------------------ solve
    def solve(self, x0, *, x_ref=None, u_ref=None, w=None, x_bounds=None, warm=None,
              sets=None, shift: int = 1) -> SolveResult:
        """``sets=(centres (N, n), radii (N,))``; without it, the nominal problem with ``w``.
        ``warm`` is ignored: the solver warm-starts every scenario from its own last solution."""
        N, n, S, D = self.N, self.n, self.S, self.D
        x0 = np.asarray(x0, float).reshape(n)
        if sets is None:
            centres = np.zeros((N, n)) if w is None else np.asarray(w, float).reshape(N, n)
            radii = np.zeros(N)
        else:
            centres = np.asarray(sets[0], float).reshape(N, n)
            radii = np.asarray(sets[1], float).reshape(N)
        xr, ur = self._refs(x_ref, u_ref)
        lo, hi = (self.x_lo, self.x_hi) if x_bounds is None else (np.asarray(b, float) for b in x_bounds)
        B = self.rows_blocks
        lbg = np.concatenate([np.zeros(self.n_dyn), np.full(S, -np.inf),
                              np.full(B * N * n, -np.inf), np.tile(np.asarray(lo).reshape(-1), B)])
        ubg = np.concatenate([np.zeros(self.n_dyn), np.zeros(S),
                              np.tile(np.asarray(hi).reshape(-1), B), np.full(B * N * n, np.inf)])
        uncertain = bool(np.any(radii > 0))
        W = np.repeat(centres[None], S, 0)  # (S, N, n); unused slots duplicate the centre
        used = np.zeros(S, bool)
        used[0] = True
        if uncertain:
            W[1:1 + D] += radii[None, :, None] * self.dirs[:, None, :]
            used[1:1 + D] = True
            if self._carry is not None and self.cuts > 0:
                v = self._carry
                v = np.vstack([v[shift:], np.repeat(v[-1:], min(shift, N), 0)])[:N]
                W[1 + D] = centres + radii[:, None] * v
                used[1 + D] = True
        guess = self._guess(x0)
        t_solve, n_solves, worst_W, worst_J, iters = 0.0, 0, None, None, 0
        while True:
            p = np.concatenate([x0, _pack(W), xr, ur])
            t0 = time.perf_counter()
            sol, stats = self._ipopt(guess, p, lbg, ubg)
            t_solve += time.perf_counter() - t0
            n_solves += 1
            iters += int(stats.get("iter_count", 0))
            z = np.asarray(sol["x"], float).reshape(-1)
            success = bool(stats["success"])
            if success:
                self._lam = (np.asarray(sol["lam_x"]).reshape(-1), np.asarray(sol["lam_g"]).reshape(-1))
            U = z[:self.nu].reshape(N, self.m)
            s = float(z[self.i_s])
            if not success or not uncertain:
                break
            # worst case of U* over the whole product of balls, from the best scenario
            costs = [self.scenario_cost(x0, U, W[j], xr, ur)[0] for j in range(S)]
            scen_max = max(costs)
            worst_W, worst_J = self.worst_case(x0, U, centres, radii, W[int(np.argmax(costs))], xr, ur)
            free = [j for j in range(1 + D, S) if not used[j]]
            if worst_J <= scen_max + 1e-6 * (1.0 + abs(scen_max)) or not free:
                break
            W[free[0]] = worst_W
            used[free[0]] = True
            guess = z.copy()
            X0 = z[self.nu:self.nu + self.nX]
            sl = slice(self.nu + free[0] * self.nX, self.nu + (free[0] + 1) * self.nX)
            guess[sl] = X0
        J0 = self.scenario_cost(x0, U, W[0], xr, ur)[0]
        if not uncertain:
            worst_J = J0
        elif success and worst_W is not None:
            v = np.zeros((N, n))
            ok = radii > 0
            v[ok] = (worst_W - centres)[ok] / radii[ok, None]
            self._carry = v
        if success:
            self._z, self._age = z, 1
        else:
            self._age += 1
        violation = max(float(z[self.i_s + 1:].max()), 0.0) if self.soft is not None and success else 0.0
        self.scenario_offsets = W[used].copy()  # (scenarios, N, n) of the last solve, cuts included
        x_pred = z[self.nu:self.nu + self.nX].reshape(N + 1, n)
        self.last = {"scenarios": int(used.sum()), "solves": n_solves,
                     "cost_nominal": J0, "cost_scenario_max": s,
                     "cost_worst_found": float(worst_J) if worst_J is not None else float("nan"),
                     "violation": violation}
        return SolveResult(
            u_seq=U, x_pred=x_pred, cost=s, success=success, status=str(stats["return_status"]),
            iterations=iters, solve_time=t_solve, path=self.path, extra=dict(self.last))


def _pack(W: np.ndarray) -> np.ndarray:
    """Scenario offsets (S, N, n) as ``vec`` of the ``n × (N S)`` parameter (column-major)."""
    return np.ascontiguousarray(W).reshape(-1)
