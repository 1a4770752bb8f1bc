"""What a scenario's controller can promise: each assumption of its theorem checked (``rampc check``).

For the scenario's controller this lists the constants it uses (with how they were
obtained: ``analytic``, ``sampled`` — with the sample count, the largest value seen and the
bound used — or ``given`` by the scenario), the assumptions of its theorem and the
tightened sets, each with a verdict: ``holds``, ``fails (by how much)``, ``wrong (…)`` (a
given constant below the sampled value: the bound it enters is then not backed) or
``not checked (why)``; and one line: ``guaranteed`` or ``heuristic: <what departs>``.

- ``ampc`` / ``minmax`` (Ch. 2): Assumption 1 (2.4)–(2.5) against the scenario's Δ
  (sampled), θ, r, γ(T_s), ξ (2.6), (2.11); Assumption 2 (2.17) is not checked; softened
  node constraints make the result heuristic unless the penalty stays inactive (a
  run-time fact, ``/controller/minmax`` ``violation``).
- ``lampc`` (Ch. 3): ``L_f`` (3.13), ε (Lemma 1) and ``L_s`` (3.7) sampled, (3.12), (3.8),
  (3.9), (3.16) on sampled points, (3.10), (3.15), (3.18) not checked.
- ``eampc`` (Ch. 4): ``l_x`` (4.6) and ``f_max`` (4.7) against sampled values, φ(T), Λ(T)
  (4.13), (4.19), the sets (4.21) (``tightening``: theory ⇒ printed (4.21); example ⇒
  §4.7's numbers, heuristic), Theorem 1's ``x_0 ∈ X ⊖ B(Tφ(T))``, (4.22)–(4.25).
- ``nmpc``, ``tube``, ``multistage``: what they promise, stated.

Norms: the ∞-norm where the controller says so (``eampc`` ``norm``), else Euclidean.
The result is a plain dict (recorded in every run's manifest under ``check``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, field

import numpy as np

SAMPLES_PER_AXIS = 0  # grid points per coordinate (0: as many as fit in the cap; box edges included)
SEED = 0  # the random part of the samples (reproducible)
SECTIONS = ("constants", "sets", "assumptions", "run time")


@dataclass
class Item:
    """One row: ``section`` (constants | assumptions | sets | run time), a name with its
    equation, the value, how it was obtained, the verdict and whether it departs from the
    theory (``heuristic``)."""

    section: str
    name: str
    value: str
    source: str
    verdict: str
    heuristic: bool = False
    short: str = ""  # what departs, for the verdict line


@dataclass
class Check:
    controller: str
    theorem: str
    items: list[Item] = field(default_factory=list)

    def add(self, section, name, value, source, verdict, heuristic=False, short="") -> None:
        self.items.append(Item(section, name, value, source, verdict, heuristic, short))

    @property
    def departures(self) -> list[str]:
        out = [i.short or f"{i.name} {i.verdict}" for i in self.items
               if i.heuristic or i.verdict.startswith(("fails", "wrong"))]
        unchecked = [i.name for i in self.items  # an assumption nobody checked backs nothing
                     if i.verdict.startswith("not checked") and i.section != "run time" and not i.heuristic]
        return out + ([f"not checked: {'; '.join(unchecked)}"] if unchecked else [])

    @property
    def verdict(self) -> str:
        d = self.departures
        return "guaranteed" if not d else "heuristic: " + "; ".join(d)

    @property
    def guaranteed(self) -> bool:
        return not self.departures

    def as_dict(self) -> dict:
        return {"controller": self.controller, "theorem": self.theorem,
                "items": [asdict(i) for i in self.items], "verdict": self.verdict,
                "guaranteed": self.guaranteed}


def table(check: dict) -> list[str]:
    """The check (``Check.as_dict()``) as text lines."""
    lines = [f"check: {check['controller']} — {check['theorem']}"]
    section = None
    order = {s: i for i, s in enumerate(SECTIONS)}
    for it in sorted(check["items"], key=lambda i: order.get(i["section"], len(order))):
        if it["section"] != section:
            section = it["section"]
            lines.append(f"  {section}:")
        src = f" [{it['source']}]" if it["source"] else ""
        val = f" = {it['value']}" if it["value"] else ""
        lines.append(f"    {it['name']}{val}{src}" + (f": {it['verdict']}" if it["verdict"] else ""))
    lines.append(f"  verdict: {check['verdict']}")
    return lines


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def _grid(lo, hi, per_axis: int = SAMPLES_PER_AXIS, cap: int = 10000) -> np.ndarray:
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


def _order(norm: str):
    return np.inf if norm == "inf" else 2


# --------------------------------------------------------------------------- entry point


_RECORDS: dict[str, dict] = {}


def check_record(scn) -> dict:
    """``check_scenario(scn).as_dict()``, never raising (a check that cannot be made says
    why), computed once per plant + controller + disturbance in a process (sweeps)."""
    import json

    r = scn.resolved()
    key = json.dumps([r["plant"], r["controller"], r["disturbance"], r["noise"], r["duration"]],
                     sort_keys=True)
    if key not in _RECORDS:
        try:
            _RECORDS[key] = check_scenario(scn).as_dict()
        except Exception as exc:  # noqa: BLE001 - the check is a report, never a reason to fail a run
            _RECORDS[key] = {"controller": scn.controller.type, "theorem": "", "items": [],
                             "verdict": f"heuristic: the check could not be made ({type(exc).__name__}: {exc})",
                             "guaranteed": False}
    return _RECORDS[key]


def check_scenario(scn) -> Check:
    """The check of a validated :class:`rampc_cli.scenario.Scenario`."""
    kind = scn.controller.type
    plant = scn.plant.build()
    fn = {"ampc": _minmax_family, "minmax": _minmax_family, "eampc": _eampc, "lampc": _lampc,
          "nmpc": _nmpc, "tube": _tube, "multistage": _multistage}.get(kind)
    if fn is None:
        c = Check(kind, "no theorem recorded for this controller")
        c.add("assumptions", "guarantee", "", "", "not checked (rampc_cli.guarantees knows no theorem for it)", True)
        return c
    return fn(scn, plant)


# --------------------------------------------------------------------------- Δ against Ω


def _disturbance_samples(scn, plant, per_axis: int = 5, times: int = 201):
    """Δ(t, x) on a grid of X × [0, duration]: ``(t (k,), x (k, n), Δ (k, n))``."""
    from rampc_cli.backends.disturbances import build_disturbance

    delta = build_disturbance(scn.disturbance, plant.n)
    xs = _grid(plant.X.lower, plant.X.upper, per_axis, cap=2000)
    ts = np.linspace(0.0, scn.duration, times)
    T, Xs = np.repeat(ts, len(xs)), np.tile(xs, (len(ts), 1))
    D = np.array([np.asarray(delta(t, x), float).reshape(-1) for t, x in zip(T, Xs)])
    return T, Xs, D, delta


def _omega_items(c: Check, scn, plant, dc, bounds, derivatives: bool = True) -> None:
    """Assumption 1 (2.4)–(2.5) and Δ ∈ Ω = B(θ), against the scenario's Δ, sampled."""
    T, Xs, D, delta = _disturbance_samples(scn, plant)
    k = len(T)
    nD = np.linalg.norm(D, axis=1)
    worst = float(nD.max())
    c.add("constants", "θ = l_Δ X̄ + b_Δ (2.6)", _fmt(bounds.theta), "from the given constants",
          "holds" if worst <= bounds.theta * (1 + 1e-9) else
          f"fails (max ‖Δ‖ = {_fmt(worst)} > θ by {_fmt(worst - bounds.theta)})")
    c.items[-1].source += f"; Δ sampled at {k} points of X × [0, {scn.duration:g}] s, max ‖Δ‖ = {_fmt(worst)}"
    ts = np.linspace(0.0, scn.duration, 2001)
    b0 = float(max(np.linalg.norm(delta(t, np.zeros(plant.n))) for t in ts))
    c.add("constants", "b_Δ ≥ ‖Δ(t, 0)‖ (2.5)", _fmt(dc.b_delta), f"given; sampled max {_fmt(b0)} over 2001 t",
          "holds" if b0 <= dc.b_delta * (1 + 1e-9) + 1e-12 else
          f"wrong (given {_fmt(dc.b_delta)} < sampled {_fmt(b0)})")
    # l_Δ: pairs of grid points at the same t; l_t: the same x at neighbouring t
    rng = np.random.default_rng(SEED)
    nx = k // len(np.unique(T))
    Dg = D.reshape(-1, nx, plant.n)  # (times, points, n)
    Xg = Xs[:nx]
    ti, i, j = rng.integers(0, len(Dg), 4000), rng.integers(0, nx, 4000), rng.integers(0, nx, 4000)
    dx = np.linalg.norm(Xg[i] - Xg[j], axis=1)
    ok = dx > 0
    ld = float(np.max(np.linalg.norm(Dg[ti, i] - Dg[ti, j], axis=1)[ok] / dx[ok])) if ok.any() else 0.0
    x_pts = Xs[rng.integers(0, k, 8)]  # 8 states × 2001 times
    h = scn.duration / 2000
    lt = 0.0
    for x in x_pts:
        vals = np.array([delta(t, x) for t in ts])
        lt = max(lt, float(np.max(np.linalg.norm(np.diff(vals, axis=0), axis=1)) / h))
    for name, given_v, seen, eq in (("l_Δ", dc.l_delta, ld, "(2.4)"), ("l_t", dc.l_t, lt, "(2.4)")):
        c.add("constants", f"{name} {eq}", _fmt(given_v), f"given; sampled max ratio {_fmt(seen)}",
              "holds" if seen <= given_v * (1 + 1e-6) + 1e-9 else
              f"wrong (given {_fmt(given_v)} < sampled {_fmt(seen)})")
    if not derivatives:  # θ = l_Δ X̄ + b_Δ is all a tube or a scenario tree uses
        return
    c.add("constants", "l_Δt, b_Δt, l_Δx, b_Δx (2.5)",
          f"{_fmt(dc.l_delta_t)}, {_fmt(dc.b_delta_t)}, {_fmt(dc.l_delta_x)}, {_fmt(dc.b_delta_x)}",
          "given", "not checked (derivative bounds of Δ are not sampled)")


