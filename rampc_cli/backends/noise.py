"""Measurement-noise models: the controller sees ``y = x + ω`` (docs/algorithms.md §1).

Catalogue (``type:``):

- ``none``: ``ω ≡ 0``.
- ``uniform_ball``: ``ω`` uniform in the Euclidean ball ``B(radius)`` (so ``‖ω‖ ≤ σ``
  as Chapter 3 assumes).
- ``gaussian``: ``ω ~ N(0, diag(std²))``, optionally clipped to ``‖ω‖ ≤ clip``.
- ``multisine``: deterministic, ``ω_k = Σ_j a_j ⊙ sin(2π ν_j k + φ_j) + c`` at the k-th
  measurement (``ν_j`` in cycles per measurement); ``‖ω_k‖₂ ≤ ‖(Σ_j |a_ji| + |c_i|)_i‖₂``
  (:meth:`MultisineNoiseConfig.radius`). The candidates of ``rampc falsify``.

Each model draws from its own ``numpy.random.Generator`` spawned from the scenario seed,
so the same seed gives the same noise sequence whatever else changes.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field

from rampc_cli.backends.disturbances import multisine_peaks, multisine_problems
from rampc_cli.config.base import Matrix, Strict, Vector, check_len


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


class MultisineNoiseConfig(Strict):
    """Deterministic noise: ω_k = Σ_j amplitudes[j]·sin(2π·frequencies[j]·k + phases[j]) + offset at measurement k."""

    type: Literal["multisine"] = "multisine"
    amplitudes: Matrix = Field(description="J×n: amplitude of term j in state i (state units)")
    frequencies: Vector = Field(description="J frequencies in cycles per measurement")
    phases: Matrix | None = Field(default=None, description="J×n phases in rad (default 0)")
    offset: Vector | None = Field(default=None, description="constant bias, per state")

    def size_problems(self, n: int, m: int) -> list[str]:
        return multisine_problems(self, n, "J")

    def radius(self) -> float:
        """An analytic bound of ``‖ω_k‖₂``: ``|ω_ki| ≤ Σ_j |a_ji| + |c_i|`` (|sin| ≤ 1)."""
        return float(np.linalg.norm(multisine_peaks(self)))

    def build(self, n: int, rng: np.random.Generator):
        a = np.asarray(self.amplitudes, float)
        nu = 2.0 * math.pi * np.asarray(self.frequencies, float)[:, None]
        ph = np.asarray(self.phases, float) if self.phases is not None else np.zeros_like(a)
        c = np.asarray(self.offset if self.offset is not None else np.zeros(n), float)
        count = [0]

        def draw():
            k = count[0]
            count[0] += 1
            return (a * np.sin(nu * k + ph)).sum(axis=0) + c

        return draw
