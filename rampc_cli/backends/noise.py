"""Measurement-noise models: the controller sees ``y = x + ω`` (docs/algorithms.md §1).

Catalogue (``type:``):

- ``none``: ``ω ≡ 0``.
- ``uniform_ball``: ``ω`` uniform in the Euclidean ball ``B(radius)`` (so ``‖ω‖ ≤ σ``
  as Chapter 3 assumes).
- ``gaussian``: ``ω ~ N(0, diag(std²))``, optionally clipped to ``‖ω‖ ≤ clip``.

Each model draws from its own ``numpy.random.Generator`` spawned from the scenario seed,
so the same seed gives the same noise sequence whatever else changes.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field

from rampc_cli.config.base import Strict, Vector, check_len


class NoNoiseConfig(Strict):
    """No measurement noise: y = x."""

    type: Literal["none"] = "none"

    def build(self, n: int, rng: np.random.Generator):
        return lambda: np.zeros(n)


class UniformBallConfig(Strict):
    """ω uniform in the ball ‖ω‖₂ ≤ radius (Ch. 3: σ = 0.05)."""

    type: Literal["uniform_ball"] = "uniform_ball"
    radius: float = Field(gt=0, description="ball radius σ, in state units")

    def build(self, n: int, rng: np.random.Generator):
        r = self.radius

        def draw():
            d = rng.standard_normal(n)
            d /= np.linalg.norm(d)
            return r * rng.random() ** (1.0 / n) * d

        return draw


class GaussianConfig(Strict):
    """ω ~ N(0, diag(std²)), optionally clipped to ‖ω‖₂ ≤ clip."""

    type: Literal["gaussian"] = "gaussian"
    std: Union[Annotated[float, Field(gt=0)], Vector] = Field(description="standard deviation (scalar or per state)")
    clip: float | None = Field(default=None, gt=0, description="largest ‖ω‖₂ allowed")

    def size_problems(self, n: int, m: int) -> list[str]:
        problems: list[str] = []
        if isinstance(self.std, list):
            check_len(problems, "std", self.std, n, "state")
        return problems

    def build(self, n: int, rng: np.random.Generator):
        std = np.broadcast_to(np.asarray(self.std, float), (n,)).copy()
        clip = self.clip

        def draw():
            w = std * rng.standard_normal(n)
            if clip is not None:
                norm = np.linalg.norm(w)
                if norm > clip:
                    w *= clip / norm
            return w

        return draw
