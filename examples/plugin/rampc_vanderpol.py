"""An example rampc plugin: plant ``vanderpol`` (a forced Van der Pol oscillator), cost
``bryson`` (a quadratic cost by Bryson's rule) and disturbance ``pulse`` (a smooth gust).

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
reads ``rampc_plugins`` below). A scenario then says ``plant: {type: vanderpol, x0: […]}``,
``cost: {type: bryson, x_scale: […], u_scale: […]}`` in any controller (it is a
``QuadraticCostConfig``: every controller's ``cost:`` takes it) and ``pulse`` wherever a
disturbance goes, ``affine_state``'s ``plus:`` included.
"""

from __future__ import annotations

from typing import ClassVar, Literal

import casadi as ca
import numpy as np
from pydantic import Field, PositiveFloat

from rampc_cli.backends.disturbances import DeltaBounds, vector_norm
from rampc_cli.config.base import Strict, Vector
from rampc_cli.config.capabilities import Capability
from rampc_cli.controllers.costs import QuadraticCostConfig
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


class BrysonCostConfig(QuadraticCostConfig):
    """Quadratic cost by Bryson's rule: Q = diag(1/x_scale²), R = diag(1/u_scale²) (example plugin)."""

    type: Literal["bryson"] = "bryson"
    x_scale: Vector = Field(description="acceptable |x_i| (one per state): Q_ii = 1/x_scale_i²")
    u_scale: Vector = Field(description="acceptable |u_j| (one per input): R_jj = 1/u_scale_j²")
    Q: None = Field(default=None, description="derived from x_scale (do not give it)")
    R: None = Field(default=None, description="derived from u_scale (do not give it)")

    def matrices(self, n: int, m: int):
        return (np.diag(1.0 / np.asarray(self.x_scale, float) ** 2),
                np.diag(1.0 / np.asarray(self.u_scale, float) ** 2))

    def size_problems(self, n: int, m: int) -> list[str]:
        problems = [f"[{k}] must have {d} entries (got {len(v)})"
                    for k, v, d in (("x_scale", self.x_scale, n), ("u_scale", self.u_scale, m)) if len(v) != d]
        problems += [f"[{k}] every entry must be > 0" for k in ("x_scale", "u_scale")
                     if min(getattr(self, k)) <= 0]
        return problems + super().size_problems(n, m)


class PulseConfig(Strict):
    """A smooth gust Δ(t) = amplitude·exp(−((t − at)/width)²) (example plugin)."""

    type: Literal["pulse"] = "pulse"
    amplitude: Vector = Field(description="peak, one entry per entry of Δ")
    at: float = Field(default=1.0, description="time of the peak in s")
    width: PositiveFloat = Field(default=0.2, description="width in s")

    def build(self, n: int):
        a, t0, w = np.asarray(self.amplitude, float), self.at, self.width
        return lambda t, x: a * np.exp(-(((t - t0) / w) ** 2))

    def size_problems(self, n: int, m: int) -> list[str]:
        return [f"[amplitude] must have {n} entries (got {len(self.amplitude)})"] if len(self.amplitude) != n else []

    def delta_bounds(self, lower, upper, norm: str = "2") -> DeltaBounds:
        """Exact: ‖Δ‖ peaks at t = at (‖a‖); |d/dt e^{−s²}| ≤ √2 e^{−1/2}/w; no x dependence."""
        top = vector_norm(self.amplitude, norm)
        rate = top * np.sqrt(2.0) * np.exp(-0.5) / self.width
        return DeltaBounds(top, top, 0.0, rate, (0.0, rate), (0.0, 0.0))


# what `rampc --plugin THIS_FILE` registers (the entry points of pyproject.toml say the same)
rampc_plugins = {"plants": [VanderpolConfig], "costs": [BrysonCostConfig], "disturbances": [PulseConfig]}
