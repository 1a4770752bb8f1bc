"""Plant ``aircraft``: linearised short-period dynamics of an aircraft (docs/algorithms.md §5).

Source: Yang (2021), Chapter 2, simulation example (Figs 2.3–2.6).

=====  ===================================  ======  ===========
name   meaning                              unit    bound (X/U)
=====  ===================================  ======  ===========
x1     angle of attack deviation            rad     |x1| ≤ 2
x2     pitch rate deviation                 rad/s   |x2| ≤ 2
u      elevator deflection                  rad     |u| ≤ 2
=====  ===================================  ======  ===========

``ẋ = A x + B u`` with ``A = [[-0.1686, 0.9562], [-0.4002, -0.3393]]``,
``B = [[0], [-1.5313]]``. Linear, so ``l_x = ‖A‖₂`` and ``l_u = ‖B‖₂`` are exact
Lipschitz constants (exposed in ``constants``).
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from rampc_cli.config.base import Vector
from rampc_cli.config.capabilities import Capability as C
from rampc_cli.plants.base import Box, Plant, SymmetricBoxPlantConfig, TheoryConstants, linear_plant

A = np.array([[-0.1686, 0.9562], [-0.4002, -0.3393]])
B = np.array([[0.0], [-1.5313]])


class AircraftConfig(SymmetricBoxPlantConfig):
    """Short-period aircraft, n=2, m=1 (Yang 2021, Ch. 2)."""

    type: Literal["aircraft"] = "aircraft"
    x0: Vector = Field(description="initial state [x1 rad, x2 rad/s]; the dissertation prints none")
    x_max: Vector = Field(default=[2.0, 2.0], description="state box |x_i| ≤ x_max_i (docs/algorithms.md §5)")
    u_max: Vector = Field(default=[2.0], description="input box |u| ≤ u_max (docs/algorithms.md §5)")

    n_states: ClassVar[int] = 2
    n_inputs: ClassVar[int] = 1
    linear: ClassVar[bool] = True
    provides: ClassVar[frozenset[C]] = frozenset({C.LINEAR, C.L_X})

    def build(self) -> Plant:
        xm = np.asarray(self.x_max, float)
        um = np.asarray(self.u_max, float)
        return linear_plant(
            "aircraft", A, B, Box(-xm, xm), Box(-um, um),
            ["x1", "x2"], ["u"], ["rad", "rad/s"], ["rad"],
            constants=TheoryConstants(l_x=float(np.linalg.norm(A, 2)), l_u=float(np.linalg.norm(B, 2))),
        )
