"""Nominal MPC: no robustness theorem (the model ignores Δ and ω); the check says so."""

from __future__ import annotations

from rampc_cli.guarantees.check import Check, Theory


def check(scn, plant) -> Check:
    c = Check("nmpc", "nominal MPC (Δ̂ ≡ 0): no robustness theorem")
    c.add("assumptions", "robustness under Δ, ω", "", "",
          "none claimed (the model ignores Δ and ω; constraint satisfaction and recursive "
          "feasibility hold for the nominal model only)", True,
          "nominal MPC, no guarantee under Δ or ω", how="analytic")
    return c


NMPC = Theory(check=check)
