"""Ch. 2, AMPC and the classic min-max baseline: the check of Theorem 1's assumptions and the
monitors of Lemmas 1–2.

Check: Assumption 1 (2.4)–(2.5) against the scenario's Δ (sampled), θ, r, γ(T_s), ξ (2.6),
(2.11); Assumption 2 (2.17) is not checked; softened node constraints make the result
heuristic unless the penalty stays inactive (a run-time fact, ``/controller/minmax``
``violation``).

Monitors: ``omega`` (2.6); ``estimation_error`` (Lemma 1): ``‖Δ(t, x(t)) − σ̂(t)‖ ≤ γ(T_s)``
at both ends of every hold interval after the first sample (σ̂ is held on ``[t, t + T_s)``);
``w_set`` (Lemma 2): ``Δ(t, x(t))`` in the outer ball of ``W_k(t)`` of every plan whose
horizon covers ``t`` (``/controller/uncertainty``); ``value`` is ``‖Δ − centre‖``, ``bound``
the radius (the worst plan).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from rampc_cli.controllers.uncertainty import Bounds, gamma
from rampc_cli.guarantees.check import Check, Theory
from rampc_cli.guarantees.common import certified_item, fmt, omega_items, plant_lipschitz_items
from rampc_cli.guarantees.monitors import Omega, ratio


def bounds(cfg, plant) -> Bounds:
    """θ, r, γ, ξ, Υ (2.6), (2.11) from the config's ``uncertainty`` constants."""
    u = cfg.uncertainty
    return Bounds.compute(u.constants(), u.plant_constants(plant),
                          getattr(cfg, "a", math.nan), getattr(cfg, "T_s", math.nan))


def check(scn, plant, adaptive: bool) -> Check:
    cfg = scn.controller
    c = Check(cfg.type, "Ch. 2 Theorem 1 (UUB) under Assumptions 1 and 2" if adaptive else
              "classic min-max MPC with W ≡ Ω = B(θ) (Ch. 2 baseline)")
    u = cfg.uncertainty
    dc, pc = u.constants(), u.plant_constants(plant)
    a = getattr(cfg, "a", math.nan)
    T_s = getattr(cfg, "T_s", math.nan)
    b = Bounds.compute(dc, pc, a, T_s)
    plant_lipschitz_items(c, plant, pc, u.l_x, u.l_u, scn.plant)
    extent_items(c, plant, pc)
    given_F = getattr(u, "F_bar", None) is not None
    if plant.is_linear and not given_F:
        c.add("constants", "F̄ = max_{X×U} ‖f‖", fmt(pc.F_bar), "analytic (vertices, linear f)", "holds",
              how="analytic")
        F_how = "analytic"
    elif certified_item(c, "constants", "F̄ = max_{X×U} ‖f‖", "F̄", pc.F_bar,
                        "given by the scenario" if given_F else "the certified bound", scn.plant, plant,
                        "f_max", "2"):
        F_how = c.items[-1].how
    else:
        c.add("constants", "F̄ = max_{X×U} ‖f‖", fmt(pc.F_bar), "sampled (a lower estimate)",
              "not checked (sampled: a lower estimate)", True, how="sampled")
        F_how = "sampled"
    d = omega_items(c, scn, plant, dc, b)
    if adaptive:
        derived_items(c, b, d, F_how, a, T_s)
    terminal_items(c, cfg, plant, b.theta, d)
    mode = cfg.node_constraints(plant.is_linear)
    exact = mode == "set"
    c.add("assumptions", "robust node constraints (Problem 2)", mode, "",
          "holds (every disturbance of the outer sets, linear plant)" if exact else
          f"fails (constraints: {mode} imposes them for a finite set only)", not exact,
          "" if exact else f"node constraints for a finite set only (constraints: {mode})", how="analytic")
    if not cfg.uses_qp(plant.is_linear):
        c.add("assumptions", "Problem 2 solved exactly", f"RK4 × {cfg.substeps} per δ, IPOPT",
              "solvers/minmax_nlp.py",
              "fails (the prediction is RK4 and IPOPT returns a local optimum of a non-convex NLP)",
              True, "nonlinear prediction by RK4 and a local NLP optimum (IPOPT)", how="analytic")
    if cfg.soft_constraints is not None:
        c.add("assumptions", "node constraints hard", f"soft, ℓ1 penalty {cfg.soft_constraints:g}", "",
              "softened: guaranteed only while the penalty stays inactive (a run-time fact: "
              "/controller/minmax violation)", True,
              f"node constraints softened (ℓ1 penalty {cfg.soft_constraints:g}): a guarantee only "
              "while the penalty stays inactive", how="analytic")
    c.add("assumptions", "inner max of Problem 2", f"{cfg.cuts} cutting planes",
          "solvers/minmax.py" if cfg.uses_qp(plant.is_linear) else "solvers/minmax_nlp.py",
          ("holds for the constraints (exact); the worst-case cost is a lower estimate "
           "(extreme scenarios + cuts)") if exact else
          "heuristic (the worst-case cost is a lower estimate: extreme scenarios + cuts; "
          "gap logged in /controller/minmax)", not exact, how="analytic")
    return c


