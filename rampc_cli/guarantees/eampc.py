"""Ch. 4, EAMPC: the tightening (4.13), (4.19)–(4.21) the controller uses, the check of
Theorems 1–3's assumptions and the monitors of Lemmas 1–2.

Check: ``l_x`` (4.6) and ``f_max`` (4.7) against certified bounds over X (``common``), φ(T), Λ(T) (4.13), (4.19),
the sets (4.21) (``tightening``: theory ⇒ printed (4.21); example ⇒ §4.7's numbers,
heuristic), Theorem 1's ``x_0 ∈ X ⊖ B(Tφ(T))``, (4.22)–(4.25).

Monitors: ``sigma_error`` (Lemma 1 (4.13)): ``‖f(x(t)) − σ_k‖ ≤ φ(t − t_k)`` on the dense
truth over ``[t_k, t_{k+1}]``, ``f = ẋ − Bu`` of the plant actually simulated (the model's
drift plus Δ; on ``pincherx_sim`` the servos'); ``model_mismatch`` (Lemma 2 (4.16)):
``‖x(t) − z_k(t)‖ ≤ Tφ(T)`` with ``z_k(t) = x(t_k) + (t − t_k)(σ_k + B u_k)`` on the dense
truth; on hardware ``model_mismatch_y``, the same at the sample times from ``y``, with
twice the noise radius as slack. Norms: the config's ``norm``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from rampc_cli.guarantees.check import Check, Theory
from rampc_cli.guarantees.common import certified_item, fmt, grid, norm_order


def max_norm_over_box(M, lo, hi, norm: str) -> float:
    """``max_{z ∈ [lo, hi]} ‖M z‖`` (convex, so attained at a vertex)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    M = np.atleast_2d(np.asarray(M, float))
    ordv = np.inf if norm == "inf" else 2
    if norm == "inf":
        return float(np.max(np.maximum(M.clip(min=0) @ hi + M.clip(max=0) @ lo,
                                       -(M.clip(min=0) @ lo + M.clip(max=0) @ hi))))
    if lo.size > 16:
        raise ValueError("2-norm bound over a box of more than 16 dimensions is not supported")
    return float(max(np.linalg.norm(M @ np.array(v), ordv)
                     for v in itertools.product(*zip(lo, hi))))


@dataclass
class Tightening:
    """The bounds (4.13), (4.19)–(4.21) and the radii ``ε_0..ε_N``."""

    l_x: float
    f_max: float
    bu_max: float
    T: float
    Gamma: float
    N: int
    rule: str = "theory"  # theory | example | none

    @property
    def guaranteed(self) -> bool:
        """Only the printed (4.21) backs Theorem 1; ``example``/``none`` are heuristics."""
        return self.rule == "theory"

    def phi(self, tau: float) -> float:
        return self.l_x * (self.f_max + self.bu_max) * (tau + self.Gamma * self.T)

    @property
    def Lambda(self) -> float:
        return self.T * (self.Gamma * self.l_x + self.Gamma + self.l_x) * (self.f_max + self.bu_max)

    @property
    def gammas(self) -> np.ndarray:
        return self.T * self.phi(self.T) + np.arange(self.N) * self.T * self.Lambda

    def eps_of(self, rule: str) -> np.ndarray:
        """``ε_0..ε_N`` under ``rule`` (ε_0 = 0: node 0 is not constrained)."""
        s = np.concatenate([[0.0], np.cumsum(self.gammas)])
        if rule == "theory":  # (4.21) as printed: (i+1)Tφ + Σ_{p<i} pTΛ
            s[1:] += self.T * self.phi(self.T)
        elif rule == "none":
            s[:] = 0.0
        return s

    @property
    def eps(self) -> np.ndarray:
        """The radii the FHOCP uses (``rule``)."""
        return self.eps_of(self.rule)


def eampc_sets(l_x, f_max, bu_max, T, Gamma, N, mode: str) -> dict:
    """φ(T), Λ(T) (4.13), (4.19), γ_i (4.20) and ε_0..ε_N under ``mode`` (``theory``: the
    printed (4.21); ``example``: §4.7's ``ε_i = Σ_{j<i} γ_j``; ``none``), from the very
    :class:`Tightening` the controller uses."""
    t = Tightening(float(l_x), float(f_max), float(bu_max), float(T), float(Gamma), int(N), mode)
    return {"phi_T": t.phi(T), "Lambda": t.Lambda, "gammas": t.gammas, "eps": t.eps,
            "phi_NT": t.phi(N * T)}


