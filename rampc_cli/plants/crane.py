"""Plant ``crane``: the overhead (gantry) crane of Chapter 3 (docs/algorithms.md §5).

Source: Yang (2021), §3.5, the LAMPC simulation (Figs 3.3–3.5), crane model of its ref. [54].

=====  ==================================  =======  ==============================
name   meaning                             unit     bound (X / U), default
=====  ==================================  =======  ==============================
p      trolley position                    m        |p| ≤ 2
v      trolley velocity                    m/s      |v| ≤ 1
phi    load swing angle (0 = hanging)      rad      |φ| ≤ 0.6
omega  swing rate                          rad/s    |ω| ≤ 2
u      trolley acceleration (command)      m/s²     |u| ≤ 0.5  (dissertation)
=====  ==================================  =======  ==============================

Dynamics (§3.5), ``g = 9.81 m/s²``, ``b = 0.2`` (damping, 1/s)::

    ṗ = v,   v̇ = u,   φ̇ = ω,   ω̇ = −g sin φ − u cos φ − b ω

(the rope length is normalised into ``g``: the small-swing period is ``2π/√g ≈ 2.0 s``).

**State box X.** The dissertation prints only ``|u| ≤ 0.5``. The defaults above are a
choice: a rail of ±2 m, a trolley speed limit of 1 m/s, a swing limit of 0.6 rad (≈ 34°,
still near the small-angle regime), and ``|ω| ≤ 2 rad/s``, which every free swing inside
the angle limit respects (peak rate ``2√g sin(0.3) ≈ 1.85 rad/s`` at amplitude 0.6).

**Lipschitz constant** ``L_f`` (``plant.constants.L_f``, exact, analytic): on the convex
box ``X`` the smallest constant with ``‖f(x,u) − f(y,u)‖₂ ≤ L_f ‖x − y‖₂`` for all ``u ∈ U``
is ``sup_{X×U} ‖∂f/∂x‖₂`` (mean-value theorem). The Jacobian has a 1 at ``(ṗ, v)``, zeros
in the ``v̇`` row and the block ``[[0, 1], [a, −b]]`` on ``(φ, ω)`` with
``a = −g cos φ + u sin φ``; the two parts act on disjoint rows and columns, so
``‖∂f/∂x‖₂ = max(1, σ_max([[0, 1], [a, −b]]))``, increasing in ``|a|``. Over the box,
``max |a| = √(g² + u_max²)`` when ``φ_max ≥ atan(u_max/g)`` (else
``g cos φ_max + u_max sin φ_max``). With the defaults ``L_f = 9.8247``. It depends on
``X`` only through ``φ_max`` (tests check it against a CasADi Jacobian on a grid).

Also in ``constants``: ``f_max = max_{X×U} ‖f‖₂`` (exact: ``‖f‖² = v² + u² + ω² + ω̇²`` is
maximised at a vertex in ``v, u, ω`` and, since ``g sin φ + u cos φ`` is monotone in ``φ``
for ``|φ| ≤ atan(g/u_max) ≈ 1.52``, at ``|φ| = φ_max``: the maximum over the vertices), ``g``, ``b`` (``constants.parameters``).
"""

from __future__ import annotations

import itertools
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from rampc_cli.config.base import Vector
from rampc_cli.config.capabilities import Capability as C
from rampc_cli.config.lazy import lazy
from rampc_cli.plants.base import Box, Plant, SymmetricBoxPlantConfig, TheoryConstants

ca = lazy("casadi")

G = 9.81
B_DAMP = 0.2


def crane_lipschitz(phi_max: float, u_max: float, g: float = G, b: float = B_DAMP) -> float:
    """``sup_{|φ|≤φ_max, |u|≤u_max} ‖∂f/∂x‖₂`` for the crane (exact, see the module doc)."""
    phi_star = np.arctan2(u_max, g)
    if phi_max >= phi_star:
        a = np.hypot(g, u_max)
    else:
        a = g * np.cos(phi_max) + u_max * np.sin(phi_max)
    return float(max(1.0, np.linalg.norm(np.array([[0.0, 1.0], [a, -b]]), 2)))


def crane_f_max(x_max, u_max: float, g: float = G, b: float = B_DAMP) -> float:
    """``max_{X×U} ‖f‖₂`` over the box vertices (exact for ``φ_max ≤ atan(g/u_max)``)."""
    _, vm, phm, wm = (float(v) for v in x_max)
    best = 0.0
    for v, ph, w, u in itertools.product((-vm, vm), (-phm, phm), (-wm, wm), (-u_max, u_max)):
        wd = -g * np.sin(ph) - u * np.cos(ph) - b * w
        best = max(best, float(np.sqrt(v * v + u * u + w * w + wd * wd)))
    return best


class CraneConfig(SymmetricBoxPlantConfig):
    """Overhead crane, n=4 (p, v, φ, ω), m=1, |u| ≤ 0.5 (Yang 2021, §3.5)."""

    type: Literal["crane"] = "crane"
    x0: Vector = Field(description="initial state [p m, v m/s, φ rad, ω rad/s]; the dissertation prints none")
    x_max: Vector = Field(default=[2.0, 1.0, 0.6, 2.0],
                          description="state box |x_i| ≤ x_max_i [m, m/s, rad, rad/s]; a choice (the dissertation prints none)")
    u_max: Vector = Field(default=[0.5], description="input box |u| ≤ u_max [m/s²] (docs/algorithms.md §5: 0.5)")

    n_states: ClassVar[int] = 4
    n_inputs: ClassVar[int] = 1
    linear: ClassVar[bool] = False
    provides: ClassVar[frozenset[C]] = frozenset({C.L_F})
    comparison_costs: ClassVar[tuple[str, ...]] = ("flow_norm",)  # the Ch. 3 yardstick

    def build(self) -> Plant:
        xm = np.asarray(self.x_max, float)
        um = np.asarray(self.u_max, float)
        x = ca.SX.sym("x", 4)
        u = ca.SX.sym("u", 1)
        phi, omega = x[2], x[3]
        xdot = ca.vertcat(x[1], u[0], omega, -G * ca.sin(phi) - u[0] * ca.cos(phi) - B_DAMP * omega)
        f = ca.Function("f", [x, u], [xdot], ["x", "u"], ["xdot"])
        return Plant(
            "crane", ["p", "v", "phi", "omega"], ["u"], ["m", "m/s", "rad", "rad/s"], ["m/s^2"],
            Box(-xm, xm), Box(-um, um), f,
            constants=TheoryConstants(L_f=crane_lipschitz(float(xm[2]), float(um[0])),
                                      f_max=crane_f_max(xm, float(um[0])),
                                      parameters={"g": G, "b": B_DAMP}, exact=("L_f", "f_max")),
        )