def box_rpi_gain(A, B, lo, hi, ulo, uhi, theta: float, open_loop: bool = False):
    """A linear terminal law ``h(x) = Kx`` that makes the box ``[lo, hi]`` robustly positively
    invariant for ``ẋ = Ax + Bh(x) + w``, ``‖w‖₂ ≤ θ``, with ``h(x) ∈ U`` on it: the LP that
    maximises the margin ``s`` (also of ``h ∈ U``) of Nagumo's condition on every face
    (``±(A v + B K v)_i + θ ≤ −s`` at the vertices ``v`` of the face ``x_i = hi_i`` / ``lo_i``:
    the field is affine on a face and ``max_{‖w‖≤θ} w_i = θ``) and of ``ulo ≤ K v ≤ uhi`` at the
    box's vertices (convexity). ``open_loop``: ``K = 0`` (``h ≡ 0``, an input Problem 2 can
    hold). Returns ``(K, margin)``: ``margin ≥ 0`` ⇔ the box is RPI under ``h`` (Aubin's
    viability theorem: ``F(x) = A x + B K x + B(θ)`` is Lipschitz with convex compact values)."""
    from scipy.optimize import linprog

    n, m = B.shape
    V = np.array(list(itertools.product(*zip(lo, hi))), float)
    rows, rhs = [], []
    for i in range(n):
        for side, bound in ((1.0, hi[i]), (-1.0, lo[i])):
            for v in V[np.isclose(V[:, i], bound)]:
                # side·(A v)_i + side·(B K v)_i + θ + s ≤ 0, K row-major in the variables
                row = np.zeros(n * m + 1)
                row[: n * m] = side * np.outer(B[i], v).reshape(-1)
                row[-1] = 1.0
                rows.append(row)
                rhs.append(-side * float(A[i] @ v) - theta)
    for v in V:
        for j in range(m):
            row = np.zeros(n * m + 1)
            row[j * n:(j + 1) * n] = v
            neg = -row
            row[-1] = neg[-1] = 1.0  # the margin of h ∈ U too
            rows += [row, neg]
            rhs += [uhi[j], -ulo[j]]
    cost = np.zeros(n * m + 1)
    cost[-1] = -1.0
    bounds = [(0.0, 0.0) if open_loop else (-1e3, 1e3)] * (n * m) + [(None, 1e3)]
    res = linprog(cost, A_ub=np.array(rows), b_ub=np.array(rhs), bounds=bounds, method="highs")
    if res.status != 0:
        return None, -math.inf
    K = res.x[: n * m].reshape(m, n)
    # the margin recomputed from K (not the LP's s): what the verdict rests on
    margin = min(-side * float((A[i] + B[i] @ K) @ v) - theta
                 for i in range(n) for side, bound in ((1.0, hi[i]), (-1.0, lo[i]))
                 for v in V[np.isclose(V[:, i], bound)])
    uv = V @ K.T
    margin = min(margin, float(np.min(uhi - uv)), float(np.min(uv - ulo)))
    return K, margin


