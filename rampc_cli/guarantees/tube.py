"""Tube MPC (Mayne, Seron, Raković 2005): ``x(t_k) ∈ z_k ⊕ Z`` at the sampling instants, for
disturbances in Ω = B(θ); the check states its scope; the ``omega`` monitor checks Ω."""

from __future__ import annotations

import math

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


def monitors(scn, plant, controller) -> list:
    u = scn.controller.uncertainty
    return [Omega(Bounds.compute(u.constants(), u.plant_constants(plant), math.nan, math.nan).theta)]


TUBE = Theory(check=check, monitors=monitors)
