"""Ch. 4 Assumption 1 on a box, certified: the terminal law ``h`` and the one-step map (4.23).

``h(x) = sat_U(−B⁺(x/T + f(x)))`` — the dissertation's law (§4.7) saturated to ``U``, which is
also EAMPC's ``terminal_law`` fallback — so ``h(x) ∈ U`` everywhere ((4.22)'s ``X_U``
condition then reduces to ``X̄_N ⊕ B(γ_{N−1}) ⊆ X̄_{N−1}``) and ``h(0) = 0`` iff ``B⁺f(0) = 0``.
With ``a = x + Tf(x)``, ``v = −B⁺a/T`` and the dead zone ``dz(v) = v − sat_U(v)``::

    g(x) = x + BTh(x) + Tf(x) = (I − BB⁺) a − T B dz(v)

(4.23) asks ``g(S) ⊆ X̄_N ⊖ B(Tφ(NT))`` on ``S = X̄_N ⊕ B(γ_{N−1})``. :func:`enclose_step`
encloses ``g`` over a box: the linear parts in ``x`` exactly (centre ± |M|·radius), ``f`` by
the outward-rounded interval arithmetic of :mod:`rampc_cli.solvers.certified`, ``dz`` by its
monotonicity; :func:`certify_step` bisects the boxes whose enclosure is not inside the target
(widest side first) until all are, or a point evaluation shows a real violation, or the
budget is spent. The same enclosures bound (4.25)'s ``d = sup_S V_f(g) − V_f(x) + L(x, h)``.
A box ``⊕ B(r)`` is taken as the box grown by ``r`` (exact for ∞, a superset for the 2-norm:
sound); a box ``⊖ B(r)`` is the box shrunk by ``r`` (exact in both norms).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

REL = 1e-12  # outward widening of the float sums below (a few ulp of every term)


def _lin(M, lo, hi):
    """Exact range of ``M x`` over the boxes ``[lo, hi]`` (K, n) → (K, m) each, widened."""
    c, r = (lo + hi) / 2, (hi - lo) / 2
    mid, rad = c @ M.T, r @ np.abs(M).T
    w = REL * (np.abs(c) @ np.abs(M).T + rad) + 1e-300
    return mid - rad - w, mid + rad + w


def _imv(M, lo, hi):
    """Range of ``M y`` for ``y`` in the interval vectors ``[lo, hi]`` (midpoint–radius)."""
    return _lin(M, lo, hi)


@dataclass
class StepModel:
    """``T``, ``B``, ``U`` and the interval program of the drift ``f`` of one plant."""

    T: float
    B: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    prog: object  # certified.Program of x ↦ f(x)
    drift_numpy: object

    @classmethod
    def of(cls, plant, T: float) -> StepModel:
        from rampc_cli.solvers.certified import Program, constant_function

        fun = constant_function(plant.drift, plant.n, 0, "f_max")
        return cls(float(T), np.asarray(plant.input_matrix, float), np.asarray(plant.U.lower, float),
                   np.asarray(plant.U.upper, float), Program.of(fun), plant.drift_numpy)

    @property
    def Bp(self) -> np.ndarray:
        return np.linalg.pinv(self.B)

    def h(self, x) -> np.ndarray:
        """The saturated terminal law at a point."""
        x = np.asarray(x, float)
        return np.clip(-self.Bp @ (x / self.T + self.drift_numpy(x)), self.u_lo, self.u_hi)

    def g(self, x) -> np.ndarray:
        """``x + BTh(x) + Tf(x)`` at a point."""
        x = np.asarray(x, float)
        return x + self.T * (self.B @ self.h(x)) + self.T * self.drift_numpy(x)

    def enclose_step(self, lo, hi):
        """Enclosures of ``g`` and of ``h`` over each box: ``(g_lo, g_hi, h_lo, h_hi)``."""
        lo, hi = np.atleast_2d(lo), np.atleast_2d(hi)
        n, T, B, Bp = lo.shape[1], self.T, self.B, self.Bp
        FL, FH = self.prog.enclose(lo, hi)
        FL, FH = FL.reshape(len(lo), n), FH.reshape(len(lo), n)
        Pp = np.eye(n) - B @ Bp
        # (I − BB⁺) a = (I − BB⁺) x + T (I − BB⁺) f
        a1, a2 = _lin(Pp, lo, hi)
        b1, b2 = _imv(T * Pp, FL, FH)
        # v = −B⁺x/T − B⁺f
        v1, v2 = _lin(-Bp / T, lo, hi)
        w1, w2 = _imv(-Bp, FL, FH)
        vl, vh = v1 + w1, v2 + w2
        dl = vl - np.clip(vl, self.u_lo, self.u_hi)  # dz is non-decreasing
        dh = vh - np.clip(vh, self.u_lo, self.u_hi)
        c1, c2 = _imv(-T * B, dl, dh)
        lo_g, hi_g = a1 + b1 + c1, a2 + b2 + c2
        w = REL * (np.abs(a1) + np.abs(a2) + np.abs(b1) + np.abs(b2) + np.abs(c1) + np.abs(c2))
        return lo_g - w, hi_g + w, np.clip(vl, self.u_lo, self.u_hi), np.clip(vh, self.u_lo, self.u_hi)


@dataclass
class StepCertificate:
    """Outcome of :func:`certify_step`: ``holds`` (every box's enclosure is inside the target),
    ``violation`` (a point of S whose ``g`` leaves the target, else ``None``), the boxes used
    and the enclosure of ``g(S)``."""

    holds: bool
    boxes: int
    g_lo: np.ndarray
    g_hi: np.ndarray
    violation: np.ndarray | None
    worst: float  # largest excess of an enclosure over the target (≤ 0 when it holds)
    d_bound: float  # (4.25) d̄ (nan unless weights were given)


def _quad_hi(M, lo, hi):
    mag = np.maximum(np.abs(lo), np.abs(hi))
    return np.einsum("ki,ij,kj->k", mag, np.abs(M), mag) * (1 + 1e-12)


def _quad_lo(M, lo, hi):
    mag = np.maximum(np.abs(lo), np.abs(hi))
    mig = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(np.abs(lo), np.abs(hi)))
    d = np.diag(M)
    off = np.abs(M - np.diag(d))
    v = mig ** 2 @ d - np.einsum("ki,ij,kj->k", mag, off, mag)
    return np.maximum(v, 0.0) * (1 - 1e-12)


def certify_step(model: StepModel, S_lo, S_hi, t_lo, t_hi, max_boxes: int = 20000,
                 weights=None) -> StepCertificate:
    """Is ``g(S) ⊆ [t_lo, t_hi]``? Bisection of ``S = [S_lo, S_hi]`` (module docstring).
    ``weights = (Q, R, P, w)`` also bounds (4.25)'s ``d`` with ``L = w(xᵀQx + uᵀRu)``, ``V_f = xᵀPx``."""
    S_lo, S_hi = np.asarray(S_lo, float), np.asarray(S_hi, float)
    t_lo, t_hi = np.asarray(t_lo, float), np.asarray(t_hi, float)
    todo = [(S_lo[None], S_hi[None])]
    done_lo, done_hi, used, d_bound = [], [], 1, -np.inf
    worst = -np.inf
    while todo:
        lo = np.vstack([b[0] for b in todo])
        hi = np.vstack([b[1] for b in todo])
        todo = []
        gl, gh, hl, hh = model.enclose_step(lo, hi)
        excess = np.maximum(gh - t_hi, t_lo - gl).max(axis=1)
        ok = excess <= 0
        if ok.any():
            worst = max(worst, float(excess[ok].max()))
        if weights is not None:
            Q, R, P, w = weights
            d = _quad_hi(P, gl, gh) + w * (_quad_hi(Q, lo, hi) + _quad_hi(R, hl, hh)) - _quad_lo(P, lo, hi)
            d_bound = max(d_bound, float(d[ok].max()) if ok.any() else -np.inf)
        done_lo.append(gl[ok])
        done_hi.append(gh[ok])
        if ok.all():
            continue
        bad_lo, bad_hi = lo[~ok], hi[~ok]
        mids = (bad_lo + bad_hi) / 2
        for x in mids:
            gx = model.g(x)
            if np.any(gx > t_hi) or np.any(gx < t_lo):
                return StepCertificate(False, used, gl.min(0), gh.max(0), x,
                                       float(np.max(np.maximum(gx - t_hi, t_lo - gx))), np.nan)
        if used + 2 * len(bad_lo) > max_boxes:
            return StepCertificate(False, used, gl.min(0), gh.max(0), None, float(excess.max()), np.nan)
        for a, b in zip(bad_lo, bad_hi):
            j = int(np.argmax(b - a))
            m = (a[j] + b[j]) / 2
            b1, a2 = b.copy(), a.copy()
            b1[j], a2[j] = m, m
            todo += [(a[None], b1[None]), (a2[None], b[None])]
        used += len(bad_lo)
    g_lo = np.vstack(done_lo).min(axis=0)
    g_hi = np.vstack(done_hi).max(axis=0)
    return StepCertificate(True, used, g_lo, g_hi, None, worst,
                           d_bound if weights is not None else np.nan)


_BOXES: dict = {}


def certified_terminal_box(plant, T: float, lo, hi, gamma: float, tphi: float, steps: int = 12):
    """``terminal_set: certified``: the largest ``X_f = s·[lo, hi]`` (``s ∈ (0, 1]``, the node-N
    box scaled about 0, bisection in ``steps`` halvings) for which (4.23) is certified on
    ``X_f ⊕ B(γ_{N−1})`` into ``X_f ⊖ B(Tφ(NT))``; ``(lo_f, hi_f, s)``, or ``None`` when no
    such ``s`` is found. ``s ≤ 1`` keeps Theorem 2's recursion of the per-step sets
    (``s X̄_N ⊕ B(γ_{N−1}) ⊆ X̄_N ⊕ B(γ_{N−1})``). Cached in the process (check and build)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    try:
        graph = plant.drift.serialize()
    except Exception:  # noqa: BLE001 - not serialisable: no cache
        graph = None
    key = (graph, float(T), np.asarray(plant.input_matrix, float).tobytes(), plant.U.lower.tobytes(),
           plant.U.upper.tobytes(), lo.tobytes(), hi.tobytes(), float(gamma), float(tphi), steps)
    if graph is not None and key in _BOXES:
        return _BOXES[key]
    model = StepModel.of(plant, T)
    half = float(np.min(np.minimum(hi, -lo)))

    def ok(s):
        if s * half <= tphi:
            return False
        return certify_step(model, s * lo - gamma, s * hi + gamma, s * lo + tphi, s * hi - tphi).holds

    if ok(1.0):
        out = (lo, hi, 1.0)
    else:
        a, b, best = 0.0, 1.0, None
        for _ in range(steps):
            m = (a + b) / 2
            if ok(m):
                a, best = m, m
            else:
                b = m
        out = None if best is None else (best * lo, best * hi, best)
    if graph is not None:
        _BOXES[key] = out
    return out
