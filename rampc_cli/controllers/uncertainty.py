"""Uncertainty bounds and predicted uncertainty sets of AMPC (Yang 2021, Ch. 2; docs/algorithms.md §2).

From the constants of Assumption 1, which the scenario gives (``l_Δ, l_t, b_Δ, l_Δt, b_Δt,
l_Δx, b_Δx``), and the plant constants (``X̄ = max_X ‖x‖``, ``F̄ = max_{X×U} ‖f‖``,
``Ū = max_U ‖u‖``, ``l_x``, ``l_u``; :meth:`PlantConstants.from_plant`):

- ``θ = l_Δ X̄ + b_Δ``, ``Ω = B(θ)``                                         (2.6)–(2.7)
- ``r = l_Δt X̄ + b_Δt + (l_Δx X̄ + b_Δx)(F̄ + θ)``                            (2.11)
- ``γ(T_s) = 2 r T_s + (1 − e^{−a T_s}) θ``,  ``Υ(T_s) = a / (e^{a T_s} − 1)``  (2.11), (2.9)
- ``ξ = l_u Ū + b_Δ``
- ``φ(x_k, τ) = γ + l_Δ (‖x_k‖ + ξ/(l_x + l_Δ)) (e^{(l_x + l_Δ) τ} − 1) + l_t τ``
- ``Ŵ_k(t) = B(σ̂(t_k), φ(x_k, t − t_k))``                                  (2.15)
- ``W_k(t) = Ω ∩ Ŵ_k(t) ∩ Ŵ_{k−1}(t)``, ``Ŵ_{−1} = Ω``                       (2.16)

**Outer approximation of W_k(t).** An intersection of balls is not a ball. On each
horizon interval ``[t_k + iδ, t_k + (i+1)δ)`` we use ONE ball that provably contains
``W_k(t)`` for every ``t`` of the interval:

1. every radius is non-decreasing in ``t`` and the centres are fixed, so
   ``W_k(t) ⊆ Ω ∩ B(c_k, φ_k⁺) ∩ B(c_{k−1}, φ_{k−1}⁺)`` with ``φ⁺`` the radius at the
   interval's end (the supremum over the half-open interval);
2. that intersection of three balls is bounded by intersecting pairwise, each time
   replacing the lens ``B_1 ∩ B_2`` by its smallest enclosing ball (:func:`lens_ball`):
   with ``d = ‖c_2 − c_1‖`` and the radical plane at distance
   ``a = (d² + r_1² − r_2²)/(2d)`` from ``c_1``, the lens is
   ``(B_1 ∩ {s ≥ a}) ∪ (B_2 ∩ {s ≤ a})`` (``s`` the coordinate along ``c_2 − c_1``).
   If ``0 ≤ a ≤ d`` both caps are at most hemispheres and lie in the ball of radius
   ``h = √(r_1² − a²)`` centred at ``c_1 + a û`` (for ``q`` in the first cap,
   ``‖q − p‖² = ‖q‖² − 2a q_s + a² ≤ r_1² − a²``; the same for the other cap); it is the
   smallest such ball because the lens contains the disc of radius ``h``. If ``a < 0``
   (``a > d``) the lens contains a great disc of ``B_1`` (``B_2``) and lies in it, so
   ``B_1`` (``B_2``) is the smallest enclosing ball. Containment cases are the limits.
   Every step contains its input, so the chain contains the triple intersection; we try
   the three pairing orders and keep the smallest ball.

Disjoint balls mean a bound was violated (noise, a wrong constant): the intersection is
then replaced by ``Ω`` (which only Assumption 1 backs) and an event is raised.

**At ``t_k < T_s``** the estimator has not yet completed one sample: Lemma 1's proof
covers ``t ≥ T_s`` only (σ̂ = 0 on ``[0, T_s)`` while ``‖Δ(0, x_0)‖`` may be up to θ), so
``Ŵ_k := Ω`` there. ``Ŵ_{k−1}(t)`` is only used on ``[t_{k−1}, t_{k−1} + T)`` where
(2.15) defines it; beyond (the last interval of horizon k) it is ``Ω``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass

import numpy as np

from rampc_cli.plants.base import Box, Plant


def upsilon(a: float, T_s: float) -> float:
    """Adaptation gain ``Υ(T_s) = a / (e^{a T_s} − 1)`` of the piecewise-constant law (2.9)."""
    return float(a / np.expm1(a * T_s))


def gamma(r: float, theta: float, a: float, T_s: float) -> float:
    """Estimation error bound ``γ(T_s) = 2 r T_s + (1 − e^{−a T_s}) θ`` of Lemma 1 (2.11)."""
    return float(2.0 * r * T_s - np.expm1(-a * T_s) * theta)


@dataclass(frozen=True)
class DeltaConstants:
    """The constants of Assumption 1 (2.4)–(2.5) for the scenario's Δ (the scenario gives them)."""

    l_delta: float
    l_t: float
    b_delta: float
    l_delta_t: float
    b_delta_t: float
    l_delta_x: float
    b_delta_x: float


