"""The nominal problem of tube MPC (Mayne, Seron, Raković 2005, Automatica 41(2)) as one QP.

For a linear plant with ancillary law ``u = v + K(x − z)`` and an RPI set ``Z`` of the
sampled error system (:mod:`rampc_cli.solvers.invariant_sets`), each update solves

    min_{z_0, v}  J(z_0, v)                 (the nominal cost of :mod:`rampc_cli.solvers.ocp`, Δ ≡ 0)
    s.t.  z_{i+1} = A_d z_i + B_d v_i,  x − z_0 ∈ Z,
          z_i ∈ X ⊖ Z (i = 0..N),  z_N ∈ X_f ⊖ Z,  v_i ∈ U ⊖ K Z,  [z_N ∈ P]

and applies ``u = v_0 + K(x − z_0)``. ``P`` (optional, ``terminal``) is a polytope
``{H z ≤ h}`` imposed as ``H z_N ≤ h − 10⁻⁶`` (DAQP's primal tolerance: then ``z_N ∈ P``
exactly): the control-invariant terminal set recursive feasibility needs
(:mod:`rampc_cli.solvers.positive_invariance`). ``J`` and the prediction come from
:class:`~rampc_cli.solvers.qp.CondensedQP` (called, not copied): ``J = ½UᵀHU + pᵀFᵀU +
½pᵀYp`` and ``Z_{1..N} = G U + E p`` with ``p = [z_0; 0; x_r; u_r]``. ``Z`` is a zonotope
``{Gz ξ : ‖ξ‖_∞ ≤ 1}``, so ``z_0 = x − Gz ξ`` with the decision ``(U, ξ)``; the box
tightenings are exact (``h_Z(±e_l) = ‖Gzᵀe_l‖₁``). ``ε_ξ = 10⁻⁶`` on ``‖ξ‖²`` makes the
Hessian definite (``ξ`` has more entries than ``z_0``); it only picks among the ``ξ``
giving the same ``z_0`` up to a cost change below ``ε_ξ·dim ξ/2``. For ``n = 2`` the
constraint is written instead by Z's exact facets, ``|n_fᵀ(x − z_0)| ≤ h_Z(n_f)`` (one per
generator direction), with ``z_0`` itself the decision: far fewer variables and no
degenerate tiny-generator columns (DAQP cycled on the generator form for ~300 generators).

``soft = ρ``: the tightened state rows and the rows ``v ∈ U ⊖ KZ`` get exact-ℓ1 slacks
(:mod:`rampc_cli.solvers.soft_qp`), ``v ∈ U`` and ``‖ξ‖_∞ ≤ 1`` stay hard, so the problem
is always feasible (``ξ = 0``, ``z_0 = x``); a positive slack means the tube guarantee does
not hold for that update. Guarantee (hard, ``w ∈ W̄``): ``x_k ∈ z_k ⊕ Z ⊆ X`` at every
sampling instant and ``u_k ∈ U``; between samples nothing is imposed (as for every
controller of rampc, state constraints are node constraints).
"""

from __future__ import annotations

import numpy as np

from rampc_cli.interfaces import SolvePath, SolveResult
from rampc_cli.solvers.invariant_sets import Zonotope
from rampc_cli.solvers.ocp import OcpSpec, refuse_unsupported
from rampc_cli.solvers.positive_invariance import Polytope
from rampc_cli.solvers.qp import CondensedQP
from rampc_cli.solvers.soft_qp import SoftRowsQP

PRIMAL_TOL = 1e-6  # DAQP's default primal feasibility tolerance


def tightened_bounds(spec: OcpSpec, K: np.ndarray, Z: Zonotope):
    """``(x_lo, x_hi)`` of shape (N+1, n) for nodes 0..N and ``(u_lo, u_hi)`` (m,):
    ``X ⊖ Z`` (``X_f ⊖ Z`` at N) and ``U ⊖ KZ`` (±inf where free)."""
    n = spec.plant.n
    hz = Z.half_widths()
    lo1, hi1 = spec.node_bounds()
    lo0 = np.full(n, -np.inf) if spec.X is None else spec.X.lower
    hi0 = np.full(n, np.inf) if spec.X is None else spec.X.upper
    x_lo = np.vstack([lo0, lo1]) + hz
    x_hi = np.vstack([hi0, hi1]) - hz
    hk = Z.linear_map(K).half_widths()
    m = spec.plant.m
    u_lo = (np.full(m, -np.inf) if spec.U is None else spec.U.lower) + hk
    u_hi = (np.full(m, np.inf) if spec.U is None else spec.U.upper) - hk
    return (x_lo, x_hi), (u_lo, u_hi)


