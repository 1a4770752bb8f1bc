"""Multi-stage MPC, robust horizon 1: robust for the branch disturbances only; the check
states its scope; the ``omega`` monitor checks Ω."""

from __future__ import annotations

import math

from rampc_cli.controllers.uncertainty import Bounds
from rampc_cli.guarantees.check import Check, Theory
from rampc_cli.guarantees.monitors import Omega


def check(scn, plant) -> Check:
    cfg = scn.controller
    c = Check("multistage", "multi-stage MPC, robust horizon 1: robust for the branch disturbances only")
    c.add("assumptions", "scope of the guarantee",
          "vertices of [−θ, θ]ⁿ and 0" if cfg.branches == "vertices" else f"{len(cfg.branches)} given branches",
          "", "robust only for constant disturbances equal to a branch; other Δ ∈ Ω are not covered", True,
          "robust for the branch disturbances only", how="analytic")
    if cfg.constraints == "soft":
        c.add("assumptions", "branch constraints hard", f"soft, ρ = {cfg.soft_penalty:g}", "",
              "softened: guaranteed only while the slack stays 0", True, "branch constraints softened",
              how="analytic")
    if not cfg.uses_qp(plant.is_linear):
        c.add("assumptions", "tree problem solved exactly", f"RK4 × {cfg.substeps} per δ, IPOPT",
              "solvers/multistage_nlp.py",
              "fails (the prediction is RK4 and IPOPT returns a local optimum of a non-convex NLP)",
              True, "nonlinear prediction by RK4 and a local NLP optimum (IPOPT)", how="analytic")
    return c


def monitors(scn, plant, controller) -> list:
    u = scn.controller.uncertainty
    return [Omega(Bounds.compute(u.constants(), u.plant_constants(plant), math.nan, math.nan).theta)]


MULTISTAGE = Theory(check=check, monitors=monitors)
