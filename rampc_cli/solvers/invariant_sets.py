"""Disturbance set of one sampling period and the mRPI outer approximation of tube MPC.

**One period's disturbance.** Over a held interval ``[0, δ)`` the sampled error system of
``ẋ = A x + B u + Δ(t, x)`` receives ``w = ∫_0^δ e^{A(δ−s)} Δ(s) ds`` with ``Δ(s) ∈ Ω =
B(θ)`` (Yang 2021 (2.6)–(2.7)). The set ``W`` of all such ``w`` (Δ any measurable
selection of Ω, time-varying inside the interval) is convex, symmetric, with support
function ``h_W(c) = θ ∫_0^δ ‖e^{Aᵀτ} c‖ dτ`` (the integrand is maximised pointwise by
``Δ(s) = θ e^{Aᵀ(δ−s)}c/‖·‖``). Each ``h_W(c)`` is bounded from above, provably, by the
midpoint rule plus its remainder for a Lipschitz integrand, ``∫ g ≤ hΣg(τ_mid) + L δ h/4``
with ``L = ‖A‖ e^{‖A‖δ}‖c‖`` (``|g'| ≤ ‖A‖ ‖e^{Aᵀτ}‖ ‖c‖ ≤ L``), 256 intervals
(:func:`period_disturbance_support`; tight to 0.02 %, tested against an ODE solver). The
set used is a zonotope ``W̄ ⊇ W`` (:func:`period_disturbance_zonotope`): for ``n = 2`` a
``2k``-gon whose facet offsets are those bounds (an LP; ``k = 4``, the octagon, by
default; on the aircraft it makes ``KZ`` 16 % smaller than the bounding box does), for
other ``n`` the bounding box ``{|w_l| ≤ h_W(e_l)}``.

**mRPI outer approximation** (Raković, Kerrigan, Kouramas, Mayne 2005, IEEE TAC 50(3),
Algorithm 1) for ``e⁺ = A_K e + w``, ``w ∈ W̄``, ``A_K = A_d + B_d K`` Schur: choose the
smallest ``s`` with ``A_K^s W̄ ⊆ α W̄`` and ``α/(1−α) · M(s) ≤ ε`` where
``α(s) = max_j h_W̄((A_K^s)ᵀ f_j)/g_j`` over the facets ``f_jᵀw ≤ g_j`` of ``W̄`` (exact for a
polytope, RKKM eq. (11)) and ``M(s) = max_l Σ_{i<s} h_W̄((A_K^i)ᵀ e_l)`` (RKKM eq. (13),
∞-norm ball). Then

    Z = (1 − α)^{−1} ⊕_{i=0}^{s−1} A_K^i W̄

is robust positively invariant and ``F_∞ ⊆ Z ⊆ F_∞ ⊕ B_∞(ε)`` (RKKM Theorems 1–2). ``Z``
is a zonotope with generators ``(1−α)^{−1}[A_K^0 G_W, …, A_K^{s−1} G_W]``, so
``h_Z(c) = ‖Gᵀc‖₁`` exactly (:class:`Zonotope`), which is all that box tightening
``X ⊖ Z``, ``U ⊖ K Z`` needs, and ``x − z ∈ Z ⇔ x − z = Gξ, ‖ξ‖_∞ ≤ 1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rampc_cli.config.lazy import lazy

sla = lazy("scipy.linalg")  # on first use (loading a scenario needs none)


def period_disturbance_support(A: np.ndarray, theta: float, dt: float, dirs,
                               intervals: int = 256) -> np.ndarray:
    """Upper bounds on ``h_W(c)`` for each row ``c`` of ``dirs`` (provable, see the module doc)."""
    A = np.asarray(A, float)
    C = np.atleast_2d(np.asarray(dirs, float))
    h = dt / intervals
    taus = (np.arange(intervals) + 0.5) * h
    # e^{Aτ};  e^{Aᵀτ}c = (cᵀe^{Aτ})ᵀ; one expm per τ (scipy's batched expm: the same bits,
    # ~100× slower)
    E = np.stack([sla.expm(A * tau) for tau in taus])
    g = np.linalg.norm(np.einsum("di,kij->kdj", C, E), axis=2)  # (intervals, dirs)
    a = float(np.linalg.norm(A, 2))
    L = a * np.exp(a * dt) * np.linalg.norm(C, axis=1)
    return theta * (h * g.sum(axis=0) + L * dt * h / 4.0)


def period_disturbance_box(A: np.ndarray, theta: float, dt: float,
                           intervals: int = 256) -> np.ndarray:
    """Half-widths ``b`` with ``W ⊆ {|w_l| ≤ b_l}`` for ``‖Δ(s)‖ ≤ θ`` on ``[0, δ)`` (provable)."""
    n = np.asarray(A).shape[0]
    return period_disturbance_support(A, theta, dt, np.eye(n), intervals)


def period_disturbance_zonotope(A: np.ndarray, theta: float, dt: float, k: int = 4):
    """A symmetric zonotope ``W̄ ⊇ W`` and its facets ``(F, g)``, ``W̄ = {w : |F w| ≤ g}``.

    ``n = 2``: ``k`` generators along the angles ``jπ/k`` (a ``2k``-gon, ``k = 2`` is the box);
    a planar zonotope's facets are normal to its generators, so ``W ⊆ W̄`` iff
    ``h_W(n_j) ≤ h_W̄(n_j)`` for the ``k`` normals ``n_j``: the generator lengths are the LP
    ``min Σμ s.t. Σ_i μ_i |g_iᵀn_j| ≥ h_W(n_j)``, ``μ ≥ 0`` (HiGHS), with ``h_W(n_j)`` the
    provable upper bounds of :func:`period_disturbance_support`. Other ``n``: the box.
    """
    from scipy.optimize import linprog

    n = np.asarray(A).shape[0]
    if n != 2 or k <= 2:
        b = period_disturbance_box(A, theta, dt)
        return Zonotope(np.diag(b)), (np.eye(n), b)
    ang = np.arange(k) * np.pi / k
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)  # unit generator directions
    normals = np.stack([-dirs[:, 1], dirs[:, 0]], axis=1)
    hw = period_disturbance_support(A, theta, dt, normals)
    M = np.abs(normals @ dirs.T)  # M[j, i] = |g_iᵀ n_j|
    res = linprog(np.ones(k), A_ub=-M, b_ub=-hw, bounds=[(0, None)] * k, method="highs")
    if res.status != 0:
        raise ValueError(f"no zonotope bound for W ({res.message})")
    G = dirs.T * res.x[None, :]
    keep = res.x > 1e-12 * res.x.max()
    W = Zonotope(G[:, keep])
    return W, (normals, W.support(normals))


@dataclass
class Zonotope:
    """``{c + G ξ : ‖ξ‖_∞ ≤ 1}`` (centre ``c``, generators the columns of ``G``)."""

    G: np.ndarray
    c: np.ndarray | None = None

    def __post_init__(self):
        self.G = np.atleast_2d(np.asarray(self.G, float))
        self.c = np.zeros(self.G.shape[0]) if self.c is None else np.asarray(self.c, float)

    def support(self, d) -> np.ndarray:
        """``h(d) = dᵀc + ‖Gᵀd‖₁`` for one direction (n,) or many (k, n)."""
        d = np.asarray(d, float)
        return d @ self.c + np.abs(d @ self.G).sum(axis=-1)

    def half_widths(self) -> np.ndarray:
        """Of the bounding box (about the centre): ``h(e_l)`` per coordinate."""
        return np.abs(self.G).sum(axis=1)

    def linear_map(self, M) -> Zonotope:
        M = np.atleast_2d(np.asarray(M, float))
        return Zonotope(M @ self.G, M @ self.c)

    def facets_2d(self) -> tuple[np.ndarray, np.ndarray]:
        """Planar zonotope (centre 0): ``{z : |N z| ≤ h}`` exactly, one unit normal per distinct
        generator direction (a planar zonotope's facets are normal to its generators)."""
        if self.G.shape[0] != 2:
            raise ValueError("facets_2d needs a planar zonotope")
        G = self.G[:, np.linalg.norm(self.G, axis=0) > 0]
        ang = np.mod(np.arctan2(G[1], G[0]), np.pi)
        ang = np.unique(np.round(ang, 9))
        ang = ang[np.concatenate([[True], np.diff(ang) > 1e-9])]
        normals = np.stack([-np.sin(ang), np.cos(ang)], axis=1)
        return normals, self.support(normals)

    def contains(self, x, tol: float = 1e-9) -> bool:
        """Exact membership by an LP (HiGHS): ``x − c = Gξ, ‖ξ‖_∞ ≤ 1``."""
        from scipy.optimize import linprog

        n, k = self.G.shape
        res = linprog(np.zeros(k), A_eq=self.G, b_eq=np.asarray(x, float) - self.c,
                      bounds=[(-1.0 - tol, 1.0 + tol)] * k, method="highs")
        return res.status == 0


@dataclass
class MrpiApproximation:
    """The RKKM outer ε-approximation ``Z`` of the mRPI set of ``e⁺ = A_K e + w``, ``w ∈ W̄``."""

    Z: Zonotope
    s: int
    alpha: float
    epsilon: float
    w_box: np.ndarray  # b: W̄ = {|w_l| ≤ b_l}


def mrpi_outer(A_K: np.ndarray, W: Zonotope, facets, epsilon: float = 1e-3,
               s_max: int = 10_000) -> MrpiApproximation:
    """RKKM Algorithm 1 for a symmetric zonotope ``W̄ = {|F w| ≤ g}`` (``facets = (F, g)``,
    ``g > 0``) and Schur ``A_K``: ``α(s) = max_j h_{A_K^s W̄}(f_j)/g_j`` (RKKM (11), exact
    for a polytope), ``M(s) = max_l Σ_{i<s} h_W̄((A_K^i)ᵀe_l)`` (RKKM (13))."""
    A_K = np.asarray(A_K, float)
    F, g = (np.atleast_2d(np.asarray(facets[0], float)), np.asarray(facets[1], float))
    n = A_K.shape[0]
    rho = max(abs(np.linalg.eigvals(A_K)))
    if rho >= 1.0:
        raise ValueError(f"A + BK is not Schur (spectral radius {rho:.6g} ≥ 1): no bounded RPI set")
    if np.any(g <= 0):
        raise ValueError("the disturbance set must contain 0 in its interior (else Z = {0})")
    Wg = W.G
    P = np.eye(n)  # A_K^s
    gens = []
    Ms = np.zeros(n)  # Σ_{i<s} h_W̄((A_K^i)ᵀ e_l)
    for s in range(1, s_max + 1):
        gens.append(P @ Wg)
        Ms += np.abs(P @ Wg).sum(axis=1)
        P = A_K @ P
        alpha = float(np.max(np.abs(F @ P @ Wg).sum(axis=1) / g))
        if alpha < 1.0 and alpha / (1.0 - alpha) * Ms.max() <= epsilon:
            G = np.hstack(gens) / (1.0 - alpha)
            return MrpiApproximation(Zonotope(G), s, alpha, epsilon, W.half_widths())
    raise ValueError(f"no ε-approximation with s ≤ {s_max} (ε = {epsilon})")


def lqr_gain(Ad, Bd, Qd, Rd, Nd=None) -> np.ndarray:
    """``K`` of ``u = K x`` minimising ``Σ xᵀQx + 2xᵀNu + uᵀRu`` on ``x⁺ = A x + B u`` (DARE)."""
    Nd = np.zeros((Ad.shape[0], Bd.shape[1])) if Nd is None else Nd
    P = sla.solve_discrete_are(Ad, Bd, Qd, Rd, s=Nd)
    return -np.linalg.solve(Rd + Bd.T @ P @ Bd, Bd.T @ P @ Ad + Nd.T)
