"""Explicit solution of a multiparametric QP: the problem, its critical regions, point location.

The build lives in :mod:`rampc_cli.solvers.explicit.build`, the disk cache in
:mod:`rampc_cli.solvers.explicit.cache`, the C kernel in :mod:`rampc_cli.solvers.explicit.kernel`,
separable problems in :mod:`rampc_cli.solvers.explicit.blocks`, the C export in
:mod:`rampc_cli.solvers.explicit.export`.

The problem (condensed; parameter ``θ ∈ Θ = [θ_lo, θ_hi] ⊂ R^d``, decision ``U ∈ R^{n_U}``)::

    V(θ) = min_U  ½ UᵀHU + θᵀFᵀU + ½ θᵀYθ
           s.t.   lb ≤ U ≤ ub,    c_lo − Sθ ≤ C U ≤ c_hi − Sθ                     (mp-QP)

with ``H ≻ 0``, written one-sidedly as ``G U ≤ w + W θ`` (``q`` rows; infinite bounds are
dropped). This is Yang (2021) (4.3) in the parameter ``θ = (x_k, σ_k)`` of Problem 3.

**Critical regions** (Bemporad, Morari, Dua, Pistikopoulos 2002; Yang (4.4)). For an active
set ``A`` whose rows ``G_A`` are linearly independent (LICQ), the KKT conditions
``HU + Fθ + G_Aᵀλ = 0``, ``G_A U = w_A + W_A θ`` give, with ``M = G_A H⁻¹ G_Aᵀ``,

    λ(θ) = −M⁻¹ (w_A + (W_A + G_A H⁻¹F) θ) = Lθ + l,     U(θ) = −H⁻¹(Fθ + G_Aᵀ λ(θ)) = Kθ + k,

optimal on the polytope ``CR_A = {θ ∈ Θ : λ(θ) ≥ 0, G_I U(θ) ≤ w_I + W_I θ}``. Inside a
region the affine law *is* the optimum (exact up to rounding), so explicit and online
solutions agree to solver precision; the partition's union is the feasible parameter set.

**Exploration** (geometric, graph-based: Bemporad et al. 2002 §4; Spjøtvold, Kerrigan, Jones,
Tøndel, Johansen 2006): start at a feasible θ, solve the QP there with DAQP, read the
optimal active set from its multipliers, build the region, remove redundant rows
(``daqp.minrep``), then for every facet not on the boundary of Θ take its Chebyshev centre
(an LP, solved exactly by DAQP's proximal LP mode), step a small distance across it and
repeat from there (skipping points already covered, infeasible points and known active
sets). Facet stepping can miss a region when a facet is shared by several neighbours or
a neighbour is thinner than the step; a **Monte Carlo gap check** closes that hole: after
the queue empties, the ``samples`` uniform points of Θ that no region holds are solved
online, every feasible one seeds a new exploration, until a pass finds no gap
(``complete``). The same
pass estimates the **feasible share** of Θ (Monte Carlo, with its standard error). A
region limit and a wall-time limit stop the build early (``complete = False``, with the
reason); a partial partition is still exact where it has regions.

**Point location**: every region's non-redundant rows ``[a | −b]`` (unit normals, Θ's own
rows included where they are facets) are stacked; ``θ`` is in region ``r`` iff all its rows
give ``aᵀθ − b ≤ tol``. A small C kernel (:mod:`rampc_cli.solvers.explicit.kernel`: compiled
with the system C compiler into a private, hash-checked cache directory; called through
``ctypes``) scans the regions with early exit, trying the
previous step's region first: on poly2 (143–169 regions) a query costs ~2 µs from Python
(mostly the ``ctypes`` call) and ~50 ns in a batch. Without a compiler (or with
``RAMPC_NO_C_KERNEL=1``) the same test is vectorised numpy over every row, ~10 µs per
query — no faster than DAQP on a problem this small. :meth:`Partition.evaluate_batch`
locates and evaluates many parameters in one call. (A binary search tree over the
hyperplanes would pay off only for far larger partitions than the ones built here.)

Checked against the online QP: on poly2 with §4.7's tightening (``tightening: example``)
the partition has 169 regions with the dissertation's cost (4.9) — the count PPOPT's
geometric algorithm reports for it — and 143 with the Riemann-weighted cost; the theory
tightening (the default) also gives 143, established by two independent builds (the whole
4-parameter problem and the product of its two separable blocks, 11 × 13). Explicit and
DAQP plans agree to 1e-9 (in practice ~1e-14) with identical feasibility on 20 000 random
parameters (``tests/controllers/test_eampc.py``).
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import time
from dataclasses import dataclass

import daqp
import numpy as np

from rampc_cli.interfaces import SolveStats
from rampc_cli.solvers.explicit.kernel import c_kernel

ALGORITHM_VERSION = "geometric-facet-step/mc-gap-fill v2"
BIG = 1e30  # DAQP's infinity
DAQP_STATUS = {1: "optimal", 2: "soft_optimal", -1: "infeasible", -2: "cycling",
               -3: "unbounded", -4: "iteration_limit", -5: "nonconvex", -6: "initial_infeasible"}


# --------------------------------------------------------------------------- the problem


@dataclass
class ParametricQP:
    """The mp-QP above. ``n_out``: length of the first move ``U[:n_out]`` (the applied input)."""

    H: np.ndarray
    F: np.ndarray
    Y: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    C: np.ndarray
    S: np.ndarray
    c_lo: np.ndarray
    c_hi: np.ndarray
    theta_lo: np.ndarray
    theta_hi: np.ndarray
    n_out: int

    def __post_init__(self):
        f = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        self.H, self.F, self.Y = f(self.H), f(self.F), f(self.Y)
        self.H = 0.5 * (self.H + self.H.T)
        self.lb, self.ub = f(self.lb).reshape(-1), f(self.ub).reshape(-1)
        self.C, self.S = f(self.C).reshape(-1, self.H.shape[0]), f(self.S).reshape(-1, self.F.shape[1])
        self.c_lo, self.c_hi = f(self.c_lo).reshape(-1), f(self.c_hi).reshape(-1)
        self.theta_lo, self.theta_hi = f(self.theta_lo).reshape(-1), f(self.theta_hi).reshape(-1)
        nu, d = self.F.shape
        self.nu, self.d, self.nc = nu, d, self.C.shape[0]
        # one-sided rows G U ≤ w + W θ; up_row/lo_row map DAQP's constraint index to a row
        G, w, W = [], [], []
        self.up_row = np.full(nu + self.nc, -1)
        self.lo_row = np.full(nu + self.nc, -1)
        eye = np.eye(nu)
        for j in range(nu):
            if np.isfinite(self.ub[j]):
                self.up_row[j] = len(G)
                G.append(eye[j]), w.append(self.ub[j]), W.append(np.zeros(d))
            if np.isfinite(self.lb[j]):
                self.lo_row[j] = len(G)
                G.append(-eye[j]), w.append(-self.lb[j]), W.append(np.zeros(d))
        for j in range(self.nc):
            if np.isfinite(self.c_hi[j]):
                self.up_row[nu + j] = len(G)
                G.append(self.C[j]), w.append(self.c_hi[j]), W.append(-self.S[j])
            if np.isfinite(self.c_lo[j]):
                self.lo_row[nu + j] = len(G)
                G.append(-self.C[j]), w.append(-self.c_lo[j]), W.append(self.S[j])
        self.G = np.array(G).reshape(-1, nu)
        self.w = np.array(w, float)
        self.W = np.array(W).reshape(-1, d)
        self.Hinv = np.linalg.inv(self.H)
        self.HiF = self.Hinv @ self.F
        self._Kz = np.block([[self.H, self.F], [self.F.T, self.Y]])  # cost = ½ zᵀK z, z = [U; θ]
        self._z = np.empty(nu + d)

    @property
    def q(self) -> int:
        return self.G.shape[0]

    def key(self, **settings) -> str:
        h = hashlib.sha256(ALGORITHM_VERSION.encode())
        for a in (self.H, self.F, self.lb, self.ub, self.C, self.S, self.c_lo, self.c_hi,
                  self.theta_lo, self.theta_hi):
            h.update(np.ascontiguousarray(np.round(a, 12)).tobytes())
            h.update(str(a.shape).encode())
        h.update(json.dumps({"n_out": self.n_out, **settings}, sort_keys=True).encode())
        return h.hexdigest()

    def cost(self, theta, U) -> float:
        z = self._z
        z[:self.nu], z[self.nu:] = U, theta
        return float(0.5 * z @ (self._Kz @ z))

    def violation(self, theta, U) -> float:
        """Largest constraint violation of ``U`` at ``θ`` (0 when feasible)."""
        r = self.G @ np.asarray(U, float) - self.w - self.W @ np.asarray(theta, float)
        return float(max(r.max(initial=0.0), 0.0))


@dataclass(slots=True, kw_only=True, eq=False)
class OnlineResult(SolveStats):
    """One solve of :class:`OnlineQP` at one θ: the decision ``z`` (= ``U``) and DAQP's
    multipliers ``lam`` (simple bounds first)."""

    z: np.ndarray
    lam: np.ndarray


class OnlineQP:
    """The same mp-QP solved at one θ by DAQP (workspace reused; simple bounds as such)."""

    def __init__(self, qp: ParametricQP):
        self.qp = qp
        self.A = qp.C if qp.nc else np.zeros((0, qp.nu))
        self._lb = np.clip(qp.lb, -BIG, BIG)
        self._ub = np.clip(qp.ub, -BIG, BIG)
        self._clo = np.clip(qp.c_lo, -BIG, BIG)
        self._chi = np.clip(qp.c_hi, -BIG, BIG)
        self._bu = np.empty(qp.nu + qp.nc)
        self._bl = np.empty(qp.nu + qp.nc)
        self._bu[:qp.nu], self._bl[:qp.nu] = self._ub, self._lb
        self._model = None

    def _bounds(self, theta):
        qp = self.qp
        if qp.nc:
            St = qp.S @ theta
            self._bu[qp.nu:] = np.minimum(self._chi - St, BIG)
            self._bl[qp.nu:] = np.maximum(self._clo - St, -BIG)
        return self._bu, self._bl

    def solve(self, theta) -> OnlineResult:
        theta = np.asarray(theta, float)
        t0 = time.perf_counter()
        f = self.qp.F @ theta
        bu, bl = self._bounds(theta)
        if self._model is None:
            self._model = daqp.Model()
            self._model.setup(self.qp.H, f, self.A, bu, bl)
        else:
            self._model.update(f=f, bupper=bu, blower=bl)
        U, _fval, flag, info = self._model.solve()
        dt = time.perf_counter() - t0
        return OnlineResult(z=np.asarray(U, float), success=flag > 0,
                            status=DAQP_STATUS.get(int(flag), f"daqp_{int(flag)}"),
                            iterations=int(info.get("iterations", 0)), solve_time=dt,
                            lam=np.asarray(info["lam"], float))

    def active_rows(self, res: OnlineResult, tol: float = 1e-9) -> tuple[int, ...]:
        lam = res.lam
        up = self.qp.up_row[lam > tol]
        lo = self.qp.lo_row[lam < -tol]
        rows = np.concatenate([up, lo])
        return tuple(sorted(int(r) for r in rows if r >= 0))


# --------------------------------------------------------------------------- one region


@dataclass
class Region:
    active: tuple[int, ...]
    A: np.ndarray  # (k, d) unit rows, non-redundant, incl. Θ's rows that are facets
    b: np.ndarray
    is_box: np.ndarray  # (k,) bool: the row is one of Θ's own bounds
    K: np.ndarray  # (nu, d)
    k: np.ndarray  # (nu,)
    center: np.ndarray
    radius: float


def chebyshev(A, b, eq=None, r_max=1.0):
    """Chebyshev centre of ``{Aθ ≤ b}`` (unit rows), optionally on the hyperplane ``eq=(a, β)``:
    the LP ``max r  s.t. Aθ + r ≤ b, r ≤ r_max (, aᵀθ = β)``, solved exactly by DAQP's
    proximal-point LP mode (a few µs in C; HiGHS through SciPy costs ~1 ms a call in set-up)."""
    k, d = A.shape
    m = k + 1 + (eq is not None)
    M = np.zeros((m, d + 1))
    M[:k, :d], M[:k, d] = A, 1.0
    M[k, d] = 1.0
    bu = np.empty(m)
    bl = np.full(m, -BIG)
    bu[:k], bu[k] = b, r_max
    sense = np.zeros(m, dtype=np.int32)
    if eq is not None:
        M[k + 1, :d] = eq[0]
        bu[k + 1] = bl[k + 1] = eq[1]
        sense[k + 1] = 5  # DAQP: equality (active + immutable)
    f = np.zeros(d + 1)
    f[-1] = -1.0
    x, _fv, flag, _info = daqp.solve(np.zeros((d + 1, d + 1)), f, M, bu, bl, sense, eps_prox=1e-2)
    if flag <= 0 or not np.all(np.isfinite(x)):
        return None, -np.inf
    return np.asarray(x[:d], float), float(x[-1])


def critical_region(qp: ParametricQP, active, box_A, box_b, r_min: float) -> Region | None:
    """The critical region of ``active`` (rows of ``G``), or None (LICQ fails / not full-dim)."""
    act = np.asarray(active, int)
    inact = np.setdiff1d(np.arange(qp.q), act)
    if act.size:
        GA, wA, WA = qp.G[act], qp.w[act], qp.W[act]
        HiGt = qp.Hinv @ GA.T
        M = GA @ HiGt
        if np.linalg.cond(M) > 1e12:
            return None
        Minv = np.linalg.inv(M)
        L = -Minv @ (WA + GA @ qp.HiF)
        l = -Minv @ wA
        K = -qp.HiF - HiGt @ L
        k = -HiGt @ l
        rows_A = [-L]
        rows_b = [l]
    else:
        K, k = -qp.HiF, np.zeros(qp.nu)
        rows_A, rows_b = [], []
    GI = qp.G[inact]
    rows_A.append(GI @ K - qp.W[inact])
    rows_b.append(qp.w[inact] - GI @ k)
    Ar = np.vstack(rows_A) if rows_A else np.zeros((0, qp.d))
    br = np.concatenate(rows_b)
    nrm = np.linalg.norm(Ar, axis=1)
    zero = nrm < 1e-10
    if np.any(br[zero] < -1e-9):
        return None  # a constant row that never holds: empty region
    Ar, br = Ar[~zero] / nrm[~zero, None], br[~zero] / nrm[~zero]
    A_all = np.vstack([Ar, box_A])
    b_all = np.concatenate([br, box_b])
    is_box = np.r_[np.zeros(len(br), bool), np.ones(len(box_b), bool)]
    center, radius = chebyshev(A_all, b_all)
    if center is None or radius < r_min:
        return None
    # redundancy removal (DAQP's minrep); ties between duplicate rows keep one
    red = np.asarray(daqp.minrep(A_all, b_all), bool)
    keep = ~red
    if not keep.any():
        return None
    return Region(tuple(int(a) for a in act), A_all[keep], b_all[keep], is_box[keep], K, k,
                  center, radius)


# --------------------------------------------------------------------------- point location

class Partition:
    """A set of critical regions with affine laws; point location and evaluation.

    ``evaluate(θ)`` returns ``(region, U)`` with ``U = K_r θ + k_r`` (the whole plan) or
    ``(-1, None)`` when no region holds ``θ`` (infeasible or unexplored).
    """

    def __init__(self, d, nu, n_out, theta_lo, theta_hi, A, b, offsets, K, k, active, info,
                 tol=1e-9, kernel="auto"):
        self.d, self.nu, self.n_out = int(d), int(nu), int(n_out)
        self.theta_lo, self.theta_hi = np.asarray(theta_lo, float), np.asarray(theta_hi, float)
        self.A = np.ascontiguousarray(A, float).reshape(-1, self.d)
        self.b = np.ascontiguousarray(b, float).reshape(-1)
        self.offsets = np.ascontiguousarray(offsets, np.int32)
        self.K = np.ascontiguousarray(K, float).reshape(-1, self.nu, self.d)
        self.k = np.ascontiguousarray(k, float).reshape(-1, self.nu)
        self.active = list(active)
        self.info = dict(info)
        self.tol = float(tol)
        self._prepare(kernel)

    @property
    def n_regions(self) -> int:
        return len(self.offsets) - 1

    def _prepare(self, kernel):
        self.Ab = np.ascontiguousarray(np.hstack([self.A, -self.b[:, None]]))
        self.KK = np.ascontiguousarray(np.concatenate([self.K, self.k[:, :, None]], axis=2))
        self._th = np.zeros(self.d + 1)
        self._th[-1] = 1.0
        self._U = np.zeros(self.nu)
        self._hint = -1
        lib = c_kernel() if kernel in ("auto", "c") and self.n_regions else None
        if kernel == "c" and lib is None:
            raise RuntimeError("the C point-location kernel is unavailable (no C compiler?)")
        self._lib = lib
        self.kernel = "c" if lib is not None else "numpy"
        if lib is not None:
            p = lambda a: ctypes.c_void_p(a.ctypes.data)  # noqa: E731
            self._args = (p(self.Ab), p(self.offsets), self.n_regions, self.d, p(self.KK),
                          self.nu)
            self._p_th, self._p_U = p(self._th), p(self._U)
            self._loc_args = (p(self.Ab), p(self.offsets), self.n_regions, self.d)
        self._starts = self.offsets[:-1].astype(np.intp)

    # single queries -------------------------------------------------------------
    def locate(self, theta, hint: int = -1) -> int:
        """Index of a region whose inequalities all hold at ``θ`` (within ``tol``), or −1."""
        if not self.n_regions:
            return -1
        if self._lib is not None:
            self._th[:self.d] = theta
            return int(self._lib.rampc_locate(*self._loc_args, self._p_th, self.tol, int(hint)))
        return self._locate_numpy(np.asarray(theta, float), hint)

    def _locate_numpy(self, theta, hint=-1):
        self._th[:self.d] = theta
        if 0 <= hint < self.n_regions:
            o0, o1 = self.offsets[hint], self.offsets[hint + 1]
            if (self.Ab[o0:o1] @ self._th).max() <= self.tol:
                return hint
        worst = np.maximum.reduceat(self.Ab @ self._th, self._starts)
        r = int(worst.argmin())
        return r if worst[r] <= self.tol else -1

    def evaluate(self, theta, hint: int | None = None):
        """``(region, U)`` at ``θ``; ``hint`` (default: the last region found) is tried first."""
        h = self._hint if hint is None else hint
        if self._lib is not None:
            self._th[:self.d] = theta
            r = self._lib.rampc_evaluate(*self._args, self._p_th, self.tol, h, self._p_U)
            if r < 0:
                return -1, None
            self._hint = r
            return r, self._U.copy()
        if not self.n_regions:
            return -1, None
        r = self._locate_numpy(np.asarray(theta, float), h)
        if r < 0:
            return -1, None
        self._hint = r
        return r, self.KK[r] @ self._th

    # batches --------------------------------------------------------------------
    def evaluate_batch(self, Theta, n_out: int | None = None, chunk: int = 1024):
        """Regions ``(B,)`` (−1 outside) and the first ``n_out`` entries of ``U`` ``(B, n_out)``
        (NaN outside) for a batch of parameters ``(B, d)``."""
        Theta = np.ascontiguousarray(Theta, float).reshape(-1, self.d)
        B = Theta.shape[0]
        n_out = self.n_out if n_out is None else int(n_out)
        regions = np.full(B, -1, np.int32)
        U = np.full((B, n_out), np.nan)
        if not self.n_regions or not B:
            return regions, U
        if self._lib is not None:
            p = lambda a: ctypes.c_void_p(a.ctypes.data)  # noqa: E731
            self._lib.rampc_evaluate_batch(*self._args, n_out, p(Theta), B, self.tol,
                                           p(regions), p(U))
            U[regions < 0] = np.nan
            return regions, U
        for s in range(0, B, chunk):
            T1 = np.hstack([Theta[s:s + chunk], np.ones((min(chunk, B - s), 1))])
            worst = np.maximum.reduceat(T1 @ self.Ab.T, self._starts, axis=1)
            r = worst.argmin(axis=1)
            ok = worst[np.arange(len(r)), r] <= self.tol
            r = np.where(ok, r, -1)
            regions[s:s + chunk] = r
            idx = np.flatnonzero(ok)
            U[s + idx] = np.einsum("bij,bj->bi", self.KK[r[idx], :n_out], T1[idx])
        return regions, U

    def locate_batch(self, Theta) -> np.ndarray:
        return self.evaluate_batch(Theta, n_out=1)[0]

    def region_rows(self, r: int):
        o0, o1 = self.offsets[r], self.offsets[r + 1]
        return self.A[o0:o1], self.b[o0:o1]

    # growth and cost ------------------------------------------------------------
    def with_region(self, reg: Region) -> Partition:
        """A new partition with ``reg`` appended (its law and rows; the info carried over)."""
        off = np.append(self.offsets, self.offsets[-1] + len(reg.b))
        return Partition(self.d, self.nu, self.n_out, self.theta_lo, self.theta_hi,
                         np.vstack([self.A, reg.A]), np.concatenate([self.b, reg.b]), off,
                         np.concatenate([self.K, reg.K[None]]), np.vstack([self.k, reg.k[None]]),
                         [*self.active, reg.active], self.info, self.tol, self.kernel)

    def worst_case_ops(self, n_out: int | None = None) -> dict:
        """Worst-case arithmetic of one evaluation (every region scanned, θ in the last one):
        ``d`` multiply–adds and one compare per row, then ``d`` multiply–adds per output."""
        n_out = self.n_out if n_out is None else n_out
        rows = int(self.offsets[-1])
        return {"multiply_adds": rows * self.d + n_out * self.d, "comparisons": rows,
                "rows": rows, "regions": self.n_regions}
