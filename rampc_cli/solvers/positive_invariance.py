"""Polytopic terminal sets of tube MPC: the maximal positively invariant set of ``A + BK``
(Gilbert & Tan 1991) and the LP certificate that a polytope is control invariant.

**MPI set.** For ``z⁺ = A_K z`` (``A_K = A_d + B_d K`` Schur) and the constraints
``C = {z : H z ≤ h}`` (bounded, ``0 ∈ int C``), ``O_t = {z : H A_K^j z ≤ h, j = 0..t}``;
the first ``t`` with ``max_{z ∈ O_t} H_i A_K^{t+1} z ≤ h_i`` for every row ``i`` (one LP a
row, HiGHS) gives ``O_∞ = O_t``, finitely determined (Gilbert & Tan 1991, Theorem 4.1).
Redundant rows are dropped (one LP each). With ``C = (X_f ⊖ Z) ∩ {z : K z ∈ U ⊖ KZ}``,
``O_∞ ⊆ X_f ⊖ Z`` and ``v = K z`` keeps it: a control-invariant terminal set of the
nominal system of tube MPC (Mayne, Seron, Raković 2005, Assumption on ``X_f``).

**Certificate** (:func:`invariance_margins`, for any polytope ``P`` and input box ``V``):
``P`` is control invariant for ``z⁺ = A z + B v``, ``v ∈ V``, iff at every vertex ``z_j`` of ``P``
some ``v_j ∈ V`` has ``A z_j + B v_j ∈ P`` (convexity: a point of ``P`` is a convex
combination of vertices, the same combination of the ``v_j`` works, the map is linear). Per
vertex the LP ``max_{v ∈ V, s} s`` s.t. ``n_iᵀ(A z_j + B v) + s ≤ g_i`` with unit normals
``n_i``: a distance, and the set is control invariant iff every margin is ``≥ 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TOL = 1e-9  # LP feasibility slack accepted in a certificate (HiGHS meets rows to ~1e-9)


@dataclass
class Polytope:
    """``{z : H z ≤ h}`` with unit-norm rows."""

    H: np.ndarray
    h: np.ndarray

    def __post_init__(self):
        H, h = np.atleast_2d(np.asarray(self.H, float)), np.asarray(self.h, float).reshape(-1)
        s = np.linalg.norm(H, axis=1)
        keep = s > 0
        if np.any(~keep & (h < 0)):
            raise ValueError("an empty polytope (a zero row with negative offset)")
        self.H, self.h = H[keep] / s[keep, None], h[keep] / s[keep]

    @classmethod
    def box(cls, lo, hi) -> Polytope:
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        n = lo.size
        return cls(np.vstack([np.eye(n), -np.eye(n)]), np.r_[hi, -lo])

    def support(self, d) -> float:
        """``max_{z ∈ P} dᵀz`` (an LP; ``inf`` if unbounded, ``-inf`` if empty)."""
        from scipy.optimize import linprog

        n = self.H.shape[1]
        r = linprog(-np.asarray(d, float), A_ub=self.H, b_ub=self.h, bounds=[(None, None)] * n,
                    method="highs")
        if r.status == 2:
            return -np.inf
        if r.status == 3:
            return np.inf
        if r.status != 0:
            raise ValueError(f"LP failed ({r.message})")
        return float(-r.fun)

    def minimal(self) -> Polytope:
        """The same set without redundant rows (one LP each)."""
        keep = np.ones(len(self.h), bool)
        for i in range(len(self.h)):
            keep[i] = False
            if self.H[keep].shape[0] == 0 or Polytope(self.H[keep], self.h[keep]).support(self.H[i]) > self.h[i] + TOL:
                keep[i] = True
        return Polytope(self.H[keep], self.h[keep])

    def chebyshev(self) -> tuple[np.ndarray, float]:
        """Centre and radius of the largest inscribed ball (an LP)."""
        from scipy.optimize import linprog

        n = self.H.shape[1]
        r = linprog(np.r_[np.zeros(n), -1.0], A_ub=np.c_[self.H, np.ones(len(self.h))], b_ub=self.h,
                    bounds=[(None, None)] * n + [(0, None)], method="highs")
        if r.status != 0:
            raise ValueError(f"no interior point ({r.message})")
        return r.x[:n], float(r.x[n])

    def vertices(self) -> np.ndarray:
        """The vertices (qhull's halfspace intersection about the Chebyshev centre)."""
        from scipy.spatial import HalfspaceIntersection

        c, rad = self.chebyshev()
        if rad <= 0:
            raise ValueError("the polytope has an empty interior")
        n = self.H.shape[1]
        if n == 1:
            lo = max(self.h[i] / self.H[i, 0] for i in range(len(self.h)) if self.H[i, 0] < 0)
            hi = min(self.h[i] / self.H[i, 0] for i in range(len(self.h)) if self.H[i, 0] > 0)
            return np.array([[lo], [hi]])
        hs = HalfspaceIntersection(np.c_[self.H, -self.h], c)
        v = hs.intersections
        return np.unique(np.round(v, 12), axis=0)

    def contained_in(self, other: Polytope) -> float:
        """``min_i (g_i − h_P(n_i))`` over ``other``'s rows: ``≥ 0`` iff ``P ⊆ other``."""
        return float(min(other.h[i] - self.support(other.H[i]) for i in range(len(other.h))))


@dataclass
class MpiSet:
    """``O_∞`` and the number of steps ``t`` that determined it."""

    P: Polytope
    steps: int


def mpi_set(A_K: np.ndarray, C: Polytope, max_steps: int = 500) -> MpiSet:
    """Gilbert–Tan: the maximal positively invariant set of ``z⁺ = A_K z`` in ``C``."""
    A_K = np.asarray(A_K, float)
    if np.max(np.abs(np.linalg.eigvals(A_K))) >= 1:
        raise ValueError("A + BK is not Schur: no finitely determined invariant set")
    H, h = C.H.copy(), C.h.copy()
    M = A_K.copy()
    for t in range(max_steps):
        O = Polytope(H, h)
        rows = C.H @ M
        if all(O.support(rows[i]) <= C.h[i] + TOL for i in range(len(C.h))):
            return MpiSet(O.minimal(), t)
        H, h = np.vstack([H, rows]), np.r_[h, C.h]
        M = M @ A_K
    raise ValueError(f"the invariant set is not determined within {max_steps} steps")


def invariance_margins(A, B, P: Polytope, v_lo, v_hi) -> tuple[np.ndarray, np.ndarray]:
    """Vertices of ``P`` and, per vertex, ``max_{v ∈ [v_lo, v_hi]} min_i g_i − n_iᵀ(A z + B v)``
    (an LP): all ``≥ 0`` ⇔ ``P`` is control invariant (module docstring)."""
    from scipy.optimize import linprog

    A, B = np.asarray(A, float), np.atleast_2d(np.asarray(B, float))
    V = P.vertices()
    m = B.shape[1]
    out = []
    A_ub = np.c_[P.H @ B, np.ones(len(P.h))]
    for z in V:
        r = linprog(np.r_[np.zeros(m), -1.0], A_ub=A_ub, b_ub=P.h - P.H @ (A @ z),
                    bounds=list(zip(np.asarray(v_lo, float), np.asarray(v_hi, float))) + [(None, None)],
                    method="highs")
        if r.status != 0:
            raise ValueError(f"LP failed ({r.message})")
        out.append(-float(r.fun))
    return V, np.asarray(out)
