"""Min-max solver for Problem 2 (Yang 2021 §2.2; docs/algorithms.md §2), shared by ``ampc`` and ``minmax``.

Problem 2 at ``t_k``: ``min_U max_{Δ̂(t) ∈ W_k(t)} J(U, Δ̂)`` s.t. the predicted state is in
``X`` at the nodes (and ``X_f`` at the end) for the disturbances considered, ``U`` held on
the δ-intervals. The caller gives, per horizon interval ``i``, a ball
``B(c_i, ρ_i) ⊇ W_k(t)`` for all ``t`` of the interval (:mod:`rampc_cli.controllers.uncertainty`).

**Linear plants: one convex QP (DAQP) per update.** In the condensed QP of
:mod:`rampc_cli.solvers.qp`, ``J = ½UᵀHU + pᵀFᵀU + ½pᵀYp`` with
``p = [x̄; w_0..w_{N−1}; x_r; u_r]``: a disturbance scenario ``j`` (a sequence ``w^j`` of
offsets held on the intervals) changes only ``p``; ``H`` is the same for all of them.
With ``p_j = p_0 + Δp_j`` (``p_0``: the centre scenario ``w_i = c_i``),
``J_j(U) = J_0(U) + (FΔp_j)ᵀU + Δc_j``, ``Δc_j = Δp_jᵀYp_0 + ½Δp_jᵀYΔp_j``, so
``max_j J_j = J_0 + max_j(…)`` and the epigraph form

    min_{U, s, σ}  ½UᵀHU + (Fp_0)ᵀU + s + ½ε s² + ρ·1ᵀσ + ½ε_σ‖σ‖²
    s.t.           s ≥ (FΔp_j)ᵀU + Δc_j  (every scenario j ≠ 0),  s ≥ 0  (j = 0),
                   U ∈ 𝒰,  node constraints (below) relaxed by σ ≥ 0

is one strictly convex QP. ``ε = 10⁻⁶`` makes the Hessian definite for DAQP (it changes
the weight of ``s`` by the relative amount ``ε s*``). Built once; each solve updates the
linear term, the epigraph rows and the bounds and re-solves in DAQP's warm workspace.

**Scenarios.** The centre; ``w_i = c_i + ρ_i v`` held along the horizon for the ``2n²``
directions ``v ∈ {±e_l, ±(e_l ± e_m)/√2}`` (8 at 45° for n = 2); and ``cuts`` adaptive
ones: after a solve the worst case of the plan ``U*`` over the whole product of balls is
searched by minorise–maximise ascent (``J`` is convex in ``w``: the step
``w_i ← c_i + ρ_i g_i/‖g_i‖``, ``g = ∇_w J``, never decreases ``J``; a local max, with
directions that may change from interval to interval); if it beats the scenario max it is
added and the QP re-solved (a cutting plane). The last worst case, shifted by one
interval, seeds the next update.

**State constraints** (``constraints:``), at the nodes:

- ``set``: robust for EVERY disturbance of the outer balls, time-varying ones inside an
  interval included. For ``‖d(s) − c_i‖ ≤ ρ_i`` on interval ``i`` the largest deviation of
  state ``l`` at node ``k`` from the centre prediction is ``Σ_{i<k} ρ_i β_{k−1−i,l}``,
  ``β_{j,l} = ∫_{jδ}^{(j+1)δ} ‖e^{Aᵀτ} e_l‖ dτ`` (support function of the reachable set,
  attained by ``d(s) = c_i + ρ_i e^{Aᵀ(t_k−s)}e_l/‖·‖``; 16-point Gauss–Legendre per
  interval, round-off accurate for this analytic integrand). The centre prediction is
  constrained to the box shrunk by it. ``β`` is ≥ the norm of the matching block of ``E``
  of :class:`~rampc_cli.solvers.qp.CondensedQP`, the tightening for offsets held per interval.
- ``scenarios``: ``x ∈ X`` for every scenario of the set, cuts included (robust for those
  scenarios only, as multi-stage MPC).
- ``nominal``: for the centre prediction only (robustness in the cost alone).

**Softening** (``soft = ρ``, default 10³; ``None`` = hard): a slack ``σ ≥ 0`` per
constrained node row with the exact ℓ1 penalty ``ρ``. A solution with ``σ = 0`` is the
solution of the hard problem (the softened problem is a relaxation that agrees with it
on ``σ = 0``), and for ``ρ`` above the hard problem's multipliers the softened QP returns
it whenever the hard problem is feasible. The open-loop robust problem is often NOT
feasible: e.g. for Ω = B(√2) on the aircraft the tube of ``x1`` at the last node is 2.08
> 2, so min-max with ``set`` constraints has no solution from any state
(:meth:`MinmaxQP.empty_tube_nodes`); softened, it gives the least (ρ-weighted) violation
there and stays robust elsewhere. ``violation = max σ`` is reported every solve.

**What is exact, what is approximate.** Exact: the sampled-data dynamics and each
scenario's cost integral (Van Loan), and in ``set`` mode the node constraints for every
disturbance of the outer balls (hence of ``W_k(t)``) whenever ``violation = 0``.
Approximate: the inner maximisation of the cost. The optimum is the max over a finite set
of piecewise-constant scenarios plus cuts: a LOWER bound on ``max_{Δ̂ ∈ W_k} J`` (the
true inner max over a product of balls of a convex function is a non-concave problem).
Each update logs that scenario max and the worst case found for the plan; their
difference is a lower bound on the underestimate (zero is not a certificate).
Constraints hold at the nodes only, not between them.
"""

