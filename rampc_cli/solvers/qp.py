"""Condensed QP transcription of :class:`~rampc_cli.solvers.ocp.OcpSpec` for linear plants.

The exact discretisation (:class:`~rampc_cli.solvers.ocp.ExactDiscretisation`) makes every
predicted state affine in the decision ``U = [u_0; …; u_{N−1}]`` and the parameter vector
``p = [x̄; w_0; …; w_{N−1}; x_r; u_r]``, and the cost a quadratic form in ``[U; p]``:

    J = ½ Uᵀ H U + pᵀ Fᵀ U + ½ pᵀ Y p,      X_{1..N} = G U + E p.

The matrices are derived once by CasADi's symbolic differentiation of that very
expression (no hand-written condensing to get wrong), then each solve is two
matrix–vector products and one DAQP call on a reused workspace. Exact: the optimum is the
optimum of the sampled-data problem (node constraints only). The same ``H, F, G, E`` are
the multiparametric QP that explicit MPC (Chapter 4) partitions.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import scipy.linalg as sla

from rampc_cli.solvers.daqp_workspace import BIG, DAQP_STATUS, DaqpWorkspace, daqp_status
from rampc_cli.solvers.ocp import ExactDiscretisation, OcpSpec, SolveResult

__all__ = ["BIG", "DAQP_STATUS", "CondensedQP"]


class CondensedQP:
    """Build once, solve many times (DAQP, warm workspace)."""

    path = "qp"

    def __init__(self, spec: OcpSpec):
        plant = spec.plant
        if not plant.is_linear:
            raise ValueError(f"plant '{plant.name}' is not linear: use the NLP transcription")
        self.spec = spec
        n, m, N, dt = plant.n, plant.m, spec.N, spec.dt
        self.n, self.m, self.N = n, m, N
        d = ExactDiscretisation.build(plant.A, plant.B, spec.Q, dt)
        self.disc = d

        U = ca.SX.sym("U", N * m)
        x0 = ca.SX.sym("x0", n)
        W = ca.SX.sym("W", N * n)
        xr = ca.SX.sym("xr", n)
        ur = ca.SX.sym("ur", m)
        p = ca.vertcat(x0, W, xr, ur)
        Q, R = ca.DM(spec.Q), ca.DM(spec.R)
        QS = ca.mtimes(Q, ca.DM(d.S))
        x, J, nodes = x0, 0, []
        for i in range(N):
            u, w = U[i * m:(i + 1) * m], W[i * n:(i + 1) * n]
            z = ca.vertcat(x, u, w)
            du = u - ur
            J += (ca.bilin(ca.DM(d.M), z, z) - 2 * ca.dot(xr, ca.mtimes(QS, z))
                  + dt * ca.bilin(Q, xr, xr) + dt * ca.bilin(R, du, du))
            x = ca.mtimes(ca.DM(d.Ad), x) + ca.mtimes(ca.DM(d.Bd), u) + ca.mtimes(ca.DM(d.Ed), w)
            nodes.append(x)
        if spec.P is not None:
            J += ca.bilin(ca.DM(spec.P), x - xr, x - xr)
        v = ca.vertcat(U, p)
        Kfun = ca.Function("K", [v], [ca.hessian(J, v)[0]])
        Xs = ca.vertcat(*nodes)
        Gfun = ca.Function("G", [v], [ca.jacobian(Xs, v)])
        zero = np.zeros(v.numel())
        K = np.asarray(Kfun(zero))
        Gall = np.asarray(Gfun(zero))
        nu = N * m
        self.H = K[:nu, :nu]
        self.F = K[:nu, nu:]  # gradient = H U + F p
        self.Y = K[nu:, nu:]
        self.G = Gall[:, :nu]
        self.E = Gall[:, nu:]
        self.np = p.numel()

        lo, hi = spec.node_bounds()
        self.x_lo, self.x_hi = lo.reshape(-1), hi.reshape(-1)
        rows = np.isfinite(self.x_lo) | np.isfinite(self.x_hi)
        self.rows = np.flatnonzero(rows)
        self.A_ineq = self.G[self.rows]
        self.u_lo = np.tile(spec.U.lower, N) if spec.U is not None else None
        self.u_hi = np.tile(spec.U.upper, N) if spec.U is not None else None
        self._qp = DaqpWorkspace(self.H, self.A_ineq)
        self._chol = sla.cho_factor(self.H)
        self._zero_w = np.zeros(N * n)

    def params(self, x0, x_ref=None, u_ref=None, w=None) -> np.ndarray:
        n, m = self.n, self.m
        return np.concatenate([
            np.asarray(x0, float).reshape(n),
            self._zero_w if w is None else np.asarray(w, float).reshape(-1),
            np.zeros(n) if x_ref is None else np.asarray(x_ref, float).reshape(n),
            np.zeros(m) if u_ref is None else np.asarray(u_ref, float).reshape(m),
        ])

    def solve(self, x0, *, x_ref=None, u_ref=None, w=None, x_bounds=None,
              warm=None) -> SolveResult:
        """Solve for measured state ``x0``; ``x_bounds=(lo, hi)`` of shape (N, n) override X_i."""
        p = self.params(x0, x_ref, u_ref, w)
        f = self.F @ p
        if x_bounds is None:
            lo, hi = self.x_lo, self.x_hi
        else:
            lo, hi = (np.asarray(b, float).reshape(-1) for b in x_bounds)
        Ep = self.E[self.rows] @ p
        b_hi = np.minimum(hi[self.rows] - Ep, BIG)
        b_lo = np.maximum(lo[self.rows] - Ep, -BIG)
        if self.u_lo is not None:
            b_hi = np.concatenate([self.u_hi, b_hi])
            b_lo = np.concatenate([self.u_lo, b_lo])
        t0 = time.perf_counter()
        if b_hi.size == 0:  # no constraint at all: the unconstrained optimum, −H⁻¹f
            Uopt = -sla.cho_solve(self._chol, f)
            return self._result(Uopt, p, True, "optimal", 0, time.perf_counter() - t0)
        Uopt, flag, iterations = self._qp.solve(f, b_hi, b_lo)
        dt = time.perf_counter() - t0
        return self._result(np.asarray(Uopt, float), p, flag > 0, daqp_status(flag), iterations, dt)

    def _result(self, Uopt, p, success, status, iterations, dt) -> SolveResult:
        cost = float(0.5 * Uopt @ self.H @ Uopt + p @ self.F.T @ Uopt + 0.5 * p @ self.Y @ p)
        x_pred = np.vstack([p[:self.n], (self.G @ Uopt + self.E @ p).reshape(self.N, self.n)])
        return SolveResult(u_seq=Uopt.reshape(self.N, self.m), x_pred=x_pred, cost=cost,
                           success=success, status=status, iterations=iterations,
                           solve_time=dt, path=self.path)