def eampc_constants(cfg, plant) -> dict:
    """``l_x``, ``f_max``, ``max_U ‖Bu‖`` as the EAMPC config uses them (given, else the
    plant's ``l_x`` and ``f_max = l_x max_X ‖x‖`` (4.7)) and ``phi(τ)`` (4.13)."""
    X, U, n = plant.X, plant.U, plant.n
    l_x = cfg.l_x if cfg.l_x is not None else plant.constants.get("l_x")
    f_max = cfg.f_max if cfg.f_max is not None else l_x * max_norm_over_box(np.eye(n), X.lower, X.upper, cfg.norm)
    bu_max = max_norm_over_box(np.asarray(plant.input_matrix, float), U.lower, U.upper, cfg.norm)
    GT = cfg.Gamma * cfg.T
    return {"l_x": l_x, "f_max": f_max, "bu_max": bu_max,
            "phi": lambda tau: l_x * (f_max + bu_max) * (tau + GT)}


def check(scn, plant) -> Check:
    import casadi as ca

    cfg = scn.controller
    c = Check("eampc", "Ch. 4 Theorems 1–3 (x ∈ X between samples, recursive feasibility, UUB)")
    n, N, T, G = plant.n, cfg.N, cfg.T, cfg.Gamma
    ordv, X, U = norm_order(cfg.norm), plant.X, plant.U
    Bu = np.asarray(plant.input_matrix, float)
    l_x = cfg.l_x if cfg.l_x is not None else plant.constants.get("l_x")
    src = "given by the scenario" if cfg.l_x is not None else "plant constant"
    norm = "∞" if cfg.norm == "inf" else "2"
    x_max = max_norm_over_box(np.eye(n), X.lower, X.upper, cfg.norm)
    f_max = cfg.f_max if cfg.f_max is not None else l_x * x_max
    fsrc = "given by the scenario" if cfg.f_max is not None else "l_x · max_X ‖x‖ (4.7)"
    exact = plant.constants.exact
    ok_l = certified_item(c, "constants", f"l_x (4.6), ‖·‖{norm}", "l_x", l_x, src, scn.plant, plant,
                          "l_x", cfg.norm, over="X", domain="X",
                          analytic=cfg.l_x is None and "l_x" in exact)
    ok_f = certified_item(c, "constants", f"f_max (4.7), ‖·‖{norm}", "f_max", f_max, fsrc, scn.plant, plant,
                          "f_max", cfg.norm, over="X", domain="X",
                          analytic=cfg.f_max is None and "f_max" in exact)
    if not (ok_l and ok_f):  # no certificate: sampled, never holds
        pts = grid(X.lower, X.upper)
        x = ca.SX.sym("x", n)
        jac = ca.Function("J", [x], [ca.jacobian(plant.drift(x), x)])
        Js = np.asarray(jac.map(len(pts))(pts.T), float).reshape(n, len(pts), n).transpose(1, 0, 2)
        lx_seen = float(np.max(np.linalg.norm(Js, ordv, axis=(1, 2))))
        F = np.array([plant.drift_numpy(p) for p in pts])
        f_seen = float(np.max(np.linalg.norm(F, ordv, axis=1)))
        if not ok_l:
            c.add("constants", f"l_x (4.6), ‖·‖{norm}", fmt(l_x),
                  f"{src}; no certificate; sampled {len(pts)} points of X, max ‖∂f/∂x‖{norm} = {fmt(lx_seen)}",
                  "unproven (sampled: a lower estimate)" if lx_seen <= l_x * (1 + 1e-9) else
                  f"wrong (given {fmt(l_x)} < sampled sup ‖∂f/∂x‖{norm} = {fmt(lx_seen)}; Lemma 1 (4.13) is not backed)",
                  lx_seen <= l_x * (1 + 1e-9), f"l_x = {fmt(l_x)} only sampled" if lx_seen <= l_x * (1 + 1e-9)
                  else f"l_x = {fmt(l_x)} below the sampled {fmt(lx_seen)}", how="sampled")
        if not ok_f:
            c.add("constants", f"f_max (4.7), ‖·‖{norm}", fmt(f_max),
                  f"{fsrc}; no certificate; sampled max ‖f(x)‖{norm} = {fmt(f_seen)} over {len(pts)} points",
                  "unproven (sampled: a lower estimate)" if f_seen <= f_max * (1 + 1e-9) else
                  f"wrong (given {fmt(f_max)} < sampled {fmt(f_seen)})", f_seen <= f_max * (1 + 1e-9),
                  f"f_max = {fmt(f_max)} only sampled" if f_seen <= f_max * (1 + 1e-9)
                  else f"f_max = {fmt(f_max)} below the sampled {fmt(f_seen)}", how="sampled")
    bu_max = max_norm_over_box(Bu, U.lower, U.upper, cfg.norm)
    c.add("constants", "max_U ‖Bu‖", fmt(bu_max), "analytic (box vertices)", "holds", how="analytic")
    c.add("constants", "Γ ∈ (0, 1) (4.11)", f"{G:g}", "given (validated)", "holds", how="analytic")
    mode = cfg.tightening  # theory | example | none
    s = eampc_sets(l_x, f_max, bu_max, T, G, N, mode)
    th = eampc_sets(l_x, f_max, bu_max, T, G, N, "theory")
    c.add("constants", "Tφ(T) (4.13)", fmt(T * s["phi_T"]), f"φ(T) = {fmt(s['phi_T'])}", "holds", how="analytic")
    c.add("constants", "Λ(T) (4.19)", fmt(s["Lambda"]), "", "holds", how="analytic")
    half = np.minimum(X.upper, -X.lower)  # the box is shrunk by ε on every side
    radii = ", ".join(fmt(e) for e in s["eps"])
    widths = ", ".join(fmt(float(np.min(half)) - e) for e in s["eps"])
    used = {"theory": "the printed (4.21) ε_i = (i+1)Tφ(T) + Σ_{p<i} pTΛ(T)",
            "example": "§4.7's ε_i = Σ_{j<i} γ_j (leaves out Tφ(T))",
            "none": "no tightening"}[mode]
    empty = [i for i, e in enumerate(s["eps"]) if e >= float(np.min(half))]
    if mode == "theory":
        v = "holds" if not empty else f"fails (X̄_{empty[0]} is empty: ε = {fmt(s['eps'][empty[0]])} ≥ {fmt(float(np.min(half)))})"
        heur = False
    else:
        short = float(th["eps"][N] - s["eps"][N])
        v = f"heuristic ({used}: ε_N short of (4.21) by {fmt(short)})"
        heur = True
    c.add("sets", f"ε_0..ε_{N} [tightening: {mode}]", radii, used, v, heur,
          {"theory": "", "example": "tightening: example (§4.7's sets, without the inter-sample "
           "margin Tφ(T))", "none": "no tightening (tightening: none)"}[mode], how="analytic")
    c.add("sets", f"X̄_0..X̄_{N} = X ⊖ B(ε_i), min half-width", widths, "", "", how="analytic")
    if mode != "theory":
        c.add("sets", "(4.21) as printed would give", ", ".join(fmt(float(np.min(half)) - e) for e in th["eps"]),
              "", "", how="analytic")
    # Theorem 1: x0 ∈ X ⊖ B(Tφ(T))
    x0 = np.asarray(scn.plant.x0, float)
    margin = float(np.min(np.minimum(X.upper - x0, x0 - X.lower)))
    need = T * s["phi_T"]
    c.add("assumptions", "Theorem 1: x_0 ∈ X ⊖ B(Tφ(T))", f"margin {fmt(margin)}", f"needs {fmt(need)}",
          "holds" if margin >= need else f"fails (by {fmt(need - margin)})", how="analytic")
    recursion_items(c, cfg, plant, {"l_x": l_x, "f_max": f_max, "bu_max": bu_max})
    c.add("run time", "Ch. 4 Lemma 1 ‖f(x) − σ_k‖ ≤ φ(t − t_k)", "", "", "not checked (a run-time fact: monitor sigma_error)",
          how="not checked")
    c.add("run time", "Ch. 4 Lemma 2 ‖x(t) − z_k(t)‖ ≤ Tφ(T)", fmt(T * s["phi_T"]), "",
          "not checked (a run-time fact: monitor model_mismatch)", how="not checked")
    return c