def _plant_lipschitz_items(c: Check, plant, pc, given_lx, given_lu) -> None:
    """l_x, l_u (2.3): exact for a linear plant; otherwise sampled difference quotients of
    ``f`` on X × U (pairs differing in x only, resp. u only) against the value used."""
    if plant.is_linear and given_lx is None and given_lu is None:
        for name, v in (("l_x (2.3)", pc.l_x), ("l_u (2.3)", pc.l_u)):
            c.add("constants", name, _fmt(v), "analytic (‖A‖₂, ‖B‖₂: exact for a linear plant)", "holds")
        return
    seen_x, seen_u, k = _lipschitz_samples(plant)
    for name, v, given, seen in (("l_x (2.3)", pc.l_x, given_lx, seen_x), ("l_u (2.3)", pc.l_u, given_lu, seen_u)):
        src = "given by the scenario" if given is not None else "plant constant"
        src += f"; sampled max ratio {_fmt(seen)} over {k} pairs of X × U"
        c.add("constants", name, _fmt(v), src,
              "holds (on the samples)" if seen <= v * (1 + 1e-9) else
              f"wrong (used {_fmt(v)} < sampled {_fmt(seen)})")


def _lipschitz_samples(plant, pairs: int = 20000) -> tuple[float, float, int]:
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


