"""What every controller family's check shares: sample grids, the certified constants of f
(l_x, l_u (2.3), (4.6); f_max (4.7); L_f (3.13): :mod:`rampc_cli.solvers.certified`) and the
constants of Δ checked against the scenario (Assumption 1 (2.4)–(2.6)).

A constant of f is reported as ``certified ≤ U (lower bound L, gap g)``: a value used below
L is ``wrong``, between L and U ``unproven`` (heuristic), at or above U ``holds
(certified)``. Sampled values are lower estimates: an item backed only by them is never
``holds``."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from rampc_cli.backends.disturbances import DeltaBounds
from rampc_cli.guarantees.check import Check

SAMPLES_PER_AXIS = 0  # grid points per coordinate (0: as many as fit in the cap; box edges included)
SEED = 0  # the random part of the samples (reproducible)


def fmt(v: float) -> str:
    return f"{v:.4g}"


def fmt5(v: float) -> str:
    """A certificate's bounds (five significant digits, as its summary prints them)."""
    return f"{v:.5g}"


def grid(lo, hi, per_axis: int = SAMPLES_PER_AXIS, cap: int = 10000) -> np.ndarray:
    """Points of the box ``[lo, hi]``: a full grid (edges included) when it has at most
    ``cap`` points, else the vertices plus ``cap`` uniform random points."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    k = per_axis if per_axis else min(101, int(round(cap ** (1.0 / lo.size))))
    while k > 2 and k ** lo.size > cap:
        k -= 1
    if k ** lo.size <= cap and k > 2:
        axes = [np.linspace(a, b, k) for a, b in zip(lo, hi)]
        return np.array(list(itertools.product(*axes)), float)
    rng = np.random.default_rng(SEED)
    verts = np.array(list(itertools.product(*zip(lo, hi))), float) if lo.size <= 14 else np.empty((0, lo.size))
    return np.vstack([verts, rng.uniform(lo, hi, size=(cap, lo.size))])


def norm_order(norm: str):
    return np.inf if norm == "inf" else 2


def disturbance_samples(scn, plant, per_axis: int = 5, times: int = 201):
    """Δ(t, x) on a grid of X × [0, duration]: ``(t (k,), x (k, n), Δ (k, n))``."""
    from rampc_cli.backends.disturbances import plant_disturbance

    delta = plant_disturbance(scn.disturbance, plant)
    xs = grid(plant.X.lower, plant.X.upper, per_axis, cap=2000)
    ts = np.linspace(0.0, scn.duration, times)
    T, Xs = np.repeat(ts, len(xs)), np.tile(xs, (len(ts), 1))
    D = np.array([np.asarray(delta(t, x), float).reshape(-1) for t, x in zip(T, Xs)])
    return T, Xs, D, delta


@dataclass(frozen=True)
class DeltaCheck:
    """What :func:`omega_items` found for Δ: its bounds (:class:`DeltaBounds`; from samples,
    a lower estimate, when ``how == "sampled"``) and how they were obtained."""

    bounds: DeltaBounds
    how: str  # "analytic" | "sampled"
    rho: tuple[float, float]  # (min_X ‖x‖, max_X ‖x‖): where the affine bounds of (2.5) must hold


def analytic_delta_bounds(scn, plant, norm: str = "2") -> DeltaBounds | None:
    """The closed-form :class:`DeltaBounds` of the scenario's Δ (of ``E Δ`` on a plant with a
    disturbance input matrix) over X, or ``None`` when one of its parts (a plugin type) states
    none."""
    from rampc_cli.backends.disturbances import plant_delta_bounds

    parts = scn.disturbance if isinstance(scn.disturbance, list) else [scn.disturbance]
    if not all(callable(getattr(p, "delta_bounds", None)) for p in parts):
        return None
    return plant_delta_bounds(scn.disturbance, plant, norm)  # of E Δ when the plant gives E


def sampled_delta_bounds(scn, plant) -> tuple[DeltaBounds, str]:
    """Lower estimates of ``sup``, ``at_zero``, ``lip_x``, ``lip_t`` of Δ from a grid of
    X × [0, duration] (derivative bounds not estimated: NaN), and where they came from."""
    T, Xs, D, delta = disturbance_samples(scn, plant)
    k = len(T)
    worst = float(np.linalg.norm(D, axis=1).max())
    ts = np.linspace(0.0, scn.duration, 2001)
    b0 = float(max(np.linalg.norm(delta(t, np.zeros(plant.n))) for t in ts))
    rng = np.random.default_rng(SEED)
    nx = k // len(np.unique(T))
    Dg, Xg = D.reshape(-1, nx, plant.n), Xs[:nx]  # (times, points, n)
    ti, i, j = rng.integers(0, len(Dg), 4000), rng.integers(0, nx, 4000), rng.integers(0, nx, 4000)
    dx = np.linalg.norm(Xg[i] - Xg[j], axis=1)
    ok = dx > 0
    ld = float(np.max(np.linalg.norm(Dg[ti, i] - Dg[ti, j], axis=1)[ok] / dx[ok])) if ok.any() else 0.0
    h, lt = scn.duration / 2000, 0.0
    for x in Xs[rng.integers(0, k, 8)]:  # 8 states × 2001 times
        vals = np.array([delta(t, x) for t in ts])
        lt = max(lt, float(np.max(np.linalg.norm(np.diff(vals, axis=0), axis=1)) / h))
    nan = (math.nan, math.nan)
    return (DeltaBounds(worst, b0, ld, lt, nan, nan, exact=False),
            f"sampled at {k} points of X × [0, {scn.duration:g}] s (a lower estimate: the disturbance "
            "type states no closed-form bounds)")


def _compare(c: Check, name: str, used: float, bound: float, exact: bool, how: str, src: str,
             symbol: str) -> None:
    """One constant used against Δ's bound: ``holds`` at or above an analytic bound; below an
    exact one (or a sampled value, which Δ reaches) ``wrong``; below a bound that is not tight
    ``unproven``; a sampled bound never gives ``holds``."""
    ok = used >= bound * (1 - 1e-9) - 1e-12
    if ok and how == "analytic":
        c.add("constants", name, fmt(used), src, "holds", how=how)
    elif ok:
        c.add("constants", name, fmt(used), src, f"unproven (the sampled max {fmt(bound)} is a lower estimate)",
              True, f"{symbol} only sampled", how=how)
    elif exact or how == "sampled":
        what = "the analytic sup" if how == "analytic" else "the sampled max"
        c.add("constants", name, fmt(used), src,
              f"wrong (given {fmt(used)} < {what} {fmt(bound)}, by {fmt(bound - used)})",
              short=f"{symbol} = {fmt(used)} below {what} {fmt(bound)} of Δ", how=how)
    else:
        c.add("constants", name, fmt(used), src,
              f"unproven ({fmt(used)} is below the analytic upper bound {fmt(bound)}, which is not tight)",
              True, f"{symbol} = {fmt(used)} unproven (analytic bound {fmt(bound)})", how=how)


def omega_items(c: Check, scn, plant, dc, bounds, derivatives: bool = True) -> DeltaCheck:
    """Assumption 1 (2.4)–(2.5) and Δ ∈ Ω = B(θ) (2.6), the scenario's constants against the
    closed-form bounds of its Δ over X (:func:`rampc_cli.backends.disturbances.delta_bounds`:
    ``analytic``); a disturbance type without them is sampled (``sampled``: never ``holds``).
    ``derivatives``: also (2.5)'s ``l_Δt, b_Δt`` and ``l_Δx, b_Δx`` (AMPC's r (2.11))."""
    db = analytic_delta_bounds(scn, plant)
    if db is not None:
        how, where = "analytic", "closed form over X" + ("" if db.exact else ", an upper bound: triangle inequality")
    else:
        db, where = sampled_delta_bounds(scn, plant)
        how = "sampled"
    rho = (float(np.linalg.norm(np.clip(0.0, plant.X.lower, plant.X.upper))), float(plant.X.max_norm()))
    sup_src = f"θ from the given constants; {how} max ‖Δ‖ = {fmt(db.sup)} ({where})"
    ok = bounds.theta >= db.sup * (1 - 1e-9) - 1e-12
    if ok and how == "analytic":
        c.add("constants", "θ = l_Δ X̄ + b_Δ (2.6)", fmt(bounds.theta), sup_src, "holds", how=how)
    elif ok:
        c.add("constants", "θ = l_Δ X̄ + b_Δ (2.6)", fmt(bounds.theta), sup_src,
              f"unproven (the sampled max {fmt(db.sup)} is a lower estimate)", True, "θ only sampled", how=how)
    elif db.exact or how == "sampled":
        c.add("constants", "θ = l_Δ X̄ + b_Δ (2.6)", fmt(bounds.theta), sup_src,
              f"fails (max ‖Δ‖ = {fmt(db.sup)} > θ by {fmt(db.sup - bounds.theta)})", how=how)
    else:
        c.add("constants", "θ = l_Δ X̄ + b_Δ (2.6)", fmt(bounds.theta), sup_src,
              f"unproven (θ is below the analytic upper bound {fmt(db.sup)} of ‖Δ‖, which is not tight)",
              True, f"θ = {fmt(bounds.theta)} unproven (analytic bound {fmt(db.sup)})", how=how)
    for name, used, bound, sym in (("b_Δ ≥ ‖Δ(t, 0)‖ (2.5)", dc.b_delta, db.at_zero, "b_Δ"),
                                   ("l_Δ (2.4)", dc.l_delta, db.lip_x, "l_Δ"),
                                   ("l_t (2.4)", dc.l_t, db.lip_t, "l_t")):
        _compare(c, name, used, bound, db.exact, how, f"given; {how} {fmt(bound)} ({where})", sym)
    if derivatives:
        pairs = (("l_Δt, b_Δt: ‖∂Δ/∂t‖ ≤ l_Δt‖x‖ + b_Δt (2.5)", (dc.l_delta_t, dc.b_delta_t), db.dt, "b_Δt"),
                 ("l_Δx, b_Δx: ‖∂Δ/∂x‖ ≤ l_Δx‖x‖ + b_Δx (2.5)", (dc.l_delta_x, dc.b_delta_x), db.dx, "b_Δx"))
        for name, (gl, gb), (al, ab), sym in pairs:
            value = f"{fmt(gl)}, {fmt(gb)}"
            if how != "analytic":
                c.add("constants", name, value, "given", "not checked (no closed-form bound of the "
                      "derivatives of this disturbance type; they are not sampled)", how="not checked")
                continue
            # both sides are affine in ‖x‖: compare them at the ends of ‖x‖ over X
            short = min(((gl * q + gb) - (al * q + ab), q) for q in rho)
            src = f"given; analytic ‖·‖ ≤ {fmt(al)}‖x‖ + {fmt(ab)} ({where}), ‖x‖ ∈ [{fmt(rho[0])}, {fmt(rho[1])}] on X"
            label = sym.replace("b_", "l_") + ", " + sym
            if short[0] >= -1e-9 * (1 + abs(al * short[1] + ab)):
                c.add("constants", name, value, src, "holds", how=how)
            elif db.exact:
                c.add("constants", name, value, src,
                      f"wrong ({fmt(gl * short[1] + gb)} < the analytic sup {fmt(al * short[1] + ab)} at "
                      f"‖x‖ = {fmt(short[1])}, by {fmt(-short[0])})",
                      short=f"{label} = {value} below the analytic sup of Δ's derivative "
                      f"({fmt(al * short[1] + ab)} at ‖x‖ = {fmt(short[1])})", how=how)
            else:
                c.add("constants", name, value, src,
                      f"unproven (below the analytic upper bound {fmt(al * short[1] + ab)} at ‖x‖ = "
                      f"{fmt(short[1])}, which is not tight)", True, f"{label} = {value} unproven", how=how)
    return DeltaCheck(db, how, rho)


REL_GAP = 0.05  # the relative gap a certificate is refined to
BUDGET = 10.0  # seconds per certificate


def certificate(plant_cfg, plant, what: str, norm: str, over: str = "XU", target: float | None = None):
    """The :class:`~rampc_cli.solvers.certified.Certificate` of ``what`` (``l_x``, ``l_u``,
    ``f_max``) in ``norm`` over X × U (``over="XU"``, of ``f(x, u)``) or over X (``"X"``, of
    the drift ``f(x)``), refined until ``target`` is decided; cached in the process by plant
    (its expression graph and boxes), norm and target (sweeps check once per point). Raises
    ``NotCertifiable``."""
    from rampc_cli.solvers.certified import certify_constant

    f, U = (plant.drift, None) if over == "X" else (plant.f, plant.U)
    return certify_constant(f, plant.X, U, what, norm, target=None if target is None else float(target),
                            rel_gap=REL_GAP, budget=BUDGET)


def certified_verdict(name: str, value: float, cert, analytic: bool = False) -> tuple[str, bool, str]:
    """``(verdict, heuristic, short)`` of the value used for a constant against its
    certificate (module docstring); ``analytic``: the plant derives it in closed form, so a
    value not below the certified lower bound holds (analytic)."""
    v, L, U = float(value), cert.lower, cert.upper
    if not math.isfinite(v) or v < L * (1 - 1e-12) - 1e-300:
        return (f"wrong ({fmt(v)} < the certified lower bound {fmt5(L)})", False,
                f"{name} = {fmt(v)} below the certified lower bound {fmt5(L)}")
    if v >= U:
        return "holds (certified)", False, ""
    if analytic:
        return f"holds (analytic; within the certified bracket [{fmt5(L)}, {fmt5(U)}])", False, ""
    return (f"unproven ({fmt(v)} is between the lower bound {fmt5(L)} and the certified upper bound {fmt5(U)})",
            True, f"{name} = {fmt(v)} unproven (certified ≤ {fmt5(U)}, lower bound {fmt5(L)})")


def certified_item(c: Check, section: str, name: str, short_name: str, value: float, src: str,
                   plant_cfg, plant, what: str, norm: str, over: str = "XU", analytic: bool = False,
                   domain: str = "X × U") -> bool:
    """Add the item of one constant of f against its certificate; ``False`` when no
    certificate can be made (the caller then adds a sampled item, never ``holds``)."""
    from rampc_cli.solvers.certified import NotCertifiable

    try:
        # an analytic value needs only v ≥ L (the exact sup cannot be certified from above)
        cert = certificate(plant_cfg, plant, what, norm, over, target=None if analytic else value)
    except NotCertifiable:
        return False
    tail = "" if cert.converged else f"; {'; '.join(cert.notes) or 'not refined to the gap'}"
    verdict, heur, short = certified_verdict(short_name, value, cert, analytic)
    how = "analytic" if verdict.startswith("holds (analytic") else "certified"
    c.add(section, name, fmt(value), f"{src}; {cert.summary()} over {domain}{tail}", verdict, heur, short, how=how)
    return True


def plant_lipschitz_items(c: Check, plant, pc, given_lx, given_lu, plant_cfg=None) -> None:
    """l_x, l_u (2.3) in the 2-norm: exact (‖A‖₂, ‖B‖₂) for a linear plant; otherwise
    certified bounds of sup ‖∂f/∂x‖₂, sup ‖∂f/∂u‖₂ over X × U (a convex box: these are the
    Lipschitz constants) against the value used; sampled difference quotients only when no
    certificate can be made (then never ``holds``)."""
    if plant.is_linear:
        for name, v, given, M in (("l_x (2.3)", pc.l_x, given_lx, plant.A), ("l_u (2.3)", pc.l_u, given_lu, plant.B)):
            exact = float(np.linalg.norm(M, 2))
            src = ("given by the scenario; " if given is not None else "") + \
                f"analytic (‖{'A' if name[2] == 'x' else 'B'}‖₂ = {fmt(exact)}: exact for a linear plant)"
            c.add("constants", name, fmt(v), src, "holds" if v >= exact * (1 - 1e-12) else
                  f"wrong ({fmt(v)} < ‖{'A' if name[2] == 'x' else 'B'}‖₂ = {fmt(exact)})", how="analytic")
        return
    done = {}
    for name, v, given, what in (("l_x (2.3)", pc.l_x, given_lx, "l_x"), ("l_u (2.3)", pc.l_u, given_lu, "l_u")):
        src = "given by the scenario" if given is not None else "plant constant"
        analytic = given is None and what in plant.constants.exact
        done[what] = certified_item(c, "constants", name, what, v, src, plant_cfg, plant, what, "2",
                                    analytic=analytic)
    if all(done.values()):
        return
    seen_x, seen_u, k = lipschitz_samples(plant)
    for name, v, given, seen, what in (("l_x (2.3)", pc.l_x, given_lx, seen_x, "l_x"),
                                       ("l_u (2.3)", pc.l_u, given_lu, seen_u, "l_u")):
        if done[what]:
            continue
        src = "given by the scenario" if given is not None else "plant constant"
        src += f"; no certificate (f is not an SX expression); sampled max ratio {fmt(seen)} over {k} pairs of X × U"
        c.add("constants", name, fmt(v), src,
              "unproven (sampled: a lower estimate)" if seen <= v * (1 + 1e-9) else
              f"wrong (used {fmt(v)} < sampled {fmt(seen)})", seen <= v * (1 + 1e-9),
              f"{what} = {fmt(v)} only sampled", how="sampled")


def lipschitz_samples(plant, pairs: int = 20000) -> tuple[float, float, int]:
    """Largest ``‖f(x,u) − f(y,u)‖/‖x − y‖`` and ``‖f(x,u) − f(x,v)‖/‖u − v‖`` seen on random
    pairs of X × U (one vectorised call of ``f`` per batch; a lower estimate)."""
    rng = np.random.default_rng(SEED)
    n = plant.n
    X = rng.uniform(plant.X.lower, plant.X.upper, (pairs, n))
    Y = rng.uniform(plant.X.lower, plant.X.upper, (pairs, n))
    U = rng.uniform(plant.U.lower, plant.U.upper, (pairs, plant.m))
    V = rng.uniform(plant.U.lower, plant.U.upper, (pairs, plant.m))
    # half the pairs close together: the local slope is what a Lipschitz bound must cover
    Y[: pairs // 2] = X[: pairs // 2] + 1e-3 * (Y[: pairs // 2] - X[: pairs // 2])
    V[: pairs // 2] = U[: pairs // 2] + 1e-3 * (V[: pairs // 2] - U[: pairs // 2])
    f = plant.f.map(pairs)
    fXU, fYU, fXV = (np.asarray(f(a.T, b.T), float).T for a, b in ((X, U), (Y, U), (X, V)))
    rx = np.linalg.norm(fXU - fYU, axis=1) / np.maximum(np.linalg.norm(X - Y, axis=1), 1e-300)
    ru = np.linalg.norm(fXU - fXV, axis=1) / np.maximum(np.linalg.norm(U - V, axis=1), 1e-300)
    return float(rx.max()), float(ru.max()), pairs
