"""Plant ``twolink``: two-link planar elbow arm in Hamiltonian form (docs/algorithms.md §5, Yang 2021 §5.2).

State ``x = [θ1, θ2, p1, p2]`` with the generalised momentum ``p = M(θ) θ̇`` (5.11);
input the joint torques ``τ``. In these coordinates the input enters linearly with a
constant matrix (5.16), which is what EAMPC (Chapter 4) needs::

    θ̇ = M⁻¹(θ) p
    ṗ = −½ ∂(pᵀ M⁻¹(θ) p)/∂θ − G(θ) + τ          so  ẋ = f(x) + B u,  B = [0; I₂]

=====  ===================================  ==========  =====================
name   meaning                              unit        bound (X / U), chosen
=====  ===================================  ==========  =====================
th1    shoulder angle θ1 (0 = hanging)      rad         |θ1| ≤ π
th2    elbow angle θ2 (relative to link 1)  rad         |θ2| ≤ π
p1     generalised momentum of joint 1      kg·m²/s     |p1| ≤ 2
p2     generalised momentum of joint 2      kg·m²/s     |p2| ≤ 2
tau1   shoulder torque                      N·m         |τ1| ≤ 10
tau2   elbow torque                         N·m         |τ2| ≤ 5
=====  ===================================  ==========  =====================

Model (Table 5.1 block, with the erratum ``lm2²`` in ``M11``)::

    M11 = m1 lm1² + m2 (L1² + lm2² + 2 L1 lm2 cos θ2) + I1 + I2
    M12 = m2 (lm2² + L1 lm2 cos θ2) + I2,      M22 = m2 lm2² + I2
    G   = g [m1 lm1 sin θ1 + m2 L1 sin θ1 + m2 lm2 sin(θ1+θ2);  m2 lm2 sin(θ1+θ2)]

with m1 = 2.970 kg, m2 = 0.540 kg, L1 = 0.400 m, L2 = 0.355 m (not needed by the
dynamics), lm1 = 0.124 m, lm2 = 0.146 m, I1 = 0.11175 kg·m², I2 = 0.00708 kg·m²,
g = 9.81 m/s². ``G = ∂P/∂θ`` with ``P = −g[(m1 lm1 + m2 L1) cos θ1 + m2 lm2 cos(θ1+θ2)]``,
so ``θ = 0`` is the arm hanging straight down, the stable equilibrium; there is no
friction (the energy ``H = ½pᵀM⁻¹p + P`` is conserved when ``τ = 0``).

Bounds — the dissertation prints none, these are this plant's choices:

- torques ``|τ1| ≤ 10``, ``|τ2| ≤ 5`` N·m: above the largest gravity torques
  (``max |G1| = 6.51``, ``max |G2| = 0.77`` N·m), so the arm can be held in any pose;
- angles ``|θ_i| ≤ π`` (one turn); momenta ``|p_i| ≤ 2`` kg·m²/s, about 1.5× what a free
  fall from ``θ = (1, −2)`` reaches (its potential energy above the bottom is 2.99 J).

Constants (``plant.constants``): ``parameters`` = the parameters above, ``G1_max``, ``G2_max``; and
``l_x = 213.3``: a sampled estimate of the ∞-norm Lipschitz constant of ``f`` on ``X``
(largest induced ∞-norm of ``∂f/∂x`` over 20 000 uniform points of ``X``; a lower bound of
the supremum). Certified (``rampc check``, interval branch and bound): the supremum lies in
[230.39, 241.88] (230.396 at x = (2.985, 0.1548, −2, 2)), so 213.3 is ``wrong``. It is
large because ``M22 = 0.0186`` kg·m² makes ``∂θ̇2/∂p`` ≈ 60; with it the tightening (4.21)
over 40 steps is thousands of radians, so the §5.2 scenario does without.
``plant.drift`` is ``x -> f(x)`` (CasADi; ``plant.drift_numpy`` its fast numpy twin),
``plant.input_matrix`` is ``B``; ``plant.f`` is the full field. ``plant.energy(x)``
returns ``H``.
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from rampc_cli.config.base import Vector
from rampc_cli.config.capabilities import Capability as C
from rampc_cli.config.lazy import lazy
from rampc_cli.plants.base import (
    Box,
    ControlAffinePlant,
    SymmetricBoxPlantConfig,
    TheoryConstants,
    control_affine_plant,
)

ca = lazy("casadi")

PARAMS = {"m1": 2.970, "m2": 0.540, "L1": 0.400, "L2": 0.355, "lm1": 0.124, "lm2": 0.146,
          "I1": 0.11175, "I2": 0.00708, "g": 9.81}


def mass_matrix(th, P=PARAMS):
    """``M(θ)`` (CasADi or numpy ``θ``)."""
    c2 = ca.cos(th[1])
    m2, L1, lm2, I2 = P["m2"], P["L1"], P["lm2"], P["I2"]
    M11 = P["m1"] * P["lm1"] ** 2 + m2 * (L1 ** 2 + lm2 ** 2 + 2 * L1 * lm2 * c2) + P["I1"] + I2
    M12 = m2 * (lm2 ** 2 + L1 * lm2 * c2) + I2
    M22 = m2 * lm2 ** 2 + I2
    return ca.vertcat(ca.horzcat(M11, M12), ca.horzcat(M12, M22))


def gravity(th, P=PARAMS):
    g, m1, m2, L1, lm1, lm2 = P["g"], P["m1"], P["m2"], P["L1"], P["lm1"], P["lm2"]
    s12 = ca.sin(th[0] + th[1])
    return ca.vertcat(g * (m1 * lm1 + m2 * L1) * ca.sin(th[0]) + g * m2 * lm2 * s12,
                      g * m2 * lm2 * s12)


def potential(th, P=PARAMS):
    g, m1, m2, L1, lm1, lm2 = P["g"], P["m1"], P["m2"], P["L1"], P["lm1"], P["lm2"]
    return -g * ((m1 * lm1 + m2 * L1) * ca.cos(th[0]) + m2 * lm2 * ca.cos(th[0] + th[1]))


class TwolinkConfig(SymmetricBoxPlantConfig):
    """Two-link planar arm, Hamiltonian form [θ; p], n=4, m=2 (Yang 2021, §5.2)."""

    type: Literal["twolink"] = "twolink"
    x0: Vector = Field(description="initial state [θ1 rad, θ2 rad, p1 kg·m²/s, p2 kg·m²/s] (§5.2: θ=(1,−2), at rest)")
    x_max: Vector = Field(default=[np.pi, np.pi, 2.0, 2.0],
                          description="state box |x_i| ≤ x_max_i [rad, rad, kg·m²/s, kg·m²/s] (chosen, see the manual page)")
    u_max: Vector = Field(default=[10.0, 5.0], description="torque limits |τ_i| ≤ u_max_i in N·m (chosen)")

    n_states: ClassVar[int] = 4
    n_inputs: ClassVar[int] = 2
    linear: ClassVar[bool] = False
    provides: ClassVar[frozenset[C]] = frozenset({C.CONTROL_AFFINE, C.L_X})

    def build(self) -> ControlAffinePlant:
        xm = np.asarray(self.x_max, float)
        um = np.asarray(self.u_max, float)
        x = ca.SX.sym("x", 4)
        th, p = x[:2], x[2:]
        Minv = ca.inv(mass_matrix(th))
        kinetic = 0.5 * ca.bilin(Minv, p, p)
        fx = ca.vertcat(ca.mtimes(Minv, p), -ca.gradient(kinetic, th) - gravity(th))
        P = PARAMS
        G1 = P["g"] * (P["m1"] * P["lm1"] + P["m2"] * P["L1"] + P["m2"] * P["lm2"])
        G2 = P["g"] * P["m2"] * P["lm2"]
        Bu = np.vstack([np.zeros((2, 2)), np.eye(2)])
        plant = control_affine_plant(
            "twolink", fx, x, Bu, Box(-xm, xm), Box(-um, um), ["th1", "th2", "p1", "p2"],
            ["tau1", "tau2"], ["rad", "rad", "kg·m²/s", "kg·m²/s"], ["N·m", "N·m"],
            constants=TheoryConstants(l_x=213.3, parameters={**PARAMS, "G1_max": G1, "G2_max": G2}),
        )
        plant.drift_fast = drift_numpy
        energy = ca.Function("energy", [x], [kinetic + potential(th)])
        plant.energy = lambda z: float(energy(z))
        return plant


def drift_numpy(x: np.ndarray, P=PARAMS) -> np.ndarray:
    """``f(x)`` in numpy (the twin of ``plant.drift``): with ``θ̇ = M⁻¹p``,
    ``−∂(½pᵀM⁻¹p)/∂θ2 = ½ θ̇ᵀ (∂M/∂θ2) θ̇`` and ``∂M/∂θ1 = 0``."""
    th1, th2, p1, p2 = (float(v) for v in x)
    m2, L1, lm2, I2, g = P["m2"], P["L1"], P["lm2"], P["I2"], P["g"]
    c2, s2 = np.cos(th2), np.sin(th2)
    M11 = P["m1"] * P["lm1"] ** 2 + m2 * (L1 ** 2 + lm2 ** 2 + 2 * L1 * lm2 * c2) + P["I1"] + I2
    M12 = m2 * (lm2 ** 2 + L1 * lm2 * c2) + I2
    M22 = m2 * lm2 ** 2 + I2
    det = M11 * M22 - M12 * M12
    w1 = (M22 * p1 - M12 * p2) / det
    w2 = (M11 * p2 - M12 * p1) / det
    h = -m2 * L1 * lm2 * s2  # ∂M11/∂θ2 = 2h, ∂M12/∂θ2 = h
    s12 = np.sin(th1 + th2)
    G1 = g * (P["m1"] * P["lm1"] + m2 * L1) * np.sin(th1) + g * m2 * lm2 * s12
    G2 = g * m2 * lm2 * s12
    return np.array([w1, w2, -G1, 0.5 * (2 * h * w1 * w1 + 2 * h * w1 * w2) - G2])