# --------------------------------------------------------------------------- AMPC, min-max


def _minmax_family(scn, plant) -> Check:
    from rampc_cli.controllers.uncertainty import Bounds

    cfg = scn.controller
    adaptive = cfg.type == "ampc"
    c = Check(cfg.type, "Ch. 2 Theorem 1 (UUB) under Assumptions 1 and 2" if adaptive else
              "classic min-max MPC with W ≡ Ω = B(θ) (Ch. 2 baseline)")
    u = cfg.uncertainty
    dc, pc = u.constants(), u.plant_constants(plant)
    a = getattr(cfg, "a", math.nan)
    T_s = getattr(cfg, "T_s", math.nan)
    b = Bounds.compute(dc, pc, a, T_s)
    _plant_lipschitz_items(c, plant, pc, u.l_x, u.l_u)
    c.add("constants", "X̄ = max_X ‖x‖, Ū = max_U ‖u‖", f"{_fmt(pc.X_bar)}, {_fmt(pc.U_bar)}",
          "analytic (box vertices)", "holds")
    c.add("constants", "F̄ = max_{X×U} ‖f‖", _fmt(pc.F_bar),
          "analytic (vertices, linear f)" if pc.F_bar_exact else "sampled (a lower estimate)",
          "holds" if pc.F_bar_exact else "not checked (sampled: a lower estimate)", not pc.F_bar_exact)
    _omega_items(c, scn, plant, dc, b)
    if adaptive:
        c.add("constants", "r (2.11)", _fmt(b.r), "from the given constants", "holds")
        c.add("constants", "γ(T_s) = 2rT_s + (1 − e^{−aT_s})θ (2.11)", _fmt(b.gamma),
              f"a = {a:g}, T_s = {T_s:g}", "holds")
        c.add("constants", "ξ = l_u Ū + b_Δ, Υ(T_s)", f"{_fmt(b.xi)}, {_fmt(b.upsilon)}", "", "holds")
        c.add("run time", "Lemma 1: ‖Δ − σ̂‖ ≤ γ(T_s) after the first sample", _fmt(b.gamma), "",
              "not checked (a run-time fact: monitor estimation_error)")
        c.add("run time", "Lemma 2: Δ(t, x(t)) ∈ W_k(t) (2.15)–(2.16)", "", "",
              "not checked (a run-time fact: monitor w_set)")
    c.add("assumptions", "Assumption 2 (i)–(v), (2.17): X_f RPI under h, V_f decrease", "",
          f"X_f = {cfg.terminal_set if isinstance(cfg.terminal_set, str) else 'box'}",
          "not checked (no terminal law h is constructed; the dissertation states it is "
          "verified for the aircraft with X_f = X)")
    mode = cfg.node_constraints(plant.is_linear)
    exact = mode == "set"
    c.add("assumptions", "robust node constraints (Problem 2)", mode, "",
          "holds (every disturbance of the outer sets, linear plant)" if exact else
          f"fails (constraints: {mode} imposes them for a finite set only)", not exact,
          "" if exact else f"node constraints for a finite set only (constraints: {mode})")
    if not cfg.uses_qp(plant.is_linear):
        c.add("assumptions", "Problem 2 solved exactly", f"RK4 × {cfg.substeps} per δ, IPOPT",
              "solvers/minmax_nlp.py",
              "fails (the prediction is RK4 and IPOPT returns a local optimum of a non-convex NLP)",
              True, "nonlinear prediction by RK4 and a local NLP optimum (IPOPT)")
    if cfg.soft_constraints is not None:
        c.add("assumptions", "node constraints hard", f"soft, ℓ1 penalty {cfg.soft_constraints:g}", "",
              "softened: guaranteed only while the penalty stays inactive (a run-time fact: "
              "/controller/minmax violation)", True,
              f"node constraints softened (ℓ1 penalty {cfg.soft_constraints:g}): a guarantee only "
              "while the penalty stays inactive")
    c.add("assumptions", "inner max of Problem 2", f"{cfg.cuts} cutting planes",
          "solvers/minmax.py" if cfg.uses_qp(plant.is_linear) else "solvers/minmax_nlp.py",
          ("holds for the constraints (exact); the worst-case cost is a lower estimate "
           "(extreme scenarios + cuts)") if exact else
          "heuristic (the worst-case cost is a lower estimate: extreme scenarios + cuts; "
          "gap logged in /controller/minmax)", not exact)
    return c