def _box(lo, hi) -> str:
    """``±a`` for a cube about 0, else ``[lo] .. [hi]``."""
    if np.allclose(lo, -hi) and np.allclose(hi, hi[0]):
        return f"±{fmt(float(hi[0]))}"
    return f"[{', '.join(fmt(v) for v in lo)}] .. [{', '.join(fmt(v) for v in hi)}]"


def _recursion_margin(lo, hi, gammas) -> tuple[float, int]:
    """``min`` over ``i = 1..N−1`` of how far ``S_{i+1} ⊕ B(γ_i)`` stays inside ``S_i`` (box
    rows; ``+inf`` where both are free) and the worst ``i``."""
    worst, at = np.inf, 0
    for i in range(1, len(lo)):  # lo[i-1] is node i
        with np.errstate(invalid="ignore"):
            m = np.r_[(lo[i] - gammas[i]) - lo[i - 1], hi[i - 1] - (hi[i] + gammas[i])]
        m = np.where(np.isnan(m), np.inf, m)
        if m.min() < worst:
            worst, at = float(m.min()), i
    return worst, at


def recursion_items(c: Check, cfg, plant, k: dict) -> None:
    """Theorem 2 on the node sets the FHOCP imposes (``node_sets``, ``terminal_set``,
    ``state_constraints``): the recursion ``S_{i+1} ⊕ B(γ_i) ⊆ S_i`` of its proof, (4.22)
    and (4.23) for ``S_N`` (X̄_N ∩ X_f), and (4.25)'s ``d`` (:mod:`rampc_cli.guarantees.eampc_terminal`)."""
    from rampc_cli.guarantees.eampc_terminal import StepModel, certify_step
    from rampc_cli.solvers.certified import NotCertifiable

    N, T, X = cfg.N, cfg.T, plant.X
    t = Tightening(float(k["l_x"]), float(k["f_max"]), float(k["bu_max"]), T, cfg.Gamma, N, cfg.tightening)
    gam = t.gammas
    try:
        lo, hi = cfg.imposed_sets(plant, t)
    except ValueError as exc:
        c.add("assumptions", "Theorem 2: the imposed node sets", "", "", f"fails ({exc})",
              short="an imposed node set is empty", how="analytic")
        return
    half = np.minimum(hi - np.zeros_like(hi), -lo).min(axis=1)
    rule = (f"node_sets: {cfg.node_sets}" if cfg.state_constraints else "state_constraints: false") + \
        f", terminal_set: {cfg.terminal_set if isinstance(cfg.terminal_set, str) else 'box'}"
    c.add("sets", f"imposed S_1..S_{N} (X̄ at the nodes, S_N ∩ X_f), min half-width",
          ", ".join(fmt(float(v)) for v in half), rule, "", how="analytic")
    # Theorem 1 (4.17): the first predicted node keeps the inter-sample margin 2Tφ(T)
    need1 = 2 * T * t.phi(T)
    m1 = float(np.min(np.r_[lo[0] - X.lower, X.upper - hi[0]]))
    c.add("assumptions", "Theorem 1 (4.17): S_1 ⊆ X ⊖ B(2Tφ(T))", f"margin {fmt(m1)}", f"needs {fmt(need1)}",
          "holds" if m1 >= need1 * (1 - 1e-12) else
          (f"fails (S_1 is {'unbounded' if not np.isfinite(m1) else 'short by ' + fmt(need1 - m1)}: "
           "x(t) ∈ X between samples not established)"),
          short="" if m1 >= need1 * (1 - 1e-12) else "Theorem 1: S_1 ⊄ X ⊖ B(2Tφ(T))", how="analytic")
    worst, at = _recursion_margin(lo, hi, gam)
    fin = np.abs(np.r_[lo.ravel(), hi.ravel()])
    tol = 1e-12 * max(1.0, float(fin[np.isfinite(fin)].max(initial=1.0)))  # rounding of ε_i sums
    c.add("assumptions", "Theorem 2: S_{i+1} ⊕ B(γ_i) ⊆ S_i, i = 1..N−1 (the imposed sets)",
          f"min margin {fmt(worst)}" + (f" (node {at})" if np.isfinite(worst) else ""),
          "γ_i (4.20); boxes grown by γ_i", "holds" if worst >= -tol else
          f"fails (S_{at + 1} ⊕ B(γ_{at}) leaves S_{at} by {fmt(-worst)}: the shifted plan of Theorem 2's "
          "proof need not be feasible)",
          short="" if worst >= -tol else f"Theorem 2 recursion fails for {rule} (by {fmt(-worst)} at node {at})",
          how="analytic")
    sN_lo, sN_hi = lo[-1], hi[-1]
    c.add("assumptions", "(4.22) 0 ∈ int S_N", f"min half-width {fmt(float(half[-1]))}", "",
          "holds" if np.all(sN_lo < 0) and np.all(sN_hi > 0) else "fails (0 is not inside S_N)",
          how="analytic")
    Bu = np.asarray(plant.input_matrix, float)
    Bp = np.linalg.pinv(Bu)
    f0 = np.asarray(plant.drift_numpy(np.zeros(plant.n)), float)
    h0 = float(np.max(np.abs(Bp @ f0)))
    c.add("assumptions", "(4.22) h(0) = 0, h(x) ∈ U for h = sat_U(−B⁺(x/T + f(x)))", f"|B⁺f(0)| = {fmt(h0)}",
          "analytic (saturated to U; the controller's terminal_law)",
          "holds" if h0 <= 1e-12 else f"fails (h(0) ≠ 0: B⁺f(0) = {fmt(h0)})", how="analytic")
    g1 = float(gam[N - 1])
    S_lo, S_hi = sN_lo - g1, sN_hi + g1
    tphi = T * t.phi(N * T)
    t_lo, t_hi = sN_lo + tphi, sN_hi - tphi
    name = "(4.23) x + BTh(x) + Tf(x) ∈ S_N ⊖ B(Tφ(NT)) on S_N ⊕ B(γ_{N−1})"
    if not (np.all(np.isfinite(S_lo)) and np.all(np.isfinite(S_hi))):
        free = bool(np.all(~np.isfinite(t_lo)) and np.all(~np.isfinite(t_hi)))
        c.add("assumptions", name, "S_N unbounded", "", "holds (no terminal state constraint)" if free
              else "not checked (S_N unbounded in some coordinates)", how="analytic" if free else "not checked")
        d_bound = np.nan
    elif np.any(t_lo >= t_hi):
        c.add("assumptions", name, f"Tφ(NT) = {fmt(tphi)}", "", f"fails (S_N ⊖ B(Tφ(NT)) is empty: "
              f"S_N's half-width {fmt(float(half[-1]))} < Tφ(NT))", short="(4.23) fails: S_N ⊖ B(Tφ(NT)) empty",
              how="analytic")
        d_bound = np.nan
    else:
        Q, R, P = cfg.weights(plant.n, plant.m)
        w = 1.0 if cfg.stage_cost == "sum" else T
        try:
            cert = certify_step(StepModel.of(plant, T), S_lo, S_hi, t_lo, t_hi, weights=(Q, R, P, w))
        except NotCertifiable as exc:
            cert = None
            c.add("assumptions", name, "", f"no interval enclosure of f ({exc})", "not checked",
                  short="(4.23) not checked (f has no interval enclosure)", how="not checked")
        d_bound = np.nan
        if cert is not None:
            box = f"S = {_box(S_lo, S_hi)}, target {_box(t_lo, t_hi)}"
            if cert.holds:
                d_bound = cert.d_bound
                c.add("assumptions", name, f"g(S) ⊆ [{', '.join(fmt(v) for v in cert.g_lo)}] .. "
                      f"[{', '.join(fmt(v) for v in cert.g_hi)}]",
                      f"{box}; interval enclosure over {cert.boxes} boxes (solvers/certified)", "holds (certified)",
                      how="certified")
            elif cert.violation is not None:
                x = ", ".join(fmt(v) for v in cert.violation)
                c.add("assumptions", name, f"at x = ({x}) g leaves the target by {fmt(cert.worst)}",
                      f"{box}; a point of S (found by bisection)",
                      f"fails (g(x) leaves S_N ⊖ B(Tφ(NT)) by {fmt(cert.worst)} at x = ({x}))",
                      short=f"(4.23) fails by {fmt(cert.worst)} at x = ({x})", how="analytic")
            else:
                c.add("assumptions", name, f"enclosure excess {fmt(cert.worst)}",
                      f"{box}; undecided within {cert.boxes} boxes", "unproven (not decided)",
                      True, "(4.23) undecided", how="certified")
    c.add("assumptions", "(4.24) Lipschitz L, V_f; L ≥ η(‖x‖)", "", "quadratic cost on bounded X",
          "holds" if np.all(np.linalg.eigvalsh(cfg.cost.matrices(plant.n, plant.m)[0]) > 0)
          else "fails (Q not positive definite: no class-K lower bound η)", how="analytic")
    if np.isfinite(d_bound):
        c.add("assumptions", "(4.25) V_f(g(x)) − V_f(x) ≤ −L(x, h(x)) + d on S_N ⊕ B(γ_{N−1})",
              f"d ≤ {fmt(d_bound)}", "interval bound over the (4.23) boxes", "holds (certified, with this d)",
              how="certified")
    else:
        c.add("assumptions", "(4.25) V_f decrease under h up to d", "", "",
              "not checked (d is bounded only where (4.23) is certified)", how="not checked")


