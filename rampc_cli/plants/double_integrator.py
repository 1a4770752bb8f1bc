"""Plant ``double_integrator``: a unit mass on a line, pushed by a bounded acceleration.

Not in the dissertation: the smallest linear plant, the worked example of
``docs/adding-a-component.md`` (one module + one line in :data:`rampc_cli.registry.PLANTS`).

=====  ============================  ======  ==========================
name   meaning                       unit    bound (X / U)
=====  ============================  ======  ==========================
p      position                      m       |p| ≤ position_limit (1)
v      velocity                      m/s     |v| ≤ velocity_limit (1)
a      commanded acceleration        m/s²    |a| ≤ accel_limit (1)
=====  ============================  ======  ==========================

``ẋ = A x + B u`` with ``A = [[0, 1], [0, 0]]``, ``B = [[0], [1]]``. Linear, so the
controllers take the exact (matrix-exponential) discretisation and the QP path, and
``l_x = ‖A‖₂ = 1``, ``l_u = ‖B‖₂ = 1`` (2.3) are exact (``plant.constants``).

The bounds are scalars named for what they limit (no ``x_max``/``u_max``): the run
metrics and the scenario checks read the plant's boxes ``X``, ``U``, not its field names.
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, PositiveFloat

from rampc_cli.config.base import Vector
from rampc_cli.config.capabilities import Capability as C
from rampc_cli.plants.base import Box, Plant, PlantConfigBase, TheoryConstants, linear_plant

A = np.array([[0.0, 1.0], [0.0, 0.0]])
B = np.array([[0.0], [1.0]])


class DoubleIntegratorConfig(PlantConfigBase):
    """Double integrator p̈ = a, n=2 (p, v), m=1 (a), symmetric bounds on p, v and a."""

    type: Literal["double_integrator"] = "double_integrator"
    x0: Vector = Field(description="initial state [p m, v m/s]")
    position_limit: PositiveFloat = Field(default=1.0, description="|p| ≤ position_limit, m")
    velocity_limit: PositiveFloat = Field(default=1.0, description="|v| ≤ velocity_limit, m/s")
    accel_limit: PositiveFloat = Field(default=1.0, description="|a| ≤ accel_limit, m/s²")

    n_states: ClassVar[int] = 2
    n_inputs: ClassVar[int] = 1
    linear: ClassVar[bool] = True
    provides: ClassVar[frozenset[C]] = frozenset({C.LINEAR, C.L_X})

    def boxes(self) -> tuple[Box, Box]:
        xm = np.array([self.position_limit, self.velocity_limit])
        return Box(-xm, xm), Box([-self.accel_limit], [self.accel_limit])

    def build(self) -> Plant:
        X, U = self.boxes()
        return linear_plant("double_integrator", A, B, X, U, ["p", "v"], ["a"], ["m", "m/s"],
                            ["m/s^2"], constants=TheoryConstants(l_x=1.0, l_u=1.0))