def terminal_items(c: Check, cfg, plant, theta: float, d) -> None:
    """Assumption 2 (i)–(v), (2.17) for a linear plant and a box X_f (``terminal_set: X`` or a
    box): h(x) = Kx from :func:`box_rpi_gain` (``analytic``: exact vertex conditions); (iii),
    (iv) from positive definite Q, P; (v) holds with the constant ``c`` bounded in closed form
    (any finite c gives UUB; it sizes the ultimate bound). Otherwise ``not checked``."""
    name = "Assumption 2 (i)–(v), (2.17): X_f RPI under h, h(X_f) ⊂ U, V_f decrease up to c"
    Xf = cfg.terminal_set
    if not plant.is_linear or Xf == "none" or cfg.cost.P in ("none", "riccati"):
        c.add("assumptions", name, "", f"X_f = {Xf if isinstance(Xf, str) else 'box'}",
              "not checked (a terminal law h is constructed for a linear plant, a box X_f and a "
              "given P only)", how="not checked")
        return
    xr, ur = cfg.cost.references(plant.n, plant.m)
    if np.any(xr != 0) or np.any(ur != 0):
        c.add("assumptions", name, "", "tracking cost (x_ref, u_ref ≠ 0)",
              "not checked (Assumption 2 is stated for the origin)", how="not checked")
        return
    lo, hi = (plant.X.lower, plant.X.upper) if Xf == "X" else (np.asarray(Xf.lower, float), np.asarray(Xf.upper, float))
    where = "X_f = X" if Xf == "X" else f"X_f = box [{', '.join(fmt(v) for v in lo)}] … [{', '.join(fmt(v) for v in hi)}]"
    inside = bool(np.all(lo >= plant.X.lower) and np.all(hi <= plant.X.upper) and np.all(lo < 0) and np.all(hi > 0))
    # Problem 2 optimises open-loop inputs for every Δ of W_k: Theorem 1's candidate (the
    # shifted plan with h appended) is one of them only if h is an input, h ≡ 0
    K0, margin0 = box_rpi_gain(plant.A, plant.B, lo, hi, plant.U.lower, plant.U.upper, theta, open_loop=True)
    K, margin = (K0, margin0) if margin0 >= 0 else \
        box_rpi_gain(plant.A, plant.B, lo, hi, plant.U.lower, plant.U.upper, theta)
    Q, R = cfg.cost.matrices(plant.n, plant.m)
    P = np.diag(cfg.cost.P) if not isinstance(cfg.cost.P[0], list) else np.asarray(cfg.cost.P, float)
    pd = bool(np.all(np.linalg.eigvalsh(Q) > 0) and np.all(np.linalg.eigvalsh((P + P.T) / 2) > 0))
    if K is None or margin < 0 or not inside or not pd:
        why = ("X_f is not inside X with 0 in its interior" if not inside else
               "Q or P not positive definite: (iii)–(iv) fail" if not pd else
               f"no linear h with h(X_f) ⊂ U keeps X_f invariant under ‖w‖ ≤ θ = {fmt(theta)}: "
               f"best margin {fmt(margin)}")
        c.add("assumptions", name, "", where, f"fails ({why})", how="analytic",
              short=f"Assumption 2 fails ({why})")
        return
    Acl = plant.A + plant.B @ K
    M = Acl.T @ P + P @ Acl + Q + K.T @ R @ K
    V = np.array(list(itertools.product(*zip(lo, hi))), float)
    r2 = float(max(v @ v for v in V))
    top = max(float(np.max(np.linalg.eigvalsh((M + M.T) / 2))), 0.0) * r2
    cval = top + 2.0 * d.bounds.sup * float(np.linalg.norm(P, 2)) * math.sqrt(r2)
    src = (f"{where}; Nagumo's condition on every face and h ∈ U at the vertices (an LP, re-checked: "
           f"margin {fmt(margin)} ≥ 0); Q, P ≻ 0; (2.17) holds with c ≤ {fmt(cval)}")
    if margin0 >= 0:
        c.add("assumptions", name, "h ≡ 0 (an input Problem 2 holds)", src, "holds", how="analytic")
        return
    gain = f"h(x) = Kx, K = [{', '.join(fmt(k + 0.0) for k in K.reshape(-1))}]"
    c.add("assumptions", name, gain, src,
          f"unproven (h keeps X_f invariant, but it is a state feedback: Problem 2 optimises open-loop "
          f"inputs for every Δ of W_k, so Theorem 1's candidate — the shifted plan with h appended — is "
          f"not one of them; under h ≡ 0 X_f is not invariant: margin {fmt(margin0)})", True,
          f"Assumption 2 only with a feedback h ({gain}); under the open-loop h ≡ 0 X_f is not invariant "
          f"(margin {fmt(margin0)}): recursive feasibility of Problem 2 unproven", how="analytic")


