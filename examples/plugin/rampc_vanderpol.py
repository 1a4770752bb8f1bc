"""Plant ``vanderpol``: a forced Van der Pol oscillator, an example rampc plugin.

=====  =====================  ======  =================
name   meaning                unit    bound (X / U)
=====  =====================  ======  =================
x1     position               —       |x1| ≤ x_max (3)
x2     velocity               —       |x2| ≤ x_max (3)
u      force                  —       |u| ≤ u_max (1)
=====  =====================  ======  =================

    ẋ1 = x2,   ẋ2 = μ (1 − x1²) x2 − x1 + u

Control affine with the constant input matrix B = [0, 1]ᵀ, so rampc's eampc runs on it
(given l_x). Loaded by entry point (``pip install -e examples/plugin``: group
``rampc.plants``) or by file (``rampc --plugin examples/plugin/rampc_vanderpol.py …``, which
reads ``rampc_plugins`` below). A scenario then says ``plant: {type: vanderpol, x0: […]}``.
"""

from __future__ import annotations

from typing import ClassVar, Literal

import casadi as ca
import numpy as np
from pydantic import Field, PositiveFloat

from rampc_cli.config.base import Vector
from rampc_cli.config.capabilities import Capability
from rampc_cli.plants.base import Box, PlantConfigBase, control_affine_plant


class VanderpolConfig(PlantConfigBase):
    """Forced Van der Pol oscillator ẍ = μ(1 − x²)ẋ − x + u, n=2, m=1 (example plugin)."""

    type: Literal["vanderpol"] = "vanderpol"
    x0: Vector = Field(description="initial state [x1, x2]")
    mu: PositiveFloat = Field(default=0.5, description="damping parameter μ")
    x_max: PositiveFloat = Field(default=3.0, description="|x_i| ≤ x_max")
    u_max: PositiveFloat = Field(default=1.0, description="|u| ≤ u_max")

    n_states: ClassVar[int] = 2
    n_inputs: ClassVar[int] = 1
    provides: ClassVar[frozenset] = frozenset({Capability.CONTROL_AFFINE})

    def boxes(self) -> tuple[Box, Box]:
        return Box([-self.x_max] * 2, [self.x_max] * 2), Box([-self.u_max], [self.u_max])

    def build(self):
        X, U = self.boxes()
        x = ca.SX.sym("x", 2)
        drift = ca.vertcat(x[1], self.mu * (1 - x[0] ** 2) * x[1] - x[0])
        return control_affine_plant("vanderpol", drift, x, np.array([[0.0], [1.0]]), X, U,
                                    ["x1", "x2"], ["u"], ["", ""], [""])


rampc_plugins = {"plants": [VanderpolConfig]}  # what `rampc --plugin THIS_FILE` registers
