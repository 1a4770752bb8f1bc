"""One multiple-shooting NLP over a set of disturbance scenarios (nonlinear plants; IPOPT).

The core of :mod:`rampc_cli.solvers.minmax_nlp` (min-max MPC, Problem 2 of Yang 2021 §2.2)
and :mod:`rampc_cli.solvers.multistage_nlp` (multi-stage MPC, Lucia et al. 2013). Scenario
``j`` (``j = 0..S−1``) sees the offsets ``w^j_0..w^j_{N−1}`` held on the δ-intervals (a
solve-time parameter) and has its own trajectory ``x^j_0 = x̄, x^j_1..x^j_N``, each interval
integrated by ``substeps`` RK4 steps of ``(ẋ, q̇) = (f(x, u) + w, ℓ(x, u))``
(:func:`~rampc_cli.solvers.nlp.rk4_interval`; ``J_j = Σ q + V_f``). Inputs:

- ``recourse=False`` (min-max): one input sequence ``U`` for every scenario (open loop);
- ``recourse=True`` (multi-stage, robust horizon 1): ``U^j`` per scenario with the
  non-anticipativity constraint ``u^j_0 = u^0_0``.

Objective: ``objective="max"``: ``s`` with ``J_j ≤ s`` for every j (epigraph);
``"mean"``: ``(1/S) Σ_j J_j``; both ``+ ρ·1ᵀσ``. Node constraints
``lo_k − σ_k ≤ x^j_k ≤ hi_k + σ_k`` for every scenario (``constrain="all"``) or scenario 0
only (``"first"``), ``σ ≥ 0`` one slack per node row shared by the scenarios (exact ℓ1
penalty ``ρ = soft``; ``None``: ``σ ≡ 0``, hard). ``u ∈ U`` as bounds.

Built once, as MX over one mapped interval function, expanded to SX when the expanded
graph stays small (:data:`EXPAND_NODES`). IPOPT is warm-started from the last successful
solution (shifted by the updates elapsed) and its multipliers; a failed solve is retried
once with IPOPT's default initialisation (a twin solver built on first need).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from rampc_cli.config.lazy import lazy
from rampc_cli.interfaces import SolveStats
from rampc_cli.solvers import memo
from rampc_cli.solvers.nlp import ipopt_options, rk4_interval
from rampc_cli.solvers.ocp import OcpSpec

ca = lazy("casadi")

#: expand the NLP to SX (about 2–3× faster evaluations) up to this many nodes of the
#: expanded graph; beyond, its derivatives take long to build (two-link arm, 35 scenarios ×
#: 15 intervals: 8·10⁵ nodes, 37 s) and the MX form (built in < 1 s) is used
EXPAND_NODES = 100_000
#: IPOPT warm-started from the last multipliers: on poly2_ampc 7 iterations per update
#: against 15 and 0.51× the time of a primal-only warm start (benchmarks/bench_minmax_nlp.py);
#: 60 iterations, then the cold retry
WARM_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4, "ipopt.max_iter": 60}


@dataclass(slots=True, kw_only=True, eq=False)
class ScenarioSolve(SolveStats):
    """One solve of :class:`ScenarioNLP`: its decision vector ``z`` (layout: :meth:`ScenarioNLP.inputs`,
    :meth:`~ScenarioNLP.states`)."""

    z: np.ndarray


class ScenarioNLP:
    """The scenario NLP of the module docstring for ``S`` scenarios."""

    def __init__(self, spec: OcpSpec, S: int, *, objective: str = "max", recourse: bool = False,
                 constrain: str = "all", soft: float | None = 1e3, substeps: int = 4,
                 options: dict | None = None):
        plant = spec.plant
        n, m, N = plant.n, plant.m, spec.N
        self.spec, self.n, self.m, self.N, self.S = spec, n, m, N, int(S)
        self.recourse, self.soft = bool(recourse), None if soft is None else float(soft)
        Q, R = ca.DM(spec.Q), ca.DM(spec.R)

        def stage(x, u, xr, ur):
            return ca.bilin(Q, x - xr, x - xr) + ca.bilin(R, u - ur, u - ur)

        self.interval = interval = rk4_interval(plant.f, n, m, spec.dt, substeps, stage)
        self.P = None if spec.P is None else ca.DM(spec.P)
        S = self.S
        Su = S if recourse else 1
        x0, xr, ur = ca.MX.sym("x0", n), ca.MX.sym("xr", n), ca.MX.sym("ur", m)
        Wp = ca.MX.sym("W", n, N * S)  # scenario j: columns j N .. (j+1) N − 1
        Uv = ca.MX.sym("U", m, N * Su)  # scenario j (recourse): columns j N .. (j+1) N − 1
        Xv = ca.MX.sym("X", n, (N + 1) * S)  # scenario j: columns j (N+1) .. (j+1)(N+1) − 1
        s = ca.MX.sym("s")
        sig = ca.MX.sym("sigma", n, N)
        heads = [j * (N + 1) + i for j in range(S) for i in range(N)]
        tails = [j * (N + 1) + i + 1 for j in range(S) for i in range(N)]
        Uall = Uv if recourse else ca.repmat(Uv, 1, S)
        xn, q = interval.map(N * S)(Xv[:, heads], Uall, Wp, ca.repmat(xr, 1, N * S),
                                    ca.repmat(ur, 1, N * S))
        g = [Xv[:, [j * (N + 1) for j in range(S)]] - ca.repmat(x0, 1, S), xn - Xv[:, tails]]
        self.n_eq = n * S * (N + 1)
        if recourse and S > 1:  # non-anticipativity u^j_0 = u^0_0
            g.append(Uv[:, [j * N for j in range(1, S)]] - ca.repmat(Uv[:, 0], 1, S - 1))
            self.n_eq += m * (S - 1)
        Jsc = ca.sum2(ca.reshape(q, N, S).T)  # (S, 1): the stage integrals of each scenario
        if self.P is not None:
            last = Xv[:, [j * (N + 1) + N for j in range(S)]] - ca.repmat(xr, 1, S)
            Jsc = Jsc + ca.sum1(last * ca.mtimes(self.P, last)).T
        self.epigraph = objective == "max"
        if self.epigraph:
            g.append(Jsc - s)
            f = s
        else:
            f = ca.sum1(Jsc) / S
        blocks = range(S) if constrain == "all" else range(1)
        self.blocks = len(blocks)
        nodes = [j * (N + 1) + i + 1 for j in blocks for i in range(N)]
        sig_rep = ca.repmat(sig, 1, self.blocks)
        g += [Xv[:, nodes] - sig_rep, Xv[:, nodes] + sig_rep]
        z = ca.vertcat(ca.vec(Uv), ca.vec(Xv), s, ca.vec(sig))
        p = ca.vertcat(x0, ca.vec(Wp), xr, ur)
        expand = interval.n_nodes() * N * S <= EXPAND_NODES
        self._nlp = {"x": z, "p": p, "f": f + (self.soft or 0.0) * ca.sum1(ca.vec(sig)),
                     "g": ca.vertcat(*[ca.vec(e) for e in g])}
        self._options = {**ipopt_options(), "expand": expand, **(options or {})}
        self.solver = memo.nlpsol("scenario_nlp", "ipopt", self._nlp, {**self._options, **WARM_OPTIONS})
        self._cold = None  # the cold-start twin, built at the first failed warm solve
        self.costs = ca.Function("costs", [z, p], [Jsc])
        # layout of z
        self.nu, self.nX = N * m * Su, n * (N + 1)
        self.i_s = self.nu + S * self.nX
        self.nz = self.i_s + 1 + N * n
        ulo = spec.U.lower if spec.U is not None else np.full(m, -np.inf)
        uhi = spec.U.upper if spec.U is not None else np.full(m, np.inf)
        s_lo, s_hi = (-np.inf, np.inf) if self.epigraph else (0.0, 0.0)
        self.lbx = np.concatenate([np.tile(ulo, N * Su), np.full(S * self.nX, -np.inf), [s_lo],
                                   np.zeros(N * n)])
        self.ubx = np.concatenate([np.tile(uhi, N * Su), np.full(S * self.nX, np.inf), [s_hi],
                                   np.full(N * n, np.inf if self.soft is not None else 0.0)])
        self.x_lo, self.x_hi = spec.node_bounds()
        self.reset()

    def reset(self) -> None:
        """Forget the warm start (a new run)."""
        self._z, self._lam, self._age = None, None, 0

    # ------------------------------------------------------------------ layout
    def inputs(self, z) -> np.ndarray:
        """``(S or 1, N, m)``: each scenario's inputs (one sequence without recourse)."""
        return np.asarray(z[:self.nu]).reshape(-1, self.N, self.m)

    def states(self, z, j: int) -> np.ndarray:
        """``(N+1, n)``: scenario j's shooting nodes."""
        return np.asarray(z[self.nu + j * self.nX:self.nu + (j + 1) * self.nX]).reshape(self.N + 1, self.n)

    def epigraph_value(self, z) -> float:
        return float(z[self.i_s])

    def largest_slack(self, z) -> float:
        return max(float(np.max(z[self.i_s + 1:], initial=0.0)), 0.0) if self.soft is not None else 0.0

    def scenario_costs(self, z, x0, W, xr, ur) -> np.ndarray:
        return np.asarray(self.costs(z, self.params(x0, W, xr, ur)), float).reshape(-1)

    def params(self, x0, W, xr, ur) -> np.ndarray:
        # (S, N, n) in C order is vec of the n × (N S) parameter (column-major)
        return np.concatenate([x0, np.ascontiguousarray(W, float).reshape(-1), xr, ur])

    def with_states(self, z, j: int, X) -> np.ndarray:
        """``z`` with scenario j's nodes replaced (e.g. a new scenario's first guess)."""
        z = np.array(z, float)
        z[self.nu + j * self.nX:self.nu + (j + 1) * self.nX] = np.asarray(X, float).reshape(-1)
        return z

    # ------------------------------------------------------------------ solving
    def guess(self, x0) -> np.ndarray:
        """The last successful solution shifted by the updates since (call once an update),
        or every node at ``x0`` and zero inputs."""
        N = self.N
        if self._z is None:
            z = np.zeros(self.nz)
            z[self.nu:self.i_s] = np.tile(x0, (N + 1) * self.S)
            return z
        self._age += 1
        k = min(self._age, N)
        z = self._z.copy()
        U = z[:self.nu].reshape(-1, N, self.m)
        z[:self.nu] = np.concatenate([U[:, k:], np.repeat(U[:, -1:], k, 1)], axis=1).reshape(-1)
        for j in range(self.S):
            X = self.states(z, j)
            z = self.with_states(z, j, np.vstack([X[k:], np.repeat(X[-1:], k, 0)]))
        z[self.i_s + 1:] = 0.0
        return z

    def solve(self, x0, W, xr, ur, guess, x_bounds=None) -> ScenarioSolve:
        """One IPOPT solve for the offsets ``W`` (S, N, n) from ``guess``; a success becomes
        the next warm start."""
        N, n, B = self.N, self.n, self.blocks
        lo, hi = (self.x_lo, self.x_hi) if x_bounds is None else x_bounds
        lo, hi = np.asarray(lo, float).reshape(-1), np.asarray(hi, float).reshape(-1)
        n_epi = self.S if self.epigraph else 0
        lbg = np.concatenate([np.zeros(self.n_eq), np.full(n_epi, -np.inf), np.full(B * N * n, -np.inf),
                              np.tile(lo, B)])
        ubg = np.concatenate([np.zeros(self.n_eq), np.zeros(n_epi), np.tile(hi, B),
                              np.full(B * N * n, np.inf)])
        p = self.params(x0, W, xr, ur)
        kw = {} if self._lam is None else {"lam_x0": self._lam[0], "lam_g0": self._lam[1]}
        t0 = time.perf_counter()
        sol = self.solver(x0=guess, p=p, lbx=self.lbx, ubx=self.ubx, lbg=lbg, ubg=ubg, **kw)
        stats = self.solver.stats()
        iters = int(stats.get("iter_count", 0))
        if not stats["success"]:  # the warm options (small μ, 60 iterations) or stale multipliers
            if self._cold is None:
                self._cold = memo.nlpsol("scenario_nlp_cold", "ipopt", self._nlp, self._options)
            sol = self._cold(x0=guess, p=p, lbx=self.lbx, ubx=self.ubx, lbg=lbg, ubg=ubg)
            stats = self._cold.stats()
            iters += int(stats.get("iter_count", 0))
        dt = time.perf_counter() - t0
        z = np.asarray(sol["x"], float).reshape(-1)
        ok = bool(stats["success"])
        if ok:
            self._z, self._age = z, 0
            self._lam = (np.asarray(sol["lam_x"]).reshape(-1), np.asarray(sol["lam_g"]).reshape(-1))
        return ScenarioSolve(z=z, success=ok, status=str(stats["return_status"]), iterations=iters,
                             solve_time=dt)