def extent_items(c: Check, plant, pc) -> None:
    """X̄ = max_X ‖x‖ and Ū = max_U ‖u‖ (exact at a vertex) against the values used (an
    override below them is ``wrong``)."""
    for sym, used, box in (("X̄", pc.X_bar, plant.X), ("Ū", pc.U_bar, plant.U)):
        exact = float(box.max_norm())
        c.add("constants", f"{sym} = max ‖·‖ over {'X' if sym == 'X̄' else 'U'}", fmt(used),
              f"analytic (box vertices: {fmt(exact)})",
              "holds" if used >= exact * (1 - 1e-12) else f"wrong ({fmt(used)} < {fmt(exact)})", how="analytic")


def weakest(*hows: str) -> str:
    """The provenance of a value computed from values of these provenances."""
    for h in ("not checked", "sampled", "given", "certified"):
        if h in hows:
            return h
    return "analytic"


def derived_items(c: Check, b: Bounds, d, F_how: str, a: float, T_s: float) -> None:
    """r, γ(T_s), ξ (2.11) used against what (2.11) gives with Δ's bounds (``d``,
    :class:`~rampc_cli.guarantees.common.DeltaCheck`) and the plant constants used: a value
    below is ``wrong`` (Lemma 1's γ, the sets' φ are then not backed), whatever constant made it."""
    db, pc = d.bounds, b.plant
    how = weakest(d.how, F_how)
    X_bar = d.rho[1]
    if d.how != "analytic":  # no closed-form derivative bounds: r is unbacked
        for name, v in (("r (2.11)", b.r), ("γ(T_s) = 2rT_s + (1 − e^{−aT_s})θ (2.11)", b.gamma)):
            c.add("constants", name, fmt(v), "from the given constants",
                  "not checked (Δ has no closed-form bounds: r needs ‖∂Δ/∂t‖, ‖∂Δ/∂x‖)", how="not checked")
        need_r = need_g = math.nan
    else:
        need_r = db.dt[0] * X_bar + db.dt[1] + (db.dx[0] * X_bar + db.dx[1]) * (pc.F_bar + db.sup)
        need_g = gamma(need_r, db.sup, a, T_s)
        for name, sym, v, need, src in (
                ("r (2.11)", "r", b.r, need_r, "r = l_Δt X̄ + b_Δt + (l_Δx X̄ + b_Δx)(F̄ + θ)"),
                ("γ(T_s) = 2rT_s + (1 − e^{−aT_s})θ (2.11)", "γ(T_s)", b.gamma, need_g, f"a = {a:g}, T_s = {T_s:g}")):
            ok = v >= need * (1 - 1e-9) - 1e-12
            c.add("constants", name, fmt(v), f"{src} from the given constants; with Δ's analytic bounds "
                  f"{fmt(need)}", "holds" if ok else
                  f"wrong ({sym} = {fmt(v)} < {fmt(need)}, what (2.11) gives with Δ's analytic bounds)",
                  short="" if ok else f"{sym} = {fmt(v)} below {fmt(need)}, what (2.11) gives with Δ's analytic "
                  "bounds", how=how)
    need_xi = pc.l_u * pc.U_bar + (db.at_zero if d.how == "analytic" else math.nan)
    ok = d.how == "analytic" and b.xi >= need_xi * (1 - 1e-9) - 1e-12
    c.add("constants", "ξ = l_u Ū + b_Δ, Υ(T_s)", f"{fmt(b.xi)}, {fmt(b.upsilon)}",
          f"with Δ's {d.how} bound of ‖Δ(t, 0)‖: ξ ≥ {fmt(need_xi)}",
          "holds" if ok else ("not checked (b_Δ only sampled)" if d.how != "analytic" else
                              f"wrong (ξ = {fmt(b.xi)} < {fmt(need_xi)})"),
          how=weakest(d.how, F_how) if d.how == "analytic" else "not checked")
    c.add("run time", "Lemma 1: ‖Δ − σ̂‖ ≤ γ(T_s) after the first sample", fmt(b.gamma), "",
          "not checked (a run-time fact: monitor estimation_error)", how="not checked")
    c.add("run time", "Lemma 2: Δ(t, x(t)) ∈ W_k(t) (2.15)–(2.16)", "", "",
          "not checked (a run-time fact: monitor w_set)", how="not checked")