# --------------------------------------------------------------------------- EAMPC


def eampc_sets(l_x, f_max, bu_max, T, Gamma, N, mode: str) -> dict:
    """φ(T), Λ(T) (4.13), (4.19), γ_i (4.20) and ε_0..ε_N under ``mode`` (``theory``: the
    printed (4.21); ``example``: §4.7's ``ε_i = Σ_{j<i} γ_j``; ``none``), from the very
    :class:`~rampc_cli.controllers.eampc.Tightening` the controller uses."""
    from rampc_cli.controllers.eampc import Tightening

    t = Tightening(float(l_x), float(f_max), float(bu_max), float(T), float(Gamma), int(N), mode)
    return {"phi_T": t.phi(T), "Lambda": t.Lambda, "gammas": t.gammas, "eps": t.eps,
            "phi_NT": t.phi(N * T)}


def eampc_constants(cfg, plant) -> dict:
    """``l_x``, ``f_max``, ``max_U ‖Bu‖`` as the EAMPC config uses them (given, else the
    plant's ``l_x`` and ``f_max = l_x max_X ‖x‖`` (4.7)) and ``phi(τ)`` (4.13)."""
    from rampc_cli.controllers.eampc import max_norm_over_box

    X, U, n = plant.X, plant.U, plant.n
    l_x = cfg.l_x if cfg.l_x is not None else plant.constants.get("l_x")
    f_max = cfg.f_max if cfg.f_max is not None else l_x * max_norm_over_box(np.eye(n), X.lower, X.upper, cfg.norm)
    bu_max = max_norm_over_box(np.asarray(plant.input_matrix, float), U.lower, U.upper, cfg.norm)
    GT = cfg.Gamma * cfg.T
    return {"l_x": l_x, "f_max": f_max, "bu_max": bu_max,
            "phi": lambda tau: l_x * (f_max + bu_max) * (tau + GT)}


