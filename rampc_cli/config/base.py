"""Shared pydantic building blocks for scenario configs.

Every config is strict (``extra="forbid"``) so a typo is an error, not a silently ignored
key, and every number in it is finite (``allow_inf_nan=False``: ``.inf``/``.nan``/``1e400``
are refused where they are read, not met as an OverflowError or a run that never ends). Cross-field checks raise ``ValueError("[field.path] message")``: the bracketed path,
relative to the model that raises, lets the YAML loader point at the right line
(see :mod:`rampc_cli.config`).
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, FiniteFloat, model_validator

Vector = Annotated[list[FiniteFloat], Field(min_length=1)]
Matrix = Annotated[list[Annotated[list[FiniteFloat], Field(min_length=1)]], Field(min_length=1)]
VectorOrMatrix = Union[Vector, Matrix]


class Strict(BaseModel):
    """The base of every scenario config: unknown keys are errors, and every config has the
    same checks against the plant: ``size_problems(n, m)`` (its sizes against the plant's
    ``n`` states and ``m`` inputs) and ``plant_problems(plant_config)`` (what the plant must
    be able to do, e.g. ``linear``). Each returns ``"[path] message"`` strings with ``path``
    relative to the config; the default is the problems of the configs it holds (a cost, a
    box, a nested disturbance), under their field names. A config with checks of its own
    overrides the method and adds ``super()``'s."""

    model_config = ConfigDict(extra="forbid", validate_assignment=False, allow_inf_nan=False)

    def size_problems(self, n: int, m: int) -> list[str]:
        return self._held_problems("size_problems", n, m)

    def plant_problems(self, plant) -> list[str]:
        return self._held_problems("plant_problems", plant)

    def _held_problems(self, method: str, *args) -> list[str]:
        problems: list[str] = []
        for name in type(self).model_fields:
            problems += problems_of(getattr(self, name), name, method, *args)
        return problems


def problems_of(value, path: str, method: str, *args) -> list[str]:
    """``value.<method>(*args)`` under ``path`` when ``value`` is a config, for each entry
    (``path.i``) when it is a list of them; nothing otherwise."""
    if isinstance(value, Strict):
        return under(path, getattr(value, method)(*args))
    if isinstance(value, list):
        return [p for i, v in enumerate(value) for p in problems_of(v, f"{path}.{i}", method, *args)]
    return []


def under(prefix: str, problems: list[str]) -> list[str]:
    """``"[a.b] msg"`` → ``"[prefix.a.b] msg"``: problems of a nested config, seen from its parent."""
    out = []
    for p in problems:
        path, sep, rest = p.partition("] ")
        if p.startswith("[") and sep:
            out.append(f"[{prefix}.{path[1:]}] {rest}" if path[1:] else f"[{prefix}] {rest}")
        else:
            out.append(f"[{prefix}] {p}")
    return out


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
        return f"needs {n} diagonal entries or a {n}×{n} matrix (got {len(value)})"
    return None


def check_len(problems: list[str], path: str, value, n: int, what: str) -> None:
    if value is not None and len(value) != n:
        problems.append(f"[{path}] must have {n} entries, one per {what} (got {len(value)})")


class BoxSpec(Strict):
    """An axis-aligned box ``lower ≤ z ≤ upper`` (unit of the signal it bounds)."""

    type: Literal["box"] = "box"
    lower: Vector
    upper: Vector

    def size_problems(self, n: int, m: int) -> list[str]:
        """A box in state space: ``n`` entries on each side."""
        problems: list[str] = []
        check_len(problems, "lower", self.lower, n, "state")
        check_len(problems, "upper", self.upper, n, "state")
        return problems


MAX_HORIZON_STEPS = 1000  # N beyond this takes minutes and gigabytes to build (N = 10⁴: > 60 s, 1.5 GB)


# The size of one optimisation problem, estimated as variables × constraints (the entries of
# its constraint matrix): building and solving grow faster than this (aircraft NMPC, N = 100:
# 305 × 302 ≈ 9·10⁴, 36 s to build; N = 200: 3.6·10⁵, 260 s; N = 1000: 9·10⁶, no result in
# 420 s). The limit keeps every pair the capability table runs (twolink multistage: 1.8·10⁵).
MAX_PROBLEM_SIZE = 1_000_000


def problem_size_problems(path: str, variables: int, constraints: int, fix: str) -> list[str]:
    """``["[path] …"]`` when ``variables × constraints`` is beyond ``MAX_PROBLEM_SIZE``."""
    size = variables * constraints
    if size <= MAX_PROBLEM_SIZE:
        return []
    return [f"[{path}] the optimisation problem has about {variables} variables × {constraints} "
            f"constraints = {size:.3g}, more than the limit {MAX_PROBLEM_SIZE:.0e} (it would take "
            f"minutes to hours to build); {fix}"]


class HorizonPeriod(Strict):
    """A horizon that is a whole number ``N`` of periods (subclasses declare the fields
    ``horizon`` and ``period``; ``symbols`` names them in messages, e.g. ("δ", "T")),
    with ``N ≤ MAX_HORIZON_STEPS``."""

    symbols: ClassVar[tuple[str, str]] = ("δ", "T")
    period_key: ClassVar[str] = "period"  # the field holding the period (EAMPC: "T")

    @model_validator(mode="after")
    def _horizon_is_multiple_of_period(self):
        p, h = self.symbols
        k, period = self.period_key, getattr(self, self.period_key)
        if period > self.horizon:
            raise ValueError(f"[{k}] {p} must be ≤ the horizon {h} (got {p}={period} > {h}={self.horizon})")
        N = self.horizon / period
        if not N <= MAX_HORIZON_STEPS + 0.5:  # first: N may be inf (period 5e-324), round() would raise
            raise ValueError(f"[horizon] N = {h}/{p} = {N:.0f} steps is more than {MAX_HORIZON_STEPS}; "
                             f"use a longer period {p} or a shorter horizon {h}")
        if abs(N - round(N)) > 1e-9 * max(1.0, N):
            raise ValueError(f"[horizon] {h} must be a whole number of periods {p} ({h}/{p} = {N:g})")
        return self

    @property
    def N(self) -> int:
        return int(round(self.horizon / getattr(self, self.period_key)))