class LemmaBounds:
    """``sigma_error`` and ``model_mismatch`` (Ch. 4 Lemmas 1–2) on the dense truth. The
    lemmas' ``f`` is the drift of the plant actually simulated, ``ẋ − Bu`` (the backend's
    ``segment_xdot``: the model's ``f`` plus the scenario's Δ on ``sim``, servo dynamics on
    ``pincherx_sim``), not the controller's model."""

    def __init__(self, cfg, plant):
        self.ord = np.inf if cfg.norm == "inf" else 2
        c = eampc_constants(cfg, plant)
        self.phi, self.l_x, self.f_max = c["phi"], c["l_x"], c["f_max"]
        self.T, self.Bu = cfg.T, np.asarray(plant.input_matrix, float)

    def update(self, t, t_next, cmd, before, after, emit) -> None:
        if "/estimator/sigma" not in cmd.info:
            return
        ts, xs = after["segment"]
        xs = np.atleast_2d(np.asarray(xs, float))
        sigma = np.asarray(cmd.info["/estimator/sigma"]["sigma"], float)
        tau = np.asarray(ts, float) - ts[0]
        u = np.asarray(after["u_applied"], float)
        bu = self.Bu @ u
        if "segment_xdot" in after:
            F = np.atleast_2d(np.asarray(after["segment_xdot"], float)) - bu[None, :]
            err = np.linalg.norm(F - sigma, self.ord, axis=1)
            bound = self.phi(tau)
            j = int(np.argmax(err / bound))
            emit("sigma_error", float(err[j]), float(bound[j]))
        z = xs[0] + tau[:, None] * (sigma + bu)[None, :]
        mis = float(np.max(np.linalg.norm(xs - z, self.ord, axis=1)))
        emit("model_mismatch", mis, self.T * self.phi(self.T))


