"""Shared pydantic building blocks for scenario configs.

Every config is strict (``extra="forbid"``) so a typo is an error, not a silently ignored
key. Cross-field checks raise ``ValueError("[field.path] message")``: the bracketed path,
relative to the model that raises, lets the YAML loader point at the right line
(see :mod:`rampc_cli.yamlio`).
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, FiniteFloat, model_validator

Vector = Annotated[list[FiniteFloat], Field(min_length=1)]
Matrix = Annotated[list[Annotated[list[FiniteFloat], Field(min_length=1)]], Field(min_length=1)]
VectorOrMatrix = Union[Vector, Matrix]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=False)


def as_matrix(value, n: int) -> np.ndarray:
    """A weight given as a diagonal (list of n numbers) or a full n×n matrix."""
    arr = np.asarray(value, dtype=float)
    return np.diag(arr) if arr.ndim == 1 else arr


def weight_shape_problem(value, n: int) -> str | None:
    """Why ``value`` is not a valid n-dimensional weight (diagonal or n×n), or None."""
    if value is None or isinstance(value, str):
        return None
    if value and isinstance(value[0], list):
        shape = (len(value), *{len(r) for r in value})
        if shape != (n, n):
            return f"must be a {n}×{n} matrix or a list of {n} diagonal entries (got shape {shape})"
        return None
    if len(value) != n:
        return f"needs {n} diagonal entries or a a {n}×{n} matrix (got {len(value)})"
    return None


def check_len(problems: list[str], path: str, value, n: int, what: str) -> None:
    if value is not None and len(value) != n:
        problems.append(f"[{path}] must have {n} entries, one per {what} (got {len(value)})")


class BoxSpec(Strict):
    """An axis-aligned box ``lower ≤ z ≤ upper`` (unit of the signal it bounds)."""

    type: Literal["box"] = "box"
    lower: Vector
    upper: Vector


class HorizonPeriod(Strict):
    """A horizon that is a whole number ``N`` of periods (subclasses declare the fields
    ``horizon`` and ``period``; ``symbols`` names them in messages, e.g. ("δ", "T"))."""

    symbols: ClassVar[tuple[str, str]] = ("δ", "T")
    period_key: ClassVar[str] = "period"  # the field holding the period (EAMPC: "T")

    @model_validator(mode="after")
    def _horizon_is_multiple_of_period(self):
        p, h = self.symbols
        k, period = self.period_key, getattr(self, self.period_key)
        if period > self.horizon:
            raise ValueError(f"[{k}] {p} must be ≤ the horizon {h} (got {p}={period} > {h}={self.horizon})")
        N = self.horizon / period
        if abs(N - round(N)) > 1e-9 * max(1.0, N):
            raise ValueError(f"[horizon] {h} must be a whole number of periods {p} ({h}/{p} = {N:g})")
        return self

    @property
    def N(self) -> int:
        return int(round(self.horizon / getattr(self, self.period_key)))
