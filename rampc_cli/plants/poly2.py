"""Plant ``poly2``: the nonlinear two-state example of Chapter 4 (docs/algorithms.md §5).

Source: Yang (2021), §4.7, the EAMPC simulation (Table 4.2, Figs 4.4–4.6).

=====  ==============================  ======  ==============
name   meaning                         unit    bound (X / U)
=====  ==============================  ======  ==============
x1     first state                     —       |x1| ≤ 5
x2     second state                    —       |x2| ≤ 5
u1     first input (gain 2 on ẋ1)      —       |u1| ≤ 5
u2     second input (gain 1 on ẋ2)     —       |u2| ≤ 5
=====  ==============================  ======  ==============

The example is dimensionless (the dissertation gives no units); time is in seconds.

Dynamics, control-affine with a constant input matrix (the structure EAMPC needs)::

    ẋ = f(x) + B u,   f(x) = [0.1 x1² − 0.25 x2;  0.5 x1 − 0.1 x2³],   B = diag(2, 1)

``Plant.f(x, u)`` is the full field (simulator, nmpc); the split is exposed as
``plant.drift`` (CasADi ``x -> f(x)``, with ``plant.drift_numpy`` its fast numpy twin) and
``plant.input_matrix`` (``B``).

Constants (``plant.constants``):

- ``l_x = 2.5``, ``f_max = 12.5``: the values the dissertation uses (§4.7) for (4.6)–(4.7)
  with the ∞-norm; they reproduce its tightened sets 5, 4.85, 4.56, 4.12, 3.52.
- ``l_x_inf_true = 8.0``: the actual Lipschitz constant of ``f`` on ``X`` in the ∞-norm
  (max over ``X`` of the induced ∞-norm of ``∂f/∂x = [[0.2x1, −0.25], [0.5, −0.3x2²]]``,
  attained at ``|x2| = 5``). The dissertation's 2.5 is *smaller*, so its Lemma 1 bound is
  not guaranteed on all of ``X``; with 8.0 the tightening (4.21) empties ``X̄_4``.
- ``f_inf_max_true = 15.0``: ``max_X ‖f(x)‖∞`` (at ``|x1| = 5, x2 = ∓5``).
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

B = np.array([[2.0, 0.0], [0.0, 1.0]])


class Poly2Config(SymmetricBoxPlantConfig):
    """Nonlinear 2-state example of Ch. 4: ẋ = f(x) + diag(2,1) u, n=m=2 (Yang 2021, §4.7)."""

    type: Literal["poly2"] = "poly2"
    x0: Vector = Field(description="initial state [x1, x2]; the dissertation prints none")
    x_max: Vector = Field(default=[5.0, 5.0], description="state box |x_i| ≤ x_max_i (docs/algorithms.md §5: ‖x‖∞ ≤ 5)")
    u_max: Vector = Field(default=[5.0, 5.0], description="input box |u_i| ≤ u_max_i (docs/algorithms.md §5: ‖u‖∞ ≤ 5)")

    n_states: ClassVar[int] = 2
    n_inputs: ClassVar[int] = 2
    linear: ClassVar[bool] = False
    provides: ClassVar[frozenset[C]] = frozenset({C.CONTROL_AFFINE, C.L_X})

    def build(self) -> ControlAffinePlant:
        xm = np.asarray(self.x_max, float)
        um = np.asarray(self.u_max, float)
        x = ca.SX.sym("x", 2)
        fx = ca.vertcat(0.1 * x[0] ** 2 - 0.25 * x[1], 0.5 * x[0] - 0.1 * x[1] ** 3)
        l_true = max(0.2 * xm[0] + 0.25, 0.5 + 0.3 * xm[1] ** 2)
        f_true = max(0.1 * xm[0] ** 2 + 0.25 * xm[1], 0.5 * xm[0] + 0.1 * xm[1] ** 3)
        return control_affine_plant(
            "poly2", fx, x, B, Box(-xm, xm), Box(-um, um), ["x1", "x2"], ["u1", "u2"],
            ["", ""], ["", ""],
            constants=TheoryConstants(l_x=2.5, f_max=12.5, l_x_inf_true=float(l_true),
                                      f_inf_max_true=float(f_true)),
            drift_fast=drift_numpy,
        )


def drift_numpy(x: np.ndarray) -> np.ndarray:
    x1, x2 = float(x[0]), float(x[1])
    return np.array([0.1 * x1 * x1 - 0.25 * x2, 0.5 * x1 - 0.1 * x2 * x2 * x2])