@dataclass(frozen=True)
class PlantConstants:
    """``X̄``, ``F̄``, ``Ū`` and the Lipschitz constants ``l_x``, ``l_u`` of (2.3)."""

    X_bar: float
    F_bar: float
    U_bar: float
    l_x: float
    l_u: float
    F_bar_exact: bool = True  # exact (linear f) or certified; False when F̄ was sampled

    @classmethod
    def from_plant(cls, plant: Plant, **overrides) -> PlantConstants:
        """Compute from the plant's boxes; ``overrides`` (not None) replace computed values.

        ``X̄``, ``Ū``: the max of a norm over a box is at a vertex (exact).
        ``F̄``: for linear ``f`` the max of the convex ``‖Ax + Bu‖`` over the box ``X × U``
        is at one of its ``2^{n+m}`` vertices (exact); for nonlinear ``f`` the certified
        upper bound (:func:`max_norm_f`).
        """
        ov = {k: v for k, v in overrides.items() if v is not None}
        X_bar = ov.get("X_bar", plant.X.max_norm())
        U_bar = ov.get("U_bar", plant.U.max_norm())
        exact = True
        if "F_bar" in ov:
            F_bar = ov["F_bar"]
        else:
            F_bar, exact = max_norm_f(plant)
        for name in ("l_x", "l_u"):
            if name not in ov and name not in plant.constants:
                raise ValueError(f"plant '{plant.name}' has no constant {name}: give it in the "
                                 f"controller's uncertainty section")
        return cls(float(X_bar), float(F_bar), float(U_bar),
                   float(ov.get("l_x", plant.constants.get("l_x", np.nan))),
                   float(ov.get("l_u", plant.constants.get("l_u", np.nan))), exact)


def box_vertices(box: Box) -> np.ndarray:
    if not (np.all(np.isfinite(box.lower)) and np.all(np.isfinite(box.upper))):
        raise ValueError("the bounds need bounded X and U boxes")
    return np.array(list(itertools.product(*zip(box.lower, box.upper))), float)


def max_norm_f(plant: Plant, grid: int = 7) -> tuple[float, bool]:
    """``max_{X×U} ‖f(x, u)‖``: exact (vertices) for linear plants; otherwise the certified
    upper bound (interval branch and bound, ``solvers.certified``; ``True``: a proven bound);
    sampled (``False``) only when no certificate can be made."""
    Vx, Vu = box_vertices(plant.X), box_vertices(plant.U)
    if plant.is_linear:
        vals = [np.linalg.norm(plant.A @ x + plant.B @ u) for x in Vx for u in Vu]
        return float(max(vals)), True
    from rampc_cli.solvers.certified import NotCertifiable, certify_constant

    try:
        cert = certify_constant(plant.f, plant.X, plant.U, "f_max", "2", rel_gap=0.05, budget=10.0)
        if cert.finite:
            return float(cert.upper), True
    except NotCertifiable:
        pass
    axes = [np.linspace(lo, hi, grid) for lo, hi in zip(np.r_[plant.X.lower, plant.U.lower],
                                                         np.r_[plant.X.upper, plant.U.upper])]
    pts = np.array(list(itertools.product(*axes)))
    n = plant.n
    F = np.asarray(plant.f.map(len(pts))(pts[:, :n].T, pts[:, n:].T), float)  # one call
    return float(np.linalg.norm(F, axis=0).max()), False