def _eampc_mode(cfg) -> str:
    return cfg.tightening  # theory | example | none (controllers/eampc.py)


def _eampc(scn, plant) -> Check:
    import casadi as ca

    from rampc_cli.controllers.eampc import max_norm_over_box

    cfg = scn.controller
    c = Check("eampc", "Ch. 4 Theorems 1–3 (x ∈ X between samples, recursive feasibility, UUB)")
    n, N, T, G = plant.n, cfg.N, cfg.T, cfg.Gamma
    ordv, X, U = _order(cfg.norm), plant.X, plant.U
    Bu = np.asarray(plant.input_matrix, float)
    pts = _grid(X.lower, X.upper)
    x = ca.SX.sym("x", n)
    jac = ca.Function("J", [x], [ca.jacobian(plant.drift(x), x)])
    Js = np.asarray(jac.map(len(pts))(pts.T), float).reshape(n, len(pts), n).transpose(1, 0, 2)
    lx_seen = float(np.max(np.linalg.norm(Js, ordv, axis=(1, 2))))
    F = np.array([plant.drift_numpy(p) for p in pts])
    f_seen = float(np.max(np.linalg.norm(F, ordv, axis=1)))
    l_x = cfg.l_x if cfg.l_x is not None else plant.constants.get("l_x")
    src = "given by the scenario" if cfg.l_x is not None else "plant constant"
    norm = "∞" if cfg.norm == "inf" else "2"
    verdict = ("holds" if lx_seen <= l_x * (1 + 1e-9) else
               f"wrong (given {_fmt(l_x)} < sampled sup ‖∂f/∂x‖{norm} = {_fmt(lx_seen)}; Lemma 1 (4.13) is not backed)")
    c.add("constants", f"l_x (4.6), ‖·‖{norm}", _fmt(l_x),
          f"{src}; sampled {len(pts)} points of X, max ‖∂f/∂x‖{norm} = {_fmt(lx_seen)}, bound used {_fmt(l_x)}",
          verdict, short=f"l_x = {_fmt(l_x)} below the sampled {_fmt(lx_seen)}")
    x_max = max_norm_over_box(np.eye(n), X.lower, X.upper, cfg.norm)
    f_max = cfg.f_max if cfg.f_max is not None else l_x * x_max
    fsrc = "given by the scenario" if cfg.f_max is not None else "l_x · max_X ‖x‖ (4.7)"
    c.add("constants", f"f_max (4.7), ‖·‖{norm}", _fmt(f_max),
          f"{fsrc}; sampled max ‖f(x)‖{norm} = {_fmt(f_seen)} over {len(pts)} points",
          "holds" if f_seen <= f_max * (1 + 1e-9) else f"wrong (given {_fmt(f_max)} < sampled {_fmt(f_seen)})",
          short=f"f_max = {_fmt(f_max)} below the sampled {_fmt(f_seen)}")
    bu_max = max_norm_over_box(Bu, U.lower, U.upper, cfg.norm)
    c.add("constants", "max_U ‖Bu‖", _fmt(bu_max), "analytic (box vertices)", "holds")
    c.add("constants", "Γ ∈ (0, 1) (4.11)", f"{G:g}", "given", "holds")
    mode = _eampc_mode(cfg)
    s = eampc_sets(l_x, f_max, bu_max, T, G, N, mode)
    th = eampc_sets(l_x, f_max, bu_max, T, G, N, "theory")
    c.add("constants", "Tφ(T) (4.13)", _fmt(T * s["phi_T"]), f"φ(T) = {_fmt(s['phi_T'])}", "holds")
    c.add("constants", "Λ(T) (4.19)", _fmt(s["Lambda"]), "", "holds")
    half = np.minimum(X.upper, -X.lower)  # the box is shrunk by ε on every side
    radii = ", ".join(_fmt(e) for e in s["eps"])
    widths = ", ".join(_fmt(float(np.min(half)) - e) for e in s["eps"])
    used = {"theory": "the printed (4.21) ε_i = (i+1)Tφ(T) + Σ_{p<i} pTΛ(T)",
            "example": "§4.7's ε_i = Σ_{j<i} γ_j (leaves out Tφ(T))",
            "none": "no tightening"}[mode]
    empty = [i for i, e in enumerate(s["eps"]) if e >= float(np.min(half))]
    if mode == "theory":
        v = "holds" if not empty else f"fails (X̄_{empty[0]} is empty: ε = {_fmt(s['eps'][empty[0]])} ≥ {_fmt(float(np.min(half)))})"
        heur = False
    else:
        short = float(th["eps"][N] - s["eps"][N])
        v = f"heuristic ({used}: ε_N short of (4.21) by {_fmt(short)})"
        heur = True
    c.add("sets", f"ε_0..ε_{N} [tightening: {mode}]", radii, used, v, heur,
          {"theory": "", "example": "tightening: example (§4.7's sets, without the inter-sample "
           "margin Tφ(T))", "none": "no tightening (tightening: none)"}[mode])
    c.add("sets", f"X̄_0..X̄_{N} = X ⊖ B(ε_i), min half-width", widths, "", "")
    if mode != "theory":
        c.add("sets", "(4.21) as printed would give", ", ".join(_fmt(float(np.min(half)) - e) for e in th["eps"]),
              "", "")
    # Theorem 1: x0 ∈ X ⊖ B(Tφ(T))
    x0 = np.asarray(scn.plant.x0, float)
    margin = float(np.min(np.minimum(X.upper - x0, x0 - X.lower)))
    need = T * s["phi_T"]
    c.add("assumptions", "Theorem 1: x_0 ∈ X ⊖ B(Tφ(T))", f"margin {_fmt(margin)}", f"needs {_fmt(need)}",
          "holds" if margin >= need else f"fails (by {_fmt(need - margin)})")
    # (4.22): 0 ∈ int X̄_N; X̄_N ⊕ B(γ_{N−1}) ⊂ X_U = {x ∈ X̄_{N−1} | h(x) ∈ U}, h = −B⁺(x/T + f(x))
    epsN = s["eps"][N]
    c.add("assumptions", "(4.22) 0 ∈ int X̄_N", f"ε_N = {_fmt(epsN)}", "",
          "holds" if epsN < float(np.min(half)) else "fails (X̄_N empty)")
    g1 = float(s["gammas"][N - 1]) if N >= 1 else 0.0
    grow = epsN - g1
    inner = s["eps"][N - 1] if N >= 2 else 0.0
    c.add("assumptions", "(4.22) X̄_N ⊕ B(γ_{N−1}) ⊂ X̄_{N−1}", f"ε_N − γ_{{N−1}} = {_fmt(grow)}",
          f"ε_{{N−1}} = {_fmt(inner)}",
          "holds" if grow >= inner - 1e-12 else f"fails (by {_fmt(inner - grow)})")
    Binv = np.linalg.pinv(Bu)
    lo, hi = X.lower + epsN - g1, X.upper - epsN + g1
    if np.all(lo <= hi):
        P = _grid(lo, hi)
        H = np.array([-Binv @ (p / T + plant.drift_numpy(p)) for p in P])
        excess = float(np.max(U.violation(H)))
        c.add("assumptions", "(4.22) h(x) = −B⁺(x/T + f(x)) ∈ U on X̄_N ⊕ B(γ_{N−1})",
              f"max excess {_fmt(excess)}", f"sampled {len(P)} points",
              "holds" if excess <= 1e-9 else f"fails (h leaves U by up to {_fmt(excess)})",
              short=f"(4.22) fails: h leaves U by up to {_fmt(excess)}")
        nxt = np.array([p + T * (Bu @ h) + T * plant.drift_numpy(p) for p, h in zip(P, H)])
        lim = float(np.min(half)) - epsN - T * s["phi_NT"]
        out = float(np.max(np.linalg.norm(nxt, np.inf, axis=1)))
        c.add("assumptions", "(4.23) x + BTh(x) + Tf(x) ∈ X̄_N ⊖ B(Tφ(NT))",
              f"max ‖·‖∞ {_fmt(out)}", f"bound {_fmt(lim)}; sampled {len(P)} points",
              "holds" if out <= lim + 1e-9 else f"fails (by {_fmt(out - lim)})")
    else:
        c.add("assumptions", "(4.22)–(4.23) on X̄_N ⊕ B(γ_{N−1})", "", "", "fails (X̄_N is empty)")
    c.add("assumptions", "(4.24) Lipschitz L, V_f; L ≥ η(‖x‖)", "", "quadratic cost on bounded X",
          "holds" if np.all(np.linalg.eigvalsh(cfg.cost.matrices(n, plant.m)[0]) > 0)
          else "fails (Q not positive definite: no class-K lower bound η)")
    c.add("assumptions", "(4.25) V_f decrease under h up to d", "", "",
          "not checked (holds for some d on a bounded set; d is not computed)")
    c.add("run time", "Ch. 4 Lemma 1 ‖f(x) − σ_k‖ ≤ φ(t − t_k)", "", "", "not checked (a run-time fact: monitor sigma_error)")
    c.add("run time", "Ch. 4 Lemma 2 ‖x(t) − z_k(t)‖ ≤ Tφ(T)", _fmt(T * s["phi_T"]), "",
          "not checked (a run-time fact: monitor model_mismatch)")
    return c


