"""Ch. 3, LAMPC: the constants ε (Lemma 1) and L_s (3.7) from their definitions, the
back-offs (3.12), and the check of Theorems 1–2's assumptions.

Check: ``L_f`` (3.13) against its certified bound (``common``), ε and ``L_s`` sampled, (3.12), (3.8), (3.9), (3.16) on sampled
points, (3.10), (3.15), (3.18) not checked.

Monitor: ``lam_error`` (Lemma 1, :class:`LamError`): the truth against the LAM's first step.
"""

from __future__ import annotations

import itertools

import numpy as np

from rampc_cli.guarantees.check import Check, Theory
from rampc_cli.guarantees.common import certified_item, fmt, grid
from rampc_cli.plants.base import Plant
from rampc_cli.solvers.lam import LamModel


def _sup_over_box(fun, lo: np.ndarray, hi: np.ndarray, grid: int, refine: int = 4) -> float:
    """``max fun(z)`` over the box ``lo ≤ z ≤ hi``: grid, then Powell from the best points."""
    from scipy.optimize import minimize

    axes = [np.linspace(a, b, grid) if b > a else np.array([a]) for a, b in zip(lo, hi)]
    Z = np.array(list(itertools.product(*axes)))
    vals = fun(Z)
    best = float(np.nanmax(vals))
    for z0 in Z[np.argsort(np.nan_to_num(vals, nan=-np.inf))[::-1][:refine]]:
        res = minimize(lambda z: -float(fun(z[None, :])[0]), z0, method="Powell",
                       bounds=list(zip(lo, hi)), options={"xtol": 1e-6, "ftol": 1e-10, "maxfev": 2000})
        if np.isfinite(res.fun):
            best = max(best, -float(res.fun))
    return best


_CONSTANTS: dict = {}  # (the LAM's ε and L_s functions, X × U, grid) -> (ε, L_s)


def theory_constants(model: LamModel, plant: Plant, grid: int) -> tuple[float, float]:
    """``(ε, L_s)`` from their definitions over ``X × U`` (module docstring). Cached in the
    process by the serialised functions, the box and the grid (deterministic: the check and
    the controller of a run compute the same, and so do a sweep's points)."""
    n = plant.n
    lo = np.concatenate([plant.X.lower, plant.U.lower])
    hi = np.concatenate([plant.X.upper, plant.U.upper])
    if not np.all(np.isfinite(lo) & np.isfinite(hi)):
        return float("inf"), float("inf")
    try:
        key = (model.eps_exact.serialize(), model.ls_exact.serialize(), lo.tobytes(), hi.tobytes(), int(grid))
    except Exception:  # noqa: BLE001 - not serialisable: no cache
        return _theory_constants(model, n, lo, hi, grid)
    if key not in _CONSTANTS:
        _CONSTANTS[key] = _theory_constants(model, n, lo, hi, grid)
    return _CONSTANTS[key]


def _theory_constants(model: LamModel, n: int, lo: np.ndarray, hi: np.ndarray, grid: int) -> tuple[float, float]:
    """:func:`theory_constants`, computed."""
    grid = grid + (grid % 2)  # even: no grid coordinate is 0, where the norms have kinks

    def eps_fun(Z):
        return np.asarray(model.eps_exact.map(len(Z))(Z[:, :n].T, Z[:, n:].T), float).reshape(-1)

    def ls_fun(Z):
        J = np.asarray(model.ls_exact.map(len(Z))(Z[:, :n].T, Z[:, n:].T), float)
        return np.linalg.norm(J.T.reshape(len(Z), n, n), 2, axis=(1, 2))

    return _sup_over_box(eps_fun, lo, hi, grid), _sup_over_box(ls_fun, lo, hi, grid)


def tightening_radii(epsilon: float, L_s: float, N: int) -> np.ndarray:
    """``r_i = ε (Σ_{p=1}^{i} (L_s+1)^{p−1} + 1)`` of (3.12) for ``i = 0..N`` (``r_0 = ε``)."""
    q = L_s + 1.0
    return np.array([epsilon * (sum(q ** (p - 1) for p in range(1, i + 1)) + 1.0)
                     for i in range(N + 1)])


