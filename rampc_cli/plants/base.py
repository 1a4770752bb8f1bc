"""The plant interface shared by controllers, estimators and the simulator.

Conventions (python-control style): argument order ``(t, x, u)``; shapes ``(n,)`` per
sample, trajectories with time on the first axis ``(k, n)`` in numpy arrays; SI units
unless the plant says otherwise. ``f`` is the *nominal* vector field ``ẋ = f(x, u)``
(the uncertainty ``Δ(t, x)`` lives in the disturbance models, never in the plant).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rampc_cli.lazy import lazy

ca = lazy("casadi")


@dataclass
class Box:
    """An axis-aligned box ``{z : lower ≤ z ≤ upper}`` (bounds may be ±inf)."""

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self):
        self.lower = np.asarray(self.lower, dtype=float).reshape(-1)
        self.upper = np.asarray(self.upper, dtype=float).reshape(-1)

    @property
    def dim(self) -> int:
        return self.lower.size

    def contains(self, z, tol: float = 0.0) -> bool:
        z = np.asarray(z, dtype=float)
        return bool(np.all(z >= self.lower - tol) and np.all(z <= self.upper + tol))

    def violation(self, z) -> np.ndarray:
        """Largest amount by which each sample of ``z`` (k, dim) leaves the box (0 inside)."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        return np.maximum(np.maximum(z - self.upper, self.lower - z), 0.0).max(axis=1)

    def clip(self, z) -> np.ndarray:
        return np.clip(z, self.lower, self.upper)

    def max_norm(self) -> float:
        """``max_{z ∈ box} ‖z‖₂`` (attained at a vertex)."""
        return float(np.linalg.norm(np.maximum(np.abs(self.lower), np.abs(self.upper))))


def saturate(U: Box, u, t: float) -> tuple[np.ndarray, list[tuple[str, str]]]:
    """An actuator cannot exceed its limit: clip ``u`` to ``U`` and say so as an event."""
    u = np.asarray(u, float)
    if U.contains(u, tol=1e-9):
        return u, []
    return U.clip(u), [("warning", f"t={t:.3f}s: input {u.tolist()} saturated to U")]


@dataclass
class Plant:
    """A continuous-time plant ``ẋ = f(x, u)`` with its constraint boxes.

    ``A``, ``B`` are set when ``f(x, u) = A x + B u`` exactly; controllers then use exact
    (matrix-exponential) discretisation and the QP path.
    """

    name: str
    state_names: list[str]
    input_names: list[str]
    state_units: list[str]
    input_units: list[str]
    X: Box
    U: Box
    f: ca.Function  # (x, u) -> ẋ, nominal
    A: np.ndarray | None = None
    B: np.ndarray | None = None
    constants: dict[str, float] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.state_names)

    @property
    def m(self) -> int:
        return len(self.input_names)

    @property
    def is_linear(self) -> bool:
        return self.A is not None and self.B is not None

    def f_numpy(self, x, u) -> np.ndarray:
        return np.asarray(self.f(x, u), dtype=float).reshape(-1)


def linear_plant(name, A, B, X: Box, U: Box, state_names, input_names, state_units, input_units,
                 constants=None) -> Plant:
    """Build a :class:`Plant` for ``ẋ = A x + B u``."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    x = ca.SX.sym("x", A.shape[0])
    u = ca.SX.sym("u", B.shape[1])
    f = ca.Function("f", [x, u], [ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u)],
                    ["x", "u"], ["xdot"])
    return Plant(name, list(state_names), list(input_names), list(state_units),
                 list(input_units), X, U, f, A, B, dict(constants or {}))


@dataclass
class ControlAffinePlant(Plant):
    """A plant ``ẋ = f(x) + B u`` with constant ``B`` (Chapter 4's structure).

    ``f`` (inherited) stays the full field ``(x, u) -> f(x) + B u``; ``drift`` is
    ``x -> f(x)`` and ``input_matrix`` is ``B``. ``A``/``B`` stay ``None`` (not linear).
    """

    drift: ca.Function | None = None
    input_matrix: np.ndarray | None = None
    drift_fast: Callable[[np.ndarray], np.ndarray] | None = None  # numpy twin of ``drift``

    def drift_numpy(self, x) -> np.ndarray:
        """``f(x)`` as a numpy array: the numpy twin when given (a CasADi call from Python
        costs ~20 µs, more than the explicit law), else ``drift``."""
        if self.drift_fast is not None:
            return self.drift_fast(np.asarray(x, dtype=float))
        return np.asarray(self.drift(x), dtype=float).reshape(-1)


def control_affine_plant(name, drift_expr, x, Bu, X: Box, U: Box, state_names, input_names,
                         state_units, input_units, constants=None,
                         drift_fast=None) -> ControlAffinePlant:
    """Build a :class:`ControlAffinePlant` from a CasADi drift expression in symbol ``x``."""
    Bu = np.asarray(Bu, dtype=float)
    u = ca.SX.sym("u", Bu.shape[1])
    drift = ca.Function("drift", [x], [drift_expr], ["x"], ["f"])
    f = ca.Function("f", [x, u], [drift_expr + ca.mtimes(ca.DM(Bu), u)], ["x", "u"], ["xdot"])
    return ControlAffinePlant(name, list(state_names), list(input_names), list(state_units),
                              list(input_units), X, U, f, None, None, dict(constants or {}),
                              drift=drift, input_matrix=Bu, drift_fast=drift_fast)
