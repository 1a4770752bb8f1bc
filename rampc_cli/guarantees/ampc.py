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

import math

import numpy as np

from rampc_cli.controllers.uncertainty import Bounds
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
    c.add("constants", "X̄ = max_X ‖x‖, Ū = max_U ‖u‖", f"{fmt(pc.X_bar)}, {fmt(pc.U_bar)}",
          "analytic (box vertices)", "holds")
    given_F = getattr(u, "F_bar", None) is not None
    if plant.is_linear and not given_F:
        c.add("constants", "F̄ = max_{X×U} ‖f‖", fmt(pc.F_bar), "analytic (vertices, linear f)", "holds")
    elif not certified_item(c, "constants", "F̄ = max_{X×U} ‖f‖", "F̄", pc.F_bar,
                            "given by the scenario" if given_F else "the certified bound", scn.plant, plant,
                            "f_max", "2"):
        c.add("constants", "F̄ = max_{X×U} ‖f‖", fmt(pc.F_bar), "sampled (a lower estimate)",
              "not checked (sampled: a lower estimate)", True)
    omega_items(c, scn, plant, dc, b)
    if adaptive:
        c.add("constants", "r (2.11)", fmt(b.r), "from the given constants", "holds")
        c.add("constants", "γ(T_s) = 2rT_s + (1 − e^{−aT_s})θ (2.11)", fmt(b.gamma),
              f"a = {a:g}, T_s = {T_s:g}", "holds")
        c.add("constants", "ξ = l_u Ū + b_Δ, Υ(T_s)", f"{fmt(b.xi)}, {fmt(b.upsilon)}", "", "holds")
        c.add("run time", "Lemma 1: ‖Δ − σ̂‖ ≤ γ(T_s) after the first sample", fmt(b.gamma), "",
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