def empty_rows(spec: OcpSpec, K, Z) -> list[str]:
    """Why the tightened sets are empty, one phrase per row (empty list: non-empty)."""
    (x_lo, x_hi), (u_lo, u_hi) = tightened_bounds(spec, K, Z)
    hz, hk = Z.half_widths(), Z.linear_map(K).half_widths()
    names, inputs = spec.plant.state_names, spec.plant.input_names
    out = []
    for j in range(spec.plant.m):
        if u_lo[j] > u_hi[j]:
            w = spec.U.upper[j] - spec.U.lower[j]
            out.append(f"U ⊖ KZ for {inputs[j]}: KZ spans ±{hk[j]:.4g}, more than U's "
                       f"half-width {w / 2:.4g} (by {(u_lo[j] - u_hi[j]) / 2:.4g})")
    bad = np.flatnonzero((x_lo > x_hi).any(axis=0))
    for l in bad:
        k = int(np.argmax(x_lo[:, l] - x_hi[:, l]))
        w = x_hi[k, l] - x_lo[k, l] + 2 * hz[l]
        out.append(f"X ⊖ Z for {names[l]}: Z spans ±{hz[l]:.4g}, more than X's half-width "
                   f"{w / 2:.4g} at node {k} (by {(x_lo[k, l] - x_hi[k, l]) / 2:.4g})")
    return out


