"""Tube MPC (Mayne, Seron, Raković 2005): ``x(t_k) ∈ z_k ⊕ Z`` at the sampling instants, for
disturbances in Ω = B(θ); the check states its scope; the ``omega`` monitor checks Ω."""

from __future__ import annotations

import math

import numpy as np

from rampc_cli.controllers.uncertainty import Bounds
from rampc_cli.guarantees.check import Check, Theory
from rampc_cli.guarantees.common import omega_items, plant_lipschitz_items
from rampc_cli.guarantees.monitors import Omega


def check(scn, plant) -> Check:
    cfg = scn.controller
    c = Check("tube", "tube MPC (Mayne, Seron, Raković 2005): x(t_k) ∈ z_k ⊕ Z at the sampling instants")
    u = cfg.uncertainty
    dc, pc = u.constants(), u.plant_constants(plant)
    b = Bounds.compute(dc, pc, math.nan, math.nan)
    plant_lipschitz_items(c, plant, pc, u.l_x, u.l_u, scn.plant)
    omega_items(c, scn, plant, dc, b, derivatives=False)
    terminal_items(c, cfg, plant)
    c.add("assumptions", "scope of the guarantee", "", "",
          "holds at sampling instants, for w in the one-period set W̄ ⊇ W (from Ω); not between "
          "samples, not for measurement noise", how="analytic")  # the claim's scope, decided by the configuration
    if cfg.constraints == "soft":
        c.add("assumptions", "tightened constraints hard", f"soft, ρ = {cfg.soft_penalty:g}", "",
              "softened: guaranteed only while the slack stays 0", True, "tightened constraints softened", how="analytic")
    if scn.noise.type != "none":
        c.add("assumptions", "measurement noise ω", scn.noise.type, "",
              "not covered (the tube bounds Δ only)", True, "measurement noise ω not covered", how="not checked")
    return c


def terminal_items(c: Check, cfg, plant) -> None:
    """Recursive feasibility (Mayne et al. 2005): the terminal set the QP imposes on ``z_N``
    lies in ``X ⊖ Z`` and is control invariant for ``z⁺ = A_d z + B_d v``, ``v ∈ U ⊖ KZ``:
    LP certificates of :mod:`rampc_cli.solvers.positive_invariance`, computed, never assumed."""
    from rampc_cli.solvers.positive_invariance import TOL, Polytope, invariance_margins

    name = "terminal set control-invariant inside X ⊖ Z"
    try:
        d = cfg.design(plant)
    except ValueError as exc:
        c.add("sets", name, "", "", f"fails ({exc})", short=f"no terminal set ({exc})", how="analytic")
        return
    if d.empty:
        c.add("sets", name, "", "", "fails (the tightened sets are empty)",
              short="terminal set: the tightened sets are empty", how="analytic")
        return
    lo, hi = d.x_lo[-1], d.x_hi[-1]
    if d.terminal is not None:
        P, what = d.terminal, (f"O_∞ of A + BK in (X_f ⊖ Z) ∩ {{Kz ∈ U ⊖ KZ}} ({len(d.terminal.h)} "
                               f"facets, Gilbert–Tan, t* = {d.mpi_steps})")
    elif np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)):
        P, what = Polytope.box(lo, hi), "X_f ⊖ Z (terminal_invariant: none)"
    else:
        c.add("sets", name, "X_f ⊖ Z unbounded", "", "fails (no bounded terminal set: "
              "recursive feasibility not established)", short="no bounded terminal set", how="analytic")
        return
    x_lo, x_hi = d.x_lo[0], d.x_hi[0]
    fin = np.isfinite(x_lo) & np.isfinite(x_hi)
    inside = P.contained_in(Polytope.box(x_lo[fin], x_hi[fin])) if fin.all() else 0.0
    V, margins = invariance_margins(d.Ad, d.Bd, P, d.u_lo, d.u_hi)
    j = int(np.argmin(margins))
    vert = "(" + ", ".join(f"{v:.4g}" for v in V[j]) + ")"
    value = f"min vertex margin {margins[j]:.4g} at {vert}; inside X ⊖ Z by {inside:.4g}"
    src = f"{what}; LP at each of its {len(V)} vertices (v ∈ U ⊖ KZ), LP support for X ⊖ Z"
    if inside < -TOL:
        c.add("sets", name, value, src, f"fails (leaves X ⊖ Z by {-inside:.4g})",
              short="terminal set not inside X ⊖ Z", how="analytic")
    elif margins[j] < -TOL:
        c.add("sets", name, value, src,
              f"fails (no v ∈ U ⊖ KZ keeps the vertex {vert} in the set: best margin {margins[j]:.4g}; "
              "recursive feasibility not established)",
              short=f"terminal set not control invariant (margin {margins[j]:.4g} at {vert})", how="analytic")
    else:
        c.add("sets", name, value, src, "holds", how="analytic")


def monitors(scn, plant, controller) -> list:
    u = scn.controller.uncertainty
    return [Omega(Bounds.compute(u.constants(), u.plant_constants(plant), math.nan, math.nan).theta)]


TUBE = Theory(check=check, monitors=monitors)