def check(scn, plant) -> Check:
    cfg = scn.controller
    c = Check("lampc", "Ch. 3 Theorem 1 (feasibility, (3.8)–(3.10), (3.12)) and Theorem 2 (UUB, Assumption 2, (3.18))")
    L_f = cfg.lipschitz if cfg.lipschitz is not None else plant.constants.get("L_f")
    given = cfg.lipschitz is not None
    analytic = not given and "L_f" in plant.constants.exact
    src = "given by the scenario" if given else \
        ("analytic (the plant's sup ‖∂f/∂x‖₂ over X × U)" if analytic else "plant constant")
    if L_f is None or not certified_item(c, "constants", "L_f (3.13)", "L_f", L_f, src, scn.plant, plant,
                                         "l_x", "2", analytic=analytic):
        c.add("constants", "L_f (3.13)", fmt(L_f) if L_f is not None else "", src,
              "not checked (no certificate: f is not an SX expression)", True, "L_f not certified", how="not checked")
    model = cfg.lam_model(plant, L_f)
    eps_th, ls_th = theory_constants(model, plant, cfg.theory_grid)
    g = cfg.theory_grid + (cfg.theory_grid % 2)
    count = g ** (plant.n + plant.m)
    sampled = f"sampled on a {g}-point grid per coordinate of X × U ({count} points) + local refinement"
    t = cfg.tightening
    if not isinstance(t, str):  # given ε, L_s
        eps, L_s, how = t.epsilon, t.L_s, "given by the scenario"
    elif t == "theory":
        eps, L_s, how = eps_th, ls_th, "theory"
    else:
        eps, L_s, how = 0.0, 0.0, "none"
    for name, used, seen in (("ε (Lemma 1)", eps, eps_th), ("L_s (3.7)", L_s, ls_th)):
        c.add("constants", name, fmt(used), f"{how}; {sampled}: max {fmt(seen)}",
              "holds" if used >= seen * (1 - 1e-9) else f"wrong (used {fmt(used)} < sampled {fmt(seen)})",
              how != "theory", f"{name.split()[0]} = {fmt(used)} ({how}) below the sampled {fmt(seen)}"
              if used < seen * (1 - 1e-9) else f"{name.split()[0]} {how}",
              how="sampled" if how == "theory" else "given")
    half = float(np.min(np.minimum(plant.X.upper, -plant.X.lower)))
    N = cfg.N
    sampled_how = "sampled" if how == "theory" else "given"  # the sets are built from ε, L_s
    r_used = tightening_radii(eps, L_s, N)
    r_th = tightening_radii(eps_th, ls_th, N)
    c.add("sets", f"r_1..r_{N} used (3.12) [{how}]", ", ".join(fmt(r) for r in r_used[1:]), "",
          "holds" if how == "theory" else "heuristic (not the theory constants)", how != "theory",
          f"heuristic back-offs r_1..r_{N} = {fmt(r_used[1])}..{fmt(r_used[N])}", how="sampled")
    empty = next((i for i in range(1, N + 1) if r_th[i] >= half), None)
    c.add("sets", "(3.12) with the theory constants", f"r_1 = 2ε = {fmt(r_th[1])}",
          f"smallest half-width of X {fmt(half)}",
          "holds" if empty is None else f"fails (X_{empty} is empty: r_{empty} = {fmt(r_th[empty])} ≥ {fmt(half)})",
          short="" if empty is None else f"(3.12) with the theory constants (ε = {fmt(eps_th)}, "
          f"L_s = {fmt(ls_th)}) empties X_{empty}", how="sampled")
    # (3.8)/(3.9) with the sets used
    rN = r_used[N] if cfg.terminal_set == "tightened" else 0.0
    c.add("assumptions", "(3.8) 0 ∈ int X_f", f"X_f = X ⊖ B({fmt(rN)})", "",
          "holds" if rN < half else "fails (X_f empty)", how=sampled_how)
    ball = eps * (L_s + 1.0) ** (N - 1)
    need = rN - ball
    c.add("assumptions", "(3.9) X_f ⊕ B(ε(L_s+1)^{N−1}) ⊂ X_U ⊂ X_{N−1} (h saturated ⇒ h(x) ∈ U)",
          f"r_N − ε(L_s+1)^{{N−1}} = {fmt(need)}", f"r_{{N−1}} = {fmt(r_used[N - 1])}",
          "holds" if need >= r_used[N - 1] - 1e-12 else f"fails (by {fmt(r_used[N - 1] - need)})", how=sampled_how)
    c.add("assumptions", "(3.10) the LAM step under h keeps X_f ⊕ B(…) in X_f", "", "",
          "not checked (set invariance of the LAM under h is not sampled)", how="not checked")
    # (3.16): V_f(x + f Δt) − V_f(x) ≤ −L(x, h(x)) Δt, on samples of X and on each axis
    K = cfg.terminal_gain(plant)
    pts = [grid(plant.X.lower, plant.X.upper, 5, cap=3000)]
    for i in range(plant.n):
        for v in np.linspace(plant.X.lower[i], plant.X.upper[i], 25):
            e = np.zeros(plant.n)
            e[i] = v
            pts.append(e[None, :])
    P = np.vstack(pts)
    P = P[np.linalg.norm(P, axis=1) > 1e-9]
    on_axis = np.count_nonzero(P, axis=1) == 1

    def excess(x):
        u = plant.U.clip(-K @ x)
        dt = float(model.dt_exact(x, u))
        step = x + plant.f_numpy(x, u) * dt
        return float(model.terminal_exact(step)) - float(model.terminal_exact(x)) + float(model.stage_exact(x, u)) * dt

    ex = np.array([excess(x) for x in P])
    bad = ex > 1e-9
    where = "; ".join(f"{tag} by {fmt(float(ex[sel].max()))} at x = "
                      f"({', '.join(fmt(v) for v in P[sel][int(np.argmax(ex[sel]))])})"
                      for tag, sel in (("worst", np.ones_like(bad)), ("on an axis", on_axis))
                      if sel.any() and ex[sel].max() > 1e-9)
    c.add("assumptions", "(3.16) V_f(x + D f/‖f‖) − V_f(x) ≤ −L(x, h(x)) D/‖f‖",
          f"max lhs − rhs {fmt(float(ex.max()))}",
          f"sampled {len(P)} points of X (grid and axes), {int(bad.sum())} fail",
          "holds" if not bad.any() else f"fails ({where})",
          short=f"(3.16) fails ({where.split('; ')[-1]})", how="sampled")
    c.add("assumptions", "(3.15), (3.17), (3.18) class-K bounds, Lipschitz L_c, L_Vf, ρ condition", "", "",
          "not checked (the class-K functions are not constructed)", how="not checked")
    return c