@dataclass(frozen=True)
class Bounds:
    """Every derived constant of docs/algorithms.md §2 for one (Δ, plant, a, T_s)."""

    theta: float
    r: float
    gamma: float
    xi: float
    upsilon: float
    a: float
    T_s: float
    delta: DeltaConstants
    plant: PlantConstants

    @classmethod
    def compute(cls, dc: DeltaConstants, pc: PlantConstants, a: float, T_s: float) -> Bounds:
        theta = dc.l_delta * pc.X_bar + dc.b_delta  # (2.6)
        r = (dc.l_delta_t * pc.X_bar + dc.b_delta_t
             + (dc.l_delta_x * pc.X_bar + dc.b_delta_x) * (pc.F_bar + theta))  # (2.11)
        xi = pc.l_u * pc.U_bar + dc.b_delta
        return cls(float(theta), float(r), gamma(r, theta, a, T_s), float(xi),
                   upsilon(a, T_s), float(a), float(T_s), dc, pc)

    @classmethod
    def from_dict(cls, d: dict) -> Bounds:
        """Inverse of :meth:`as_dict` (e.g. a logged ``/controller/bounds`` message)."""
        def pick(tp):
            return tp(**{f: d[f] for f in tp.__dataclass_fields__ if f in d})
        nan = float("nan")
        return cls(d["theta"], d["r"], d.get("gamma", nan), d["xi"], d.get("upsilon", nan),
                   d.get("a", nan), d.get("T_s", nan), pick(DeltaConstants), pick(PlantConstants))

    def phi(self, xk_norm: float, tau) -> np.ndarray:
        """Radius ``φ(x_k, τ)`` of ``Ŵ_k(t_k + τ)`` (2.15); vectorised over ``τ ≥ 0``."""
        tau = np.asarray(tau, float)
        L = self.plant.l_x + self.delta.l_delta
        # l_Δ (‖x‖ + ξ/L)(e^{Lτ} − 1), written with expm1(Lτ)/L → τ as L → 0
        growth = tau if L == 0 else np.expm1(L * tau) / L
        state = 0.0 if L == 0 else xk_norm * np.expm1(L * tau)
        return self.gamma + self.delta.l_delta * (state + self.xi * growth) + self.delta.l_t * tau

    def as_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("theta", "r", "gamma", "xi", "upsilon", "a", "T_s")}
        d.update(asdict(self.delta))
        d.update({k: v for k, v in asdict(self.plant).items()})
        return d

    def summary(self) -> str:
        p = self.plant
        return (f"AMPC bounds: θ = {self.theta:.6g}, r = {self.r:.6g}, γ(T_s) = {self.gamma:.6g}, "
                f"ξ = {self.xi:.6g}, Υ(T_s) = {self.upsilon:.6g} (a = {self.a:g}, "
                f"T_s = {self.T_s:g}); X̄ = {p.X_bar:.6g}, F̄ = {p.F_bar:.6g}"
                f"{'' if p.F_bar_exact else ' (sampled)'}, Ū = {p.U_bar:.6g}, "
                f"l_x = {p.l_x:.6g}, l_u = {p.l_u:.6g}")


# --------------------------------------------------------------------------- ball geometry


@dataclass
class Ball:
    centre: np.ndarray
    radius: float

    def __post_init__(self):
        self.centre = np.asarray(self.centre, float)

    def contains(self, w, tol: float = 1e-9) -> np.ndarray:
        w = np.atleast_2d(np.asarray(w, float))
        return np.linalg.norm(w - self.centre, axis=1) <= self.radius + tol


def lens_ball(b1: Ball, b2: Ball, tol: float = 1e-12) -> tuple[Ball | None, float]:
    """Smallest ball containing ``B_1 ∩ B_2`` (module docstring), or ``None`` if disjoint.

    Returns ``(ball, gap)`` with ``gap = d − r_1 − r_2`` (> 0 when disjoint).
    """
    c1, c2 = b1.centre, b2.centre
    r1, r2 = float(b1.radius), float(b2.radius)
    v = c2 - c1
    d = math.sqrt(float(v @ v))
    gap = d - r1 - r2
    if d + r2 <= r1 + tol:  # B2 ⊆ B1 (also d = 0)
        return (b2 if r2 <= r1 else b1), gap
    if d + r1 <= r2 + tol:  # B1 ⊆ B2
        return b1, gap
    if gap > 0:
        return None, gap
    a = (d * d + r1 * r1 - r2 * r2) / (2.0 * d)
    if a <= 0:
        return b1, gap
    if a >= d:
        return b2, gap
    return Ball(c1 + (a / d) * v, math.sqrt(max(r1 * r1 - a * a, 0.0))), gap