class EstimationError:
    """``estimation_error`` (Ch. 2 Lemma 1)."""

    def __init__(self, gamma: float, T_s: float):
        self.gamma, self.T_s = gamma, T_s

    def update(self, t, t_next, cmd, before, after, emit) -> None:
        info = cmd.info
        if "/estimator/sigma_hat" in info and t >= self.T_s - 1e-12 and math.isfinite(self.gamma):
            d0, d1 = np.asarray(before["delta"], float), np.asarray(after["delta"], float)
            s = np.asarray(info["/estimator/sigma_hat"]["sigma_hat"], float)
            emit("estimation_error", max(np.linalg.norm(d0 - s), np.linalg.norm(d1 - s)), self.gamma)


class WSet:
    """``w_set`` (Ch. 2 Lemma 2): Δ in the outer ball of every live plan's ``W_k(t)``."""

    def __init__(self):
        self.plans: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def update(self, t, t_next, cmd, before, after, emit) -> None:
        info = cmd.info
        if "/controller/uncertainty" in info:
            u = info["/controller/uncertainty"]
            self.plans.append((np.asarray(u["t"], float), np.asarray(u["centre"], float),
                               np.asarray(u["radius"], float)))
        if not self.plans:
            return
        d0 = np.asarray(before["delta"], float)
        self.plans = [p for p in self.plans if p[0][-1] > t]
        worst = None
        for grid, centres, radii in self.plans:
            i = int(np.searchsorted(grid, t, side="right")) - 1
            if 0 <= i < len(radii):
                dist = float(np.linalg.norm(d0 - centres[i]))
                if worst is None or ratio(dist, radii[i]) > ratio(*worst):
                    worst = (dist, float(radii[i]))
        if worst is not None:
            emit("w_set", worst[0], worst[1])


def monitors(scn, plant, controller) -> list:
    b = bounds(scn.controller, plant)
    return [Omega(b.theta), EstimationError(b.gamma, getattr(scn.controller, "T_s", 0.0)), WSet()]


AMPC = Theory(check=lambda scn, plant: check(scn, plant, adaptive=True), monitors=monitors)
MINMAX = Theory(check=lambda scn, plant: check(scn, plant, adaptive=False), monitors=monitors)