class LamError:
    """``lam_error`` (Ch. 3 Lemma 1): ``‖x(t) − z(t)‖ ≤ D̂_k (e^{L_f (t − t_k)} − 1) + σ
    e^{L_f (t − t_k)}`` on the dense truth over ``[t_k, t_{k+1}]``, with ``z(t) = x̄(t_k) +
    f(x̄(t_k), û^0)(t − t_k)`` (``x̄(t_k)`` the measured state the plan starts from, ``û^0``
    the applied input), ``D̂_k = ‖f(x̄(t_k), û^0)‖ (t_{k+1} − t_k)`` (the threshold of the
    interval held), ``σ`` the config's ``noise_bound``, ``L_f`` the one the controller uses;
    2-norm. At ``t_{k+1}`` the bound is the lemma's ε_k. The worst point of the interval
    (largest ratio) is emitted."""

    def __init__(self, cfg, plant):
        self.plant, self.sigma = plant, float(cfg.noise_bound)
        self.L_f = cfg.lipschitz if cfg.lipschitz is not None else plant.constants.get("L_f")

    def update(self, t, t_next, cmd, before, after, emit) -> None:
        pred = cmd.info.get("/controller/prediction")
        if pred is None or self.L_f is None:
            return
        ts, xs = after["segment"]
        xs = np.atleast_2d(np.asarray(xs, float))
        tau = np.asarray(ts, float) - float(ts[0])
        xbar = np.asarray(pred["x"], float)[0]
        u = np.asarray(after["u_applied"], float)
        dx = np.asarray(self.plant.f_numpy(xbar, u), float).reshape(-1)
        D = float(np.linalg.norm(dx)) * (t_next - t)
        q = np.exp(self.L_f * tau)
        bound = D * (q - 1.0) + self.sigma * q
        err = np.linalg.norm(xs - (xbar[None, :] + tau[:, None] * dx[None, :]), axis=1)
        j = int(np.argmax(err / np.maximum(bound, 1e-300)))
        emit("lam_error", float(err[j]), float(bound[j]))


LAMPC = Theory(check=check, monitors=lambda scn, plant, controller: [LamError(scn.controller, plant)])