from __future__ import annotations

import itertools
import time

import numpy as np
import scipy.linalg as sla

from rampc_cli.interfaces import SolvePath, SolveResult
from rampc_cli.solvers.daqp_workspace import BIG, DaqpWorkspace, daqp_status
from rampc_cli.solvers.ocp import OcpSpec
from rampc_cli.solvers.qp import CondensedQP


def unit_directions(n: int) -> np.ndarray:
    """``±e_l`` and ``±(e_l ± e_m)/√2`` (l < m): 2n² unit vectors (8 for n = 2)."""
    dirs = []
    eye = np.eye(n)
    for l in range(n):
        dirs += [eye[l], -eye[l]]
    for l, m in itertools.combinations(range(n), 2):
        for a, b in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            dirs.append((a * eye[l] + b * eye[m]) / np.sqrt(2.0))
    return np.array(dirs)


def ball_sets(sets, w, N: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(centres (N, n), radii (N,))`` of a solve's ``sets``; without them, the point sets
    at the offsets ``w`` (zero when ``None``): the nominal problem."""
    if sets is None:
        return (np.zeros((N, n)) if w is None else np.asarray(w, float).reshape(N, n)), np.zeros(N)
    return np.asarray(sets[0], float).reshape(N, n), np.asarray(sets[1], float).reshape(N)


def worst_directions(worst_W, centres, radii) -> np.ndarray:
    """Unit directions ``(N, n)`` of a worst case relative to the balls (0 where ``ρ_i = 0``):
    the cut carried to the next update."""
    v = np.zeros_like(np.asarray(centres, float))
    ok = np.asarray(radii) > 0
    v[ok] = (worst_W - centres)[ok] / radii[ok, None]
    return v


def shifted_directions(v: np.ndarray, shift: int) -> np.ndarray:
    """The carried directions advanced by ``shift`` intervals, the last one repeated."""
    N = len(v)
    return np.vstack([v[shift:], np.repeat(v[-1:], min(shift, N), 0)])[:N]


def tube_coefficients(A: np.ndarray, dt: float, N: int, order: int = 16) -> np.ndarray:
    """``β[j, l] = ∫_{jδ}^{(j+1)δ} ‖e^{Aᵀτ} e_l‖ dτ``, shape (N, n) (Gauss–Legendre)."""
    n = A.shape[0]
    xg, wg = np.polynomial.legendre.leggauss(order)
    taus = (np.arange(N)[:, None] + 0.5 * (xg[None, :] + 1.0)) * dt  # (N, order)
    # one expm per τ: scipy's batched expm gives the same bits ~100× slower (240 3×3
    # matrices: 0.9 s against 7 ms, scipy 1.17)
    E = np.stack([sla.expm(A * tau) for tau in taus.reshape(-1)])
    # ‖e^{Aᵀτ} e_l‖ is the norm of column l of e^{Aᵀτ} = row l of e^{Aτ}
    nrm = np.linalg.norm(E, axis=2).reshape(N, order, n)
    return 0.5 * dt * np.einsum("q,jql->jl", wg, nrm)


class MinmaxQP:
    """Epigraph scenario QP with robust (support-function) or scenario-wise constraints."""

    path = SolvePath.QP

    def __init__(self, spec: OcpSpec, *, constraints: str = "set", cuts: int = 2,
                 soft: float | None = 1e3, eps_s: float = 1e-6, eps_slack: float = 1e-3,
                 mm_iterations: int = 50, cut_tol: float = 1e-6):
        if constraints not in ("set", "scenarios", "nominal"):
            raise ValueError(f"constraints must be 'set', 'scenarios' or 'nominal' (got {constraints!r})")
        base = CondensedQP(spec)
        self.base, self.spec, self.constraints = base, spec, constraints
        n, m, N = base.n, base.m, base.N
        self.n, self.m, self.N, self.nu = n, m, N, N * m
        self.iw = slice(n, n + N * n)
        self.Fw = base.F[:, self.iw]  # (nu, N n)
        self.Yw = base.Y[self.iw, :]  # (N n, n_params)
        self.Yww = base.Y[self.iw, self.iw]
        self.Ewr = base.E[base.constrained_rows][:, self.iw]  # constrained node rows × offsets
        self.dirs = unit_directions(n)
        self.D = len(self.dirs)
        self.cuts, self.cut_tol = int(cuts), float(cut_tol)
        self.S = 1 + self.D + self.cuts  # scenario 0 = the centre
        self.soft = None if soft is None else float(soft)
        self.mm_iterations = int(mm_iterations)
        self.beta = tube_coefficients(spec.plant.A, spec.dt, N)
        # τ (N n) = Tm @ ρ (N): node k (1..N), state l, interval i < k → β[k−1−i, l]
        Tm = np.zeros((N * n, N))
        for k in range(1, N + 1):
            for i in range(k):
                Tm[(k - 1) * n:k * n, i] = self.beta[k - 1 - i]
        self.Tm = Tm
        self.rows = base.constrained_rows
        L = self.L = len(self.rows)
        self.blocks = self.S if constraints == "scenarios" else 1
        ns = L if self.soft is not None else 0  # one slack per constrained node row
        self.ns = ns
        nv = self.nu + 1 + ns
        self.i_s = self.nu
        Gt = np.tile(base.G[self.rows], (self.blocks, 1))
        if self.soft is None:
            A_state = np.hstack([Gt, np.zeros((len(Gt), 1))])
        else:  # upper rows G U − σ ≤ b_hi, lower rows G U + σ ≥ b_lo
            Is = np.tile(np.eye(L), (self.blocks, 1))
            z = np.zeros((len(Gt), 1))
            A_state = np.vstack([np.hstack([Gt, z, -Is]), np.hstack([Gt, z, Is])])
        self.n_state_rows = len(A_state)
        A_epi = np.zeros((self.S - 1, nv))
        A_epi[:, self.i_s] = 1.0
        self.A = np.ascontiguousarray(np.vstack([A_state, A_epi]))
        self.Haug = sla.block_diag(base.H, [[eps_s]], eps_slack * np.eye(ns))
        ulo = np.tile(spec.U.lower, N) if spec.U is not None else np.full(self.nu, -BIG)
        uhi = np.tile(spec.U.upper, N) if spec.U is not None else np.full(self.nu, BIG)
        self.v_lo = np.concatenate([np.maximum(ulo, -BIG), [0.0], np.zeros(ns)])
        self.v_hi = np.concatenate([np.minimum(uhi, BIG), [BIG], np.full(ns, BIG)])
        self.f_tail = np.concatenate([[1.0], np.full(ns, self.soft or 0.0)])
        self._qp = DaqpWorkspace(self.Haug, self.A)
        self._carry = None  # unit directions (N, n) of the last worst case
        self.last = {}

    def reset(self) -> None:
        """Forget the carried worst case (a new run)."""
        self._carry = None

    # ------------------------------------------------------------------ helpers
    def tube(self, radii) -> np.ndarray:
        """Robust tightening ``τ`` (N, n) of the node bounds for per-interval radii."""
        return (self.Tm @ np.asarray(radii, float)).reshape(self.N, self.n)

    def empty_tube_nodes(self, radii, x_bounds=None) -> list[tuple[int, int, float]]:
        """Nodes ``(k, l, excess)`` where the tightened box is empty (infeasible for all x̄)."""
        lo, hi = self._bounds(x_bounds)
        width = hi - lo - 2 * self.tube(radii).reshape(-1)
        return [(int(r // self.n) + 1, int(r % self.n), float(-width[r]))
                for r in np.flatnonzero(width < 0)]

    def _bounds(self, x_bounds):
        if x_bounds is None:
            return self.base.x_lo, self.base.x_hi
        return tuple(np.asarray(b, float).reshape(-1) for b in x_bounds)

    def cost(self, U, p) -> float:
        return float(0.5 * U @ self.base.H @ U + p @ (self.base.F.T @ U) + 0.5 * p @ self.base.Y @ p)

    def worst_case(self, U, p0, centres, radii, W_start) -> tuple[np.ndarray, float]:
        """Local max of ``J(U, ·)`` over ``∏ B(c_i, ρ_i)`` by MM ascent from ``W_start``.

        ``J`` is convex in ``w``, so ``J(w') ≥ J(w) + ∇J(w)ᵀ(w' − w)``; the step
        ``w'_i = c_i + ρ_i g_i/‖g_i‖`` maximises that linearisation over the balls, hence
        never decreases ``J``. Stops when ``J`` gains less than 1e-8 (relative).
        """
        N, n = self.N, self.n
        W = np.asarray(W_start, float).reshape(-1).copy()
        p = p0.copy()
        p[self.iw] = 0.0
        g0 = self.Fw.T @ U + self.Yw @ p  # ∇_w J = g0 + Y_ww w;  J = J(0) + g0ᵀw + ½wᵀY_ww w
        c = centres.reshape(N, n)
        rad = np.maximum(radii, 0.0)[:, None]
        g = g0 + self.Yww @ W
        J_w = 0.5 * (g0 + g) @ W
        for _ in range(self.mm_iterations):
            G = g.reshape(N, n)
            nrm = np.sqrt(np.einsum("ij,ij->i", G, G))[:, None]
            Wn = (c + rad * G / np.maximum(nrm, 1e-300)).reshape(-1)
            gn = g0 + self.Yww @ Wn
            Jn = 0.5 * (g0 + gn) @ Wn
            if Jn < J_w:  # only on round-off (or zero gradients): keep the better point
                break
            W, g, gain, J_w = Wn, gn, Jn - J_w, Jn
            if gain <= 1e-8 * (1.0 + abs(J_w)):
                break
        p[self.iw] = W
        return W.reshape(N, n), self.cost(U, p)

    def _state_bounds(self, Ep0, lo_r, hi_r, tau, dW, used):
        """Row bounds of the state block(s) (hard or split soft rows)."""
        L = self.L
        if self.constraints == "scenarios":
            Ep = np.empty((self.blocks, L))
            Ep[0] = Ep0
            Ep[1:] = Ep0 + dW @ self.Ewr.T
            b_hi = np.minimum(hi_r - Ep, BIG)
            b_lo = np.maximum(lo_r - Ep, -BIG)
            b_hi[1:][~used] = BIG
            b_lo[1:][~used] = -BIG
            b_hi, b_lo = b_hi.reshape(-1), b_lo.reshape(-1)
        else:
            b_hi = np.minimum(hi_r - Ep0 - tau, BIG)
            b_lo = np.maximum(lo_r - Ep0 + tau, -BIG)
        if self.soft is None:
            return b_hi, b_lo
        big = np.full(b_hi.size, BIG)
        return np.concatenate([b_hi, big]), np.concatenate([-big, b_lo])

    # ------------------------------------------------------------------ solve
    def solve(self, x0, *, x_ref=None, u_ref=None, w=None, x_bounds=None, warm=None,
              sets=None, shift: int = 1) -> SolveResult:
        """``sets=(centres (N, n), radii (N,))``; without it, the nominal problem with ``w``."""
        N, n, nu, S, D = self.N, self.n, self.nu, self.S, self.D
        centres, radii = ball_sets(sets, w, N, n)
        base = self.base
        p0 = base.params(x0, x_ref, u_ref, centres)
        fU = base.F @ p0
        Yp0w = self.Yw @ p0
        Ep0 = base.E[self.rows] @ p0
        lo, hi = self._bounds(x_bounds)
        lo_r, hi_r = lo[self.rows], hi[self.rows]
        uncertain = bool(np.any(radii > 0))
        tau = (self.Tm @ radii)[self.rows] if self.constraints == "set" else 0.0
        if self.soft is None and self.constraints == "set" and np.any(hi_r - lo_r - 2 * tau < -1e-12):
            return self._fail(p0, "infeasible_tube")
        # scenario deviations ΔW_j (rows of dW, j = 1..S−1): directions, then cut slots
        dW = np.zeros((S - 1, N * n))
        used = np.zeros(S - 1, bool)
        if uncertain:
            dW[:D] = (radii[None, :, None] * self.dirs[:, None, :]).reshape(D, -1)
            used[:D] = True
            if self._carry is not None and self.cuts > 0:
                v = shifted_directions(self._carry, shift)
                dW[D] = (radii[:, None] * v).reshape(-1)
                used[D] = True
        f = np.concatenate([fU, self.f_tail])
        t_solve, n_solves, worst_W, worst_J = 0.0, 0, None, None
        while True:
            self.A[self.n_state_rows:, :nu] = -(dW @ self.Fw.T)
            dc = dW @ Yp0w + 0.5 * np.einsum("ji,ik,jk->j", dW, self.Yww, dW)
            sb_hi, sb_lo = self._state_bounds(Ep0, lo_r, hi_r, tau, dW, used)
            bu = np.concatenate([self.v_hi, sb_hi, np.full(S - 1, BIG)])
            bl = np.concatenate([self.v_lo, sb_lo, np.where(used, dc, -BIG)])
            t0 = time.perf_counter()
            z, flag, iterations = self._qp.solve(f, bu, bl, A=self.A)
            t_solve += time.perf_counter() - t0
            n_solves += 1
            z = np.asarray(z, float)
            U, s = z[:nu], float(z[self.i_s])
            if flag <= 0 or not uncertain:
                break
            scen_max = self.cost(U, p0) + s
            # worst case of U* over the whole product of balls, from the best scenario
            gains = dW[used] @ (self.Fw.T @ U) + dc[used]
            start = centres.reshape(-1) + dW[used][int(np.argmax(gains))]
            worst_W, worst_J = self.worst_case(U, p0, centres, radii, start)
            free = [j for j in range(D, S - 1) if not used[j]]
            if worst_J <= scen_max + self.cut_tol * (1.0 + abs(scen_max)) or not free:
                break
            dW[free[0]] = (worst_W - centres).reshape(-1)
            used[free[0]] = True
        success = flag > 0
        J0 = self.cost(U, p0)
        if not uncertain:
            worst_J = J0
        elif success and worst_W is not None:
            self._carry = worst_directions(worst_W, centres, radii)
        violation = float(z[self.i_s + 1:].max()) if self.ns and success else 0.0
        x_pred = np.vstack([p0[:n], (base.G @ U + base.E @ p0).reshape(N, n)])
        self.last = {"scenarios": int(1 + used.sum()), "solves": n_solves,
                     "cost_nominal": J0, "cost_scenario_max": J0 + s,
                     "cost_worst_found": float(worst_J) if worst_J is not None else float("nan"),
                     "violation": violation}
        return SolveResult(
            u_seq=U.reshape(N, self.m), x_pred=x_pred, cost=J0 + s, success=success,
            status=daqp_status(flag),
            iterations=iterations, solve_time=t_solve, path=self.path,
            extra=dict(self.last),
        )

    def _fail(self, p0, status) -> SolveResult:
        N, n = self.N, self.n
        x_pred = np.vstack([p0[:n], (self.base.E @ p0).reshape(N, n)])
        nan = float("nan")
        self.last = {"scenarios": 0, "solves": 0, "cost_nominal": nan, "cost_scenario_max": nan,
                     "cost_worst_found": nan, "violation": nan}
        return SolveResult(u_seq=np.zeros((N, self.m)), x_pred=x_pred, cost=nan, success=False,
                           status=status, iterations=0, solve_time=0.0, path=self.path,
                           extra=dict(self.last))