class TubeQP:
    """The tube QP; ``x − z_0 ∈ Z`` by facets (``n = 2``, decision ``z_0``) or generators
    (decision ``ξ``, ``z_0 = x − Gz ξ``). Both are ``z_0 = T e + c·x`` in the extra decision ``e``."""

    path = SolvePath.QP

    def __init__(self, spec: OcpSpec, K: np.ndarray, Z: Zonotope, soft: float | None = None,
                 eps_e: float = 1e-6, representation: str = "auto", terminal: Polytope | None = None):
        base = CondensedQP(spec)
        self.base, self.spec, self.K, self.Z = base, spec, np.atleast_2d(K), Z
        n, m, N = base.n, base.m, base.N
        self.n, self.m, self.N, self.nu = n, m, N, N * m
        if representation == "auto":
            representation = "facets" if n == 2 else "generators"
        self.representation = representation
        if representation == "facets":  # e = z_0; rows |C (x − z_0)| ≤ h
            self.C, self.h = Z.facets_2d()
            self.h = self.h - PRIMAL_TOL  # DAQP meets rows to 1e-6: x − z_0 ∈ Z then exactly
            T, self.cx, ne = np.eye(n), 0.0, n
            e_lo, e_hi = np.full(n, -np.inf), np.full(n, np.inf)
        else:  # e = ξ ∈ [−1, 1]^k, z_0 = x − Gz ξ
            T, self.cx, ne = -Z.G, 1.0, Z.G.shape[1]
            self.C = np.zeros((0, ne))
            e_lo, e_hi = -np.ones(ne), np.ones(ne)
        self.T, self.ne = T, ne
        Fx, Yxx, Ex = base.F[:, :n], base.Y[:n, :n], base.E[:, :n]
        H = np.block([[base.H, Fx @ T], [(Fx @ T).T, T.T @ Yxx @ T + eps_e * np.eye(ne)]])
        (x_lo, x_hi), (u_lo, u_hi) = tightened_bounds(spec, self.K, Z)
        self.x_lo, self.x_hi, self.u_lo, self.u_hi = x_lo, x_hi, u_lo, u_hi
        # node rows: node 0 = T e + c x ; nodes 1..N = G U + Ex T e + E p̃,  p̃ = p(z_0 = c x)
        A_nodes = np.vstack([np.hstack([np.zeros((n, self.nu)), T]),
                             np.hstack([base.G, Ex @ T])])
        lo, hi = x_lo.reshape(-1), x_hi.reshape(-1)
        self.rows = np.flatnonzero(np.isfinite(lo) | np.isfinite(hi))
        self.soft = None if soft is None else float(soft)
        soft_rows = [A_nodes[self.rows]]
        # z_N ∈ P (a polytope terminal set, e.g. the MPI set of A_d + B_d K): rows H z_N ≤ h − tol
        self.t_rows = (np.zeros((0, n)), np.zeros(0)) if terminal is None else (terminal.H, terminal.h - PRIMAL_TOL)
        soft_rows.append(self.t_rows[0] @ A_nodes[N * n:])
        self.urows = np.zeros(0, int)
        Uh = spec.U
        inf = np.full(m, np.inf)
        if self.soft is not None:  # v ∈ U ⊖ KZ as softened rows, v ∈ U as hard bounds
            ut_lo, ut_hi = np.tile(u_lo, N), np.tile(u_hi, N)
            self.urows = np.flatnonzero(np.isfinite(ut_lo) | np.isfinite(ut_hi))
            soft_rows.append(np.eye(self.nu, self.nu + ne)[self.urows])
            v_lo, v_hi = (-inf, inf) if Uh is None else (Uh.lower, Uh.upper)
        else:
            v_lo, v_hi = u_lo, u_hi
        self.v_lo = np.concatenate([np.tile(v_lo, N), e_lo])
        self.v_hi = np.concatenate([np.tile(v_hi, N), e_hi])
        A_soft = np.vstack(soft_rows)
        A_hard = np.hstack([np.zeros((len(self.C), self.nu)), self.C])  # facet rows stay hard
        self.n_soft = len(A_soft)
        self.qp = SoftRowsQP(H, A_soft, self.soft, A_hard=A_hard)
        self.last: dict = {}

    def reset(self) -> None:
        """Nothing to forget (each solve is a strictly convex QP)."""

    def solve(self, x, *, x_ref=None, u_ref=None, w=None, x_bounds=None, warm=None) -> SolveResult:
        """The tube QP from the measured ``x``: ``u_seq`` is the nominal ``v``, ``x_pred`` the
        nominal ``z_0..z_N`` (``extra``: ``z0``, ``slack``). Its sets are the tightened ones
        and ``Δ`` lives in ``Z``: ``w`` and ``x_bounds`` are refused; ``warm`` is not needed."""
        refuse_unsupported("the tube QP", w=w, x_bounds=x_bounds)
        b = self.base
        n = self.n
        x = np.asarray(x, float).reshape(n)
        t = self.cx * x
        p = b.params(t, x_ref, u_ref)
        f = np.concatenate([b.F @ p, self.T.T @ (b.Y[:n, :] @ p)])
        off = np.concatenate([t, b.E @ p])  # node offsets (nodes 0..N)
        r_lo = self.x_lo.reshape(-1)[self.rows] - off[self.rows]
        r_hi = self.x_hi.reshape(-1)[self.rows] - off[self.rows]
        Ht, ht = self.t_rows
        r_lo = np.concatenate([r_lo, np.full(len(ht), -np.inf)])
        r_hi = np.concatenate([r_hi, ht - Ht @ off[self.N * n:]])
        if self.soft is not None:
            r_lo = np.concatenate([r_lo, np.tile(self.u_lo, self.N)[self.urows]])
            r_hi = np.concatenate([r_hi, np.tile(self.u_hi, self.N)[self.urows]])
        if self.representation == "facets":
            cx = self.C @ x
            s = self.qp.solve(f, self.v_lo, self.v_hi, r_lo, r_hi, cx - self.h, cx + self.h)
        else:
            s = self.qp.solve(f, self.v_lo, self.v_hi, r_lo, r_hi)
        U, e = s.z[:self.nu], s.z[self.nu:]
        z0 = self.T @ e + t
        pz = b.params(z0, x_ref, u_ref)
        cost = float(0.5 * U @ b.H @ U + pz @ b.F.T @ U + 0.5 * pz @ b.Y @ pz)
        z_pred = np.vstack([z0, (b.G @ U + b.E @ pz).reshape(self.N, n)])
        slack = float(s.slack.max()) if s.slack.size else 0.0
        self.last = {"z0": z0, "slack": slack}
        return SolveResult(u_seq=U.reshape(self.N, self.m), x_pred=z_pred, cost=cost,
                           success=s.success, status=s.status, iterations=s.iterations,
                           solve_time=s.solve_time, path=self.path,
                           extra={"z0": z0, "slack": slack})
