"""Multi-stage (scenario-tree) MPC with robust horizon 1 as one QP (Lucia et al. 2013; do-mpc).

The tree branches once, at the first stage: branch ``j`` (``j = 1..J``) sees the constant
disturbance offset ``d_j`` over the whole horizon (``ẋ = A x + B u + d_j``, exactly
discretised) and has its own inputs ``u^j_0..u^j_{N−1}``; non-anticipativity makes the
first input common, ``u^j_0 = u_0``. With the condensed QP of
:class:`~rampc_cli.solvers.qp.CondensedQP` (called, not copied), branch ``j`` has
``J_j = ½U_jᵀHU_j + p_jᵀFᵀU_j + const`` and nodes ``G U_j + E p_j`` with
``p_j = [x̄; d_j,…,d_j; x_r; u_r]``. The decision ``v = [u_0; u^1_{1:}; …; u^J_{1:}]`` and
``U_j = S_j v`` give

    min_v  Σ_j ω_j J_j(S_j v)   s.t.  S_j v ∈ 𝒰,  lo − E p_j ≤ G S_j v ≤ hi − E p_j  (all j)

(``ω_j = 1/J``, as do-mpc's default equal weights), one strictly convex QP (DAQP). Hard, or
softened with exact ℓ1 slacks (:mod:`rampc_cli.solvers.soft_qp`). Exact for the tree: the
constraints hold for each branch's constant disturbance at the nodes, not for disturbances
between or beyond the branches (multi-stage MPC is robust for the scenarios only).
"""

from __future__ import annotations

import numpy as np

from rampc_cli.interfaces import SolvePath, SolveResult
from rampc_cli.solvers.ocp import OcpSpec, refuse_unsupported
from rampc_cli.solvers.qp import CondensedQP
from rampc_cli.solvers.soft_qp import SoftRowsQP


class MultistageQP:
    path = SolvePath.QP

    def __init__(self, spec: OcpSpec, branches: np.ndarray, soft: float | None = None):
        base = CondensedQP(spec)
        self.base, self.spec = base, spec
        n, m, N = base.n, base.m, base.N
        self.n, self.m, self.N = n, m, N
        self.branches = np.atleast_2d(np.asarray(branches, float))
        J = self.J = len(self.branches)
        self.w = np.full(J, 1.0 / J)
        nu = N * m
        self.nv = m + J * (N - 1) * m
        self.S = []
        for j in range(J):
            S = np.zeros((nu, self.nv))
            S[:m, :m] = np.eye(m)
            c0 = m + j * (N - 1) * m
            S[m:, c0:c0 + (N - 1) * m] = np.eye((N - 1) * m)
            self.S.append(S)
        H = sum(w * S.T @ base.H @ S for w, S in zip(self.w, self.S))
        Gr = base.G[base.constrained_rows]
        A = np.vstack([Gr @ S for S in self.S]) if len(base.constrained_rows) else np.zeros((0, self.nv))
        self.soft = None if soft is None else float(soft)
        self.qp = SoftRowsQP(H, A, self.soft)
        if spec.U is None:
            self.v_lo, self.v_hi = np.full(self.nv, -np.inf), np.full(self.nv, np.inf)
        else:
            self.v_lo = np.tile(spec.U.lower, self.nv // m)
            self.v_hi = np.tile(spec.U.upper, self.nv // m)
        self.last: dict = {}

    def params(self, x, x_ref, u_ref):
        return [self.base.params(x, x_ref, u_ref, np.tile(d, self.N)) for d in self.branches]

    def reset(self) -> None:
        """Nothing to forget (each solve is a strictly convex QP)."""

    def solve(self, x, *, x_ref=None, u_ref=None, w=None, x_bounds=None, warm=None) -> SolveResult:
        """The tree QP from the measured ``x``: ``u_seq``, ``x_pred`` of the centre branch, the
        expected cost (``last``: every branch). The branches are its offsets and X its node
        bounds: ``w`` and ``x_bounds`` are refused; ``warm`` is not needed."""
        refuse_unsupported("the multi-stage QP", w=w, x_bounds=x_bounds)
        b = self.base
        ps = self.params(x, x_ref, u_ref)
        f = sum(w * S.T @ (b.F @ p) for w, S, p in zip(self.w, self.S, ps))
        rows = b.constrained_rows
        Ep = [b.E[rows] @ p for p in ps]
        r_lo = np.concatenate([b.x_lo[rows] - e for e in Ep])
        r_hi = np.concatenate([b.x_hi[rows] - e for e in Ep])
        s = self.qp.solve(f, self.v_lo, self.v_hi, r_lo, r_hi)
        Us = [S @ s.z for S in self.S]
        costs = [float(0.5 * U @ b.H @ U + p @ b.F.T @ U + 0.5 * p @ b.Y @ p) for U, p in zip(Us, ps)]
        preds = [np.vstack([p[:self.n], (b.G @ U + b.E @ p).reshape(self.N, self.n)])
                 for U, p in zip(Us, ps)]
        slack = float(s.slack.max()) if s.slack.size else 0.0
        self.last = {"u_branches": [U.reshape(self.N, self.m) for U in Us], "x_branches": preds,
                     "costs": costs, "slack": slack}
        c = int(np.argmin(np.linalg.norm(self.branches, axis=1)))  # the centre branch
        return SolveResult(u_seq=Us[c].reshape(self.N, self.m), x_pred=preds[c],
                           cost=float(np.dot(self.w, costs)), success=s.success, status=s.status,
                           iterations=s.iterations, solve_time=s.solve_time, path=self.path,
                           extra={"slack": slack})