# --------------------------------------------------------------------------- LAMPC


def _lampc(scn, plant) -> Check:
    from rampc_cli.controllers.lampc import (
        GivenTightening,
        lam_model,
        terminal_gain,
        theory_constants,
        tightening_radii,
    )

    cfg = scn.controller
    c = Check("lampc", "Ch. 3 Theorem 1 (feasibility, (3.8)–(3.10), (3.12)) and Theorem 2 (UUB, Assumption 2, (3.18))")
    L_f = cfg.lipschitz if cfg.lipschitz is not None else plant.constants.get("L_f")
    src = "given by the scenario" if cfg.lipschitz is not None else "analytic (the plant's sup ‖∂f/∂x‖₂ over X × U)"
    c.add("constants", "L_f (3.13)", _fmt(L_f), src, "holds" if cfg.lipschitz is None else
          "not checked (a given constant)")
    model = lam_model(cfg, plant, L_f)
    eps_th, ls_th = theory_constants(model, plant, cfg.theory_grid)
    g = cfg.theory_grid + (cfg.theory_grid % 2)
    count = g ** (plant.n + plant.m)
    sampled = f"sampled on a {g}-point grid per coordinate of X × U ({count} points) + local refinement"
    t = cfg.tightening
    if isinstance(t, GivenTightening):
        eps, L_s, how = t.epsilon, t.L_s, "given by the scenario"
    elif t == "theory":
        eps, L_s, how = eps_th, ls_th, "theory"
    else:
        eps, L_s, how = 0.0, 0.0, "none"
    for name, used, seen in (("ε (Lemma 1)", eps, eps_th), ("L_s (3.7)", L_s, ls_th)):
        c.add("constants", name, _fmt(used), f"{how}; {sampled}: max {_fmt(seen)}",
              "holds" if used >= seen * (1 - 1e-9) else f"wrong (used {_fmt(used)} < sampled {_fmt(seen)})",
              how != "theory", f"{name.split()[0]} = {_fmt(used)} ({how}) below the sampled {_fmt(seen)}"
              if used < seen * (1 - 1e-9) else f"{name.split()[0]} {how}")
    half = float(np.min(np.minimum(plant.X.upper, -plant.X.lower)))
    N = cfg.N
    r_used = tightening_radii(eps, L_s, N)
    r_th = tightening_radii(eps_th, ls_th, N)
    c.add("sets", f"r_1..r_{N} used (3.12) [{how}]", ", ".join(_fmt(r) for r in r_used[1:]), "",
          "holds" if how == "theory" else "heuristic (not the theory constants)", how != "theory",
          f"heuristic back-offs r_1..r_{N} = {_fmt(r_used[1])}..{_fmt(r_used[N])}")
    empty = next((i for i in range(1, N + 1) if r_th[i] >= half), None)
    c.add("sets", "(3.12) with the theory constants", f"r_1 = 2ε = {_fmt(r_th[1])}",
          f"smallest half-width of X {_fmt(half)}",
          "holds" if empty is None else f"fails (X_{empty} is empty: r_{empty} = {_fmt(r_th[empty])} ≥ {_fmt(half)})",
          short="" if empty is None else f"(3.12) with the theory constants (ε = {_fmt(eps_th)}, "
          f"L_s = {_fmt(ls_th)}) empties X_{empty}")
    # (3.8)/(3.9) with the sets used
    rN = r_used[N] if cfg.terminal_set == "tightened" else 0.0
    c.add("assumptions", "(3.8) 0 ∈ int X_f", f"X_f = X ⊖ B({_fmt(rN)})", "",
          "holds" if rN < half else "fails (X_f empty)")
    ball = eps * (L_s + 1.0) ** (N - 1)
    need = rN - ball
    c.add("assumptions", "(3.9) X_f ⊕ B(ε(L_s+1)^{N−1}) ⊂ X_U ⊂ X_{N−1} (h saturated ⇒ h(x) ∈ U)",
          f"r_N − ε(L_s+1)^{{N−1}} = {_fmt(need)}", f"r_{{N−1}} = {_fmt(r_used[N - 1])}",
          "holds" if need >= r_used[N - 1] - 1e-12 else f"fails (by {_fmt(r_used[N - 1] - need)})")
    c.add("assumptions", "(3.10) the LAM step under h keeps X_f ⊕ B(…) in X_f", "", "",
          "not checked (set invariance of the LAM under h is not sampled)")
    # (3.16): V_f(x + f Δt) − V_f(x) ≤ −L(x, h(x)) Δt, on samples of X and on each axis
    K = terminal_gain(cfg, plant)
    pts = [_grid(plant.X.lower, plant.X.upper, 5, cap=3000)]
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
    where = "; ".join(f"{tag} by {_fmt(float(ex[sel].max()))} at x = "
                      f"({', '.join(_fmt(v) for v in P[sel][int(np.argmax(ex[sel]))])})"
                      for tag, sel in (("worst", np.ones_like(bad)), ("on an axis", on_axis))
                      if sel.any() and ex[sel].max() > 1e-9)
    c.add("assumptions", "(3.16) V_f(x + D f/‖f‖) − V_f(x) ≤ −L(x, h(x)) D/‖f‖",
          f"max lhs − rhs {_fmt(float(ex.max()))}",
          f"sampled {len(P)} points of X (grid and axes), {int(bad.sum())} fail",
          "holds" if not bad.any() else f"fails ({where})",
          short=f"(3.16) fails ({where.split('; ')[-1]})")
    c.add("assumptions", "(3.15), (3.17), (3.18) class-K bounds, Lipschitz L_c, L_Vf, ρ condition", "", "",
          "not checked (the class-K functions are not constructed)")
    return c