class MeasuredMismatch:
    """``model_mismatch_y`` (Ch. 4 Lemma 2 at the sample times, from ``y`` alone; hardware):
    ``value = ‖y(t_{k+1}) − y(t_k) − (t_{k+1} − t_k)(σ_k + B u_k)‖``, ``bound = Tφ(T) + 2ω̄``.
    With ``y = x + ω``, ``‖ω‖ ≤ ω̄`` (:func:`~rampc_cli.guarantees.monitors.noise_radius`:
    the scenario noise plus the encoders' rounding), the value is ``‖x(t_{k+1}) −
    z_k(t_{k+1}) + ω_{k+1} − ω_k‖ ≤ ‖x(t_{k+1}) − z_k(t_{k+1})‖ + 2ω̄``, with ``z_k`` started
    from the measured ``y(t_k)``: a value above the bound proves (4.16) broken for the σ_k
    the controller used. Nothing about Δ is claimed."""

    knows = "measurement"

    def __init__(self, scn, plant):
        from rampc_cli.guarantees.monitors import noise_radius

        cfg = scn.controller
        self.ord = np.inf if cfg.norm == "inf" else 2
        self.phi, self.T = eampc_constants(cfg, plant)["phi"], cfg.T
        self.Bu = np.asarray(plant.input_matrix, float)
        self.slack = 2.0 * noise_radius(scn, plant, cfg.norm)

    def update(self, t, t_next, cmd, before, after, emit) -> None:
        if "/estimator/sigma" not in cmd.info or after.get("y") is None:
            return
        sigma = np.asarray(cmd.info["/estimator/sigma"]["sigma"], float)
        u = np.asarray(after["u_applied"], float)
        y0, y1 = np.asarray(before["y"], float), np.asarray(after["y"], float)
        r = y1 - y0 - (t_next - t) * (sigma + self.Bu @ u)
        emit("model_mismatch_y", float(np.linalg.norm(r, self.ord)), self.T * self.phi(self.T) + self.slack)


EAMPC = Theory(check=check, monitors=lambda scn, plant, controller: [
    LemmaBounds(scn.controller, plant), MeasuredMismatch(scn, plant)])
