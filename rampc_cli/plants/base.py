"""The plant interface shared by controllers, estimators and the simulator.

Conventions (python-control style): argument order ``(t, x, u)``; shapes ``(n,)`` per
sample, trajectories with time on the first axis ``(k, n)`` in numpy arrays; SI units
unless the plant says otherwise. ``f`` is the *nominal* vector field ``ẋ = f(x, u)``
(the uncertainty ``Δ(t, x)`` lives in the disturbance models, never in the plant).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from rampc_cli.config.base import Strict, check_len
from rampc_cli.config.capabilities import Capability
from rampc_cli.config.lazy import lazy
from rampc_cli.interfaces import Box, TheoryConstants

ca = lazy("casadi")

__all__ = ["Box", "ControlAffinePlant", "Plant", "PlantConfigBase", "SymmetricBoxPlantConfig",
           "TheoryConstants", "control_affine_plant", "linear_plant", "saturate"]


def saturate(U: Box, u, t: float) -> tuple[np.ndarray, list[tuple[str, str]]]:
    """An actuator cannot exceed its limit: clip ``u`` to ``U`` and say so as an event."""
    u = np.asarray(u, float)
    if U.contains(u, tol=1e-9):
        return u, []
    return U.clip(u), [("warning", f"t={t:.3f}s: input {u.tolist()} saturated to U")]


@dataclass
class Plant:
    """A continuous-time plant ``ẋ = f(x, u)`` with its constraint boxes (the
    :class:`rampc_cli.interfaces.Plant` contract).

    ``A``, ``B`` are set when ``f(x, u) = A x + B u`` exactly; controllers then use exact
    (matrix-exponential) discretisation and the QP path. ``disturbance_input`` (n×p ``E``)
    is how the scenario's ``Δ ∈ Rᵖ`` enters, ``ẋ = f + E Δ``; what the simulator, the
    runner's truth and the theory call Δ is then ``E Δ``
    (:func:`rampc_cli.backends.disturbances.plant_disturbance`).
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
    constants: TheoryConstants = field(default_factory=TheoryConstants)
    disturbance_input: np.ndarray | None = None  # n×p E in ẋ = f + E Δ (None: the identity)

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
                 list(input_units), X, U, f, A, B, constants or TheoryConstants())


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
                              list(input_units), X, U, f, None, None, constants or TheoryConstants(),
                              drift=drift, input_matrix=Bu, drift_fast=drift_fast)


class PlantConfigBase(Strict):
    """What every plant config is: ``type``, ``x0``, the class facts ``n_states``,
    ``n_inputs``, ``linear`` (``f`` is exactly ``A x + B u``), ``comparison_costs`` (cost
    types every run on the plant is also scored with), ``build() -> Plant`` and the boxes
    ``X``, ``U`` without building ``f`` (``boxes()``). ``size_problems`` checks the sizes
    of the plant's own fields and that ``x0`` lies in its ``X``."""

    n_states: ClassVar[int]
    n_inputs: ClassVar[int]
    linear: ClassVar[bool] = False
    provides: ClassVar[frozenset[Capability]] = frozenset()  # what controllers may rely on
    comparison_costs: ClassVar[tuple[str, ...]] = ()

    def build(self) -> Plant:
        raise NotImplementedError

    @classmethod
    def example(cls) -> PlantConfigBase:
        """A valid config with every default (the conformance tests build it): ``x0 = 0``.
        A plant whose origin is outside ``X``, or with other required fields, overrides it."""
        return cls(x0=[0.0] * cls.n_states)

    def boxes(self) -> tuple[Box, Box]:
        """``(X, U)`` as :meth:`build` makes them (override when building is costly)."""
        plant = self.build()
        return plant.X, plant.U

    def box_size_problems(self, n: int, m: int) -> list[str]:
        """Size problems of the fields the boxes are made of (before the boxes are built)."""
        return []

    def disturbance_size(self) -> int:
        """``p``, the size of the scenario's Δ (``n`` unless Δ enters through an n×p matrix)."""
        return self.n_states

    def size_problems(self, n: int, m: int) -> list[str]:
        problems: list[str] = []
        check_len(problems, "x0", self.x0, n, "state")
        problems += self.box_size_problems(n, m)
        if not problems:
            X, _ = self.boxes()
            if not X.contains(self.x0):
                problems.append(f"[x0] the initial state must lie in X = {{{X.describe()}}} "
                                f"(got {self.x0})")
        return problems


class SymmetricBoxPlantConfig(PlantConfigBase):
    """A plant config whose boxes are ``|x_i| ≤ x_max_i``, ``|u_j| ≤ u_max_j``
    (subclasses declare the fields ``x_max`` and ``u_max``, with their defaults and
    descriptions, where their field order wants them)."""

    def boxes(self) -> tuple[Box, Box]:
        xm, um = np.asarray(self.x_max, float), np.asarray(self.u_max, float)
        return Box(-xm, xm), Box(-um, um)

    def box_size_problems(self, n: int, m: int) -> list[str]:
        problems: list[str] = []
        check_len(problems, "x_max", self.x_max, n, "state")
        check_len(problems, "u_max", self.u_max, m, "input")
        return problems