# --------------------------------------------------------------------------- baselines


def _nmpc(scn, plant) -> Check:
    c = Check("nmpc", "nominal MPC (Δ̂ ≡ 0): no robustness theorem")
    c.add("assumptions", "robustness under Δ, ω", "", "",
          "none claimed (the model ignores Δ and ω; constraint satisfaction and recursive "
          "feasibility hold for the nominal model only)", True,
          "nominal MPC, no guarantee under Δ or ω")
    return c


def _tube(scn, plant) -> Check:
    from rampc_cli.controllers.uncertainty import Bounds

    cfg = scn.controller
    c = Check("tube", "tube MPC (Mayne, Seron, Raković 2005): x(t_k) ∈ z_k ⊕ Z at the sampling instants")
    u = cfg.uncertainty
    dc, pc = u.constants(), u.plant_constants(plant)
    b = Bounds.compute(dc, pc, math.nan, math.nan)
    _plant_lipschitz_items(c, plant, pc, u.l_x, u.l_u)
    _omega_items(c, scn, plant, dc, b, derivatives=False)
    c.add("assumptions", "scope of the guarantee", "", "",
          "holds at sampling instants, for w in the one-period set W̄ ⊇ W (from Ω); not between "
          "samples, not for measurement noise")
    if cfg.constraints == "soft":
        c.add("assumptions", "tightened constraints hard", f"soft, ρ = {cfg.soft_penalty:g}", "",
              "softened: guaranteed only while the slack stays 0", True, "tightened constraints softened")
    if scn.noise.type != "none":
        c.add("assumptions", "measurement noise ω", scn.noise.type, "",
              "not covered (the tube bounds Δ only)", True, "measurement noise ω not covered")
    return c


def _multistage(scn, plant) -> Check:
    cfg = scn.controller
    c = Check("multistage", "multi-stage MPC, robust horizon 1: robust for the branch disturbances only")
    c.add("assumptions", "scope of the guarantee",
          "vertices of [−θ, θ]ⁿ and 0" if cfg.branches == "vertices" else f"{len(cfg.branches)} given branches",
          "", "robust only for constant disturbances equal to a branch; other Δ ∈ Ω are not covered", True,
          "robust for the branch disturbances only")
    if cfg.constraints == "soft":
        c.add("assumptions", "branch constraints hard", f"soft, ρ = {cfg.soft_penalty:g}", "",
              "softened: guaranteed only while the slack stays 0", True, "branch constraints softened")
    if not cfg.uses_qp(plant.is_linear):
        c.add("assumptions", "tree problem solved exactly", f"RK4 × {cfg.substeps} per δ, IPOPT",
              "solvers/multistage_nlp.py",
              "fails (the prediction is RK4 and IPOPT returns a local optimum of a non-convex NLP)",
              True, "nonlinear prediction by RK4 and a local NLP optimum (IPOPT)")
    return c