def intersection_ball(omega: Ball, others: list[Ball], tol: float = 1e-6):
    """Outer ball of ``Ω ∩ others…`` (best of the pairing orders) and the gaps found.

    The lens bound is symmetric in its two balls, so only the choice of the first pair
    matters for three balls (three orders). A disjoint pair (beyond ``tol`` relative to
    the radii) cannot happen when every bound holds: the intersection is then replaced
    by ``Ω`` and the gap returned.
    """
    balls = [omega] + list(others)
    if len(balls) == 1:
        return omega, []
    best, gaps = None, []
    for order in itertools.permutations(range(len(balls))):
        if order[0] > order[1]:
            continue
        cur = balls[order[0]]
        for j in order[1:]:
            nxt, gap = lens_ball(cur, balls[j])
            if nxt is None:
                if gap > tol * (1.0 + cur.radius + balls[j].radius):
                    gaps.append(gap)
                cur = None
                break
            cur = nxt
        if cur is not None and (best is None or cur.radius < best.radius):
            best = cur
    if best is None or gaps:  # an empty intersection: only Ω is still backed by Assumption 1
        return omega, gaps
    return best, gaps


@dataclass
class SetPrediction:
    """``W_k(t)`` per horizon interval: outer ball centres (N, n) and radii (N,), and the
    radius of ``Ŵ_k`` on the grid ``t_k + iδ`` (N+1,)."""

    centres: np.ndarray
    radii: np.ndarray
    what_radius: np.ndarray
    what_centre: np.ndarray
    events: list[tuple[str, str]]


class SetPredictor:
    """Predicts ``W_k(t)`` (2.16) over each re-plan's horizon; remembers ``Ŵ_{k−1}``."""

    def __init__(self, bounds: Bounds, N: int, dt: float, n: int, adaptive: bool = True):
        self.b, self.N, self.dt, self.n, self.adaptive = bounds, N, dt, n, adaptive
        self.omega = Ball(np.zeros(n), bounds.theta)
        self.reset()

    def reset(self) -> None:
        self._prev = None  # (t_{k-1}, centre, ‖x_{k-1}‖) or None for Ŵ_{k-1} = Ω

    def predict(self, t_k: float, x_k, sigma_hat) -> SetPrediction:
        N, dt, b = self.N, self.dt, self.b
        grid = np.arange(N + 1) * dt
        events: list[tuple[str, str]] = []
        if not self.adaptive:  # min-max baseline: W ≡ Ω
            return SetPrediction(np.zeros((N, self.n)), np.full(N, b.theta),
                                 np.full(N + 1, b.theta), np.zeros(self.n), events)
        xk_norm = float(np.linalg.norm(x_k))
        informed = t_k >= b.T_s * (1 - 1e-9)  # Lemma 1 holds from t = T_s on
        if informed:
            c_k = np.asarray(sigma_hat, float).copy()
            what = b.phi(xk_norm, grid)
        else:
            c_k = np.zeros(self.n)
            what = np.full(N + 1, np.inf)
        centres, radii = np.zeros((N, self.n)), np.zeros(N)
        bad_gap = 0.0
        if self._prev is not None:
            t_prev, c_prev, xn_prev = self._prev
            tau_prev = t_k + grid[1:] - t_prev  # ends of the intervals, from t_{k−1}
            phi_prev = b.phi(xn_prev, tau_prev)
        for i in range(N):
            others = []
            if informed:
                others.append(Ball(c_k, float(what[i + 1])))
            if self._prev is not None and tau_prev[i] <= N * dt * (1 + 1e-12):
                others.append(Ball(c_prev, float(phi_prev[i])))
            ball, gaps = intersection_ball(self.omega, others)
            if gaps:
                bad_gap = max(bad_gap, max(gaps))
            centres[i], radii[i] = ball.centre, ball.radius
        if bad_gap > 0:
            events.append(("warning", f"t={t_k:.3f}s: predicted uncertainty sets are disjoint "
                           f"(gap {bad_gap:.3g}): a bound of Assumption 1 / Lemma 1 does not "
                           f"hold; using Ω there"))
        self._prev = (t_k, c_k, xk_norm) if informed else None
        if not informed:
            what = np.full(N + 1, b.theta)
        return SetPrediction(centres, radii, what, c_k, events)
