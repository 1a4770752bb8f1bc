"""Disturbance models ``Δ(t, x)`` added to the nominal plant: ``ẋ = f(x, u) + Δ(t, x)``.

Catalogue (``type:``):

- ``none``: ``Δ ≡ 0``.
- ``sinusoid``: ``Δ(t) = a · sin(2π f t + φ) + c`` (docs/algorithms.md §5 (a): ``a=[1,1]``, ``f=0.2 Hz``,
  i.e. ``sin(0.4πt)``).
- ``affine_state``: ``Δ(t, x) = M x + Δ_plus(t, x)`` (docs/algorithms.md §5 (b)).

A scenario may give a list of disturbances; they are summed. The controller never sees
``Δ``: only the simulator evaluates it, and the runner logs it as truth.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field

from rampc_cli.config.base import Matrix, Strict, Vector, check_len


class NoDisturbanceConfig(Strict):
    """No disturbance: Δ ≡ 0."""

    type: Literal["none"] = "none"

    def build(self, n: int):
        return Zero(n)


class SinusoidConfig(Strict):
    """Sinusoid in time: Δ(t) = amplitude·sin(2π·frequency·t + phase) + offset."""

    type: Literal["sinusoid"] = "sinusoid"
    amplitude: Vector = Field(description="amplitude per state, in state-derivative units")
    frequency: float = Field(gt=0, description="frequency in Hz (0.2 Hz = 0.4π rad/s)")
    phase: float = Field(default=0.0, description="phase in rad")
    offset: Vector | None = Field(default=None, description="constant added, per state")

    def build(self, n: int):
        return Sinusoid(self.amplitude, self.frequency, self.phase, self.offset or [0.0] * n)

    def size_problems(self, n: int, m: int) -> list[str]:
        problems: list[str] = []
        check_len(problems, "amplitude", self.amplitude, n, "state")
        check_len(problems, "offset", self.offset, n, "state")
        return problems


class AffineStateConfig(Strict):
    """State-dependent: Δ(t, x) = matrix·x (+ an optional nested disturbance `plus`)."""

    type: Literal["affine_state"] = "affine_state"
    matrix: Matrix = Field(description="n×n matrix M in Δ = M x")
    plus: DisturbanceSpec | None = Field(default=None, description="disturbance added to M x")

    def build(self, n: int):
        return Affine(np.asarray(self.matrix, float), build_disturbance(self.plus, n))

    def size_problems(self, n: int, m: int) -> list[str]:
        shape = (len(self.matrix), *{len(r) for r in self.matrix})
        problems = [f"[matrix] must be {n}×{n} (got shape {shape})"] if shape != (n, n) else []
        return problems + super().size_problems(n, m)  # `plus`


DISTURBANCES = (NoDisturbanceConfig, SinusoidConfig, AffineStateConfig)  # the catalogue
DisturbanceConfig = Annotated[Union[DISTURBANCES], Field(discriminator="type")]
DisturbanceSpec = Union[DisturbanceConfig, list[DisturbanceConfig]]
AffineStateConfig.model_rebuild()


class Zero:
    """Δ ≡ 0."""

    def __init__(self, n: int):
        self._zero = np.zeros(n)

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        return self._zero


class Sinusoid:
    """Δ(t) = a·sin(ωt + φ) + c."""

    def __init__(self, amplitude, frequency, phase, offset):
        self.a = np.asarray(amplitude, float)
        self.w = 2.0 * np.pi * float(frequency)
        self.phase = float(phase)
        self.c = np.asarray(offset, float)

    def __call__(self, t, x):
        return self.a * np.sin(self.w * t + self.phase) + self.c


class Affine:
    """Δ(t, x) = M x + plus(t, x)."""

    def __init__(self, M, plus):
        self.M = M
        self.plus = plus

    def __call__(self, t, x):
        return self.M @ x + self.plus(t, x)


class Sum:
    """The sum of several disturbances (a scenario list)."""

    def __init__(self, parts):
        self.parts = parts

    def __call__(self, t, x):
        return sum(p(t, x) for p in self.parts)


def build_disturbance(spec, n: int):
    """Turn a config (or a list of them, summed) into a callable ``Δ(t, x) -> (n,)``."""
    if spec is None:
        return Zero(n)
    if isinstance(spec, list):
        parts = [s.build(n) for s in spec if not isinstance(s, NoDisturbanceConfig)]
        return parts[0] if len(parts) == 1 else (Sum(parts) if parts else Zero(n))
    return spec.build(n)
