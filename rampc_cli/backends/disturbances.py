"""Disturbance models ``Δ(t, x)`` added to the nominal plant: ``ẋ = f(x, u) + Δ(t, x)``.

Catalogue (``type:``):

- ``none``: ``Δ ≡ 0``.
- ``sinusoid``: ``Δ(t) = a · sin(2π f t + φ) + c`` (docs/algorithms.md §5 (a): ``a=[1,1]``, ``f=0.2 Hz``,
  i.e. ``sin(0.4πt)``).
- ``affine_state``: ``Δ(t, x) = M x + Δ_plus(t, x)`` (docs/algorithms.md §5 (b)).
- ``multisine``: ``Δ(t) = Σ_k a_k ⊙ sin(2π f_k t + φ_k) + c``, K sinusoids with a phase per
  state (the candidates of ``rampc falsify``, :mod:`rampc_cli.falsify`).

A scenario may give a list of disturbances; they are summed. The controller never sees
``Δ``: only the simulator evaluates it, and the runner logs it as truth.

Every type states its constants of Assumption 1 (2.4)–(2.5) in closed form over a box ``X``
(``delta_bounds(lower, upper, norm) -> DeltaBounds``, never sampled): a sinusoid from its
amplitude and frequency, ``M x`` from the matrix norm and the box vertices, sums by the
triangle inequality. :func:`delta_bounds` takes any ``disturbance:`` value (one, a list, none).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field

from rampc_cli.config.base import Matrix, Strict, Vector, check_len, under


@dataclass(frozen=True)
class DeltaBounds:
    """Analytic upper bounds of ``Δ`` over ``X × [0, ∞)`` in one norm (Assumption 1):

    - ``sup`` ≥ ``max ‖Δ(t, x)‖`` (what θ = l_Δ X̄ + b_Δ (2.6) must cover);
    - ``at_zero`` ≥ ``max_t ‖Δ(t, 0)‖`` (b_Δ, (2.5));
    - ``lip_x``, ``lip_t``: ``‖Δ(t,x) − Δ(τ,y)‖ ≤ lip_x‖x − y‖ + lip_t|t − τ|`` (l_Δ, l_t, (2.4));
    - ``dt = (l_Δt, b_Δt)``: ``‖∂Δ/∂t‖ ≤ l_Δt‖x‖ + b_Δt``; ``dx = (l_Δx, b_Δx)``:
      ``‖∂Δ/∂x‖ ≤ l_Δx‖x‖ + b_Δx`` (2.5; the induced matrix norm);
    - ``exact``: every field is the supremum itself (not only a bound)."""

    sup: float
    at_zero: float
    lip_x: float
    lip_t: float
    dt: tuple[float, float]
    dx: tuple[float, float]
    exact: bool = True

    def __add__(self, other: DeltaBounds) -> DeltaBounds:
        """The bounds of a sum (the triangle inequality, field by field)."""
        return DeltaBounds(self.sup + other.sup, self.at_zero + other.at_zero, self.lip_x + other.lip_x,
                           self.lip_t + other.lip_t, (self.dt[0] + other.dt[0], self.dt[1] + other.dt[1]),
                           (self.dx[0] + other.dx[0], self.dx[1] + other.dx[1]),
                           exact=False)


ZERO_BOUNDS = DeltaBounds(0.0, 0.0, 0.0, 0.0, (0.0, 0.0), (0.0, 0.0))


def vector_norm(v, norm: str = "2") -> float:
    """``‖v‖₂`` or ``‖v‖∞`` (``norm`` ``"2"`` | ``"inf"``)."""
    return float(np.linalg.norm(np.asarray(v, float), np.inf if norm == "inf" else 2))


def matrix_norm(M, norm: str = "2") -> float:
    """The induced norm: spectral (``"2"``) or the largest absolute row sum (``"inf"``)."""
    return float(np.linalg.norm(np.asarray(M, float), np.inf if norm == "inf" else 2))


def delta_bounds(spec, lower, upper, norm: str = "2") -> DeltaBounds:
    """The :class:`DeltaBounds` of a ``disturbance:`` value (one config, a list summed, or
    ``None``) over the box ``[lower, upper]``."""
    if spec is None:
        return ZERO_BOUNDS
    if isinstance(spec, list):
        parts = [delta_bounds(s, lower, upper, norm) for s in spec if not isinstance(s, NoDisturbanceConfig)]
        if not parts:
            return ZERO_BOUNDS
        total = parts[0]
        for p in parts[1:]:
            total = total + p
        return total
    return spec.delta_bounds(lower, upper, norm)


def plant_disturbance(spec, plant):
    """The effective disturbance of ``plant``: ``(t, x) -> E Δ(t, x) ∈ Rⁿ`` where
    ``E = plant.disturbance_input`` (n×p; ``None``: the identity, Δ added to every ``ẋ_i``).
    What the simulator adds, the runner logs as ``delta`` and the theory calls Δ."""
    E = getattr(plant, "disturbance_input", None)
    if E is None:
        return build_disturbance(spec, plant.n)
    return Entered(np.asarray(E, float), build_disturbance(spec, E.shape[1]))


def plant_delta_bounds(spec, plant, norm: str = "2") -> DeltaBounds:
    """The :class:`DeltaBounds` of ``E Δ`` over the plant's ``X``: each bound of Δ times the
    induced ``‖E‖`` (``‖E v‖ ≤ ‖E‖ ‖v‖``); ``exact`` only when ``E`` is the identity."""
    b = delta_bounds(spec, plant.X.lower, plant.X.upper, norm)
    E = getattr(plant, "disturbance_input", None)
    if E is None or (E.shape[0] == E.shape[1] and np.array_equal(E, np.eye(E.shape[0]))):
        return b
    k = matrix_norm(E, norm)
    return DeltaBounds(k * b.sup, k * b.at_zero, k * b.lip_x, k * b.lip_t, (k * b.dt[0], k * b.dt[1]),
                       (k * b.dx[0], k * b.dx[1]), exact=False)


def disturbance_size_problems(spec, p: int, m: int, n: int) -> list[str]:
    """Size problems of a ``disturbance:`` value for ``Δ ∈ Rᵖ`` on a plant of ``n`` states
    (``p = n`` unless the plant gives an n×p ``disturbance_input``): ``size_problems(p, m)``
    of each part, and for ``affine_state`` a p×n matrix."""
    if isinstance(spec, list):
        return [q for i, s in enumerate(spec) for q in under(str(i), disturbance_size_problems(s, p, m, n))]
    if isinstance(spec, AffineStateConfig):
        return spec.size_problems(p, m, n)
    return spec.size_problems(p, m) if isinstance(spec, Strict) else []


class NoDisturbanceConfig(Strict):
    """No disturbance: Δ ≡ 0."""

    type: Literal["none"] = "none"

    def build(self, n: int):
        return Zero(n)

    def delta_bounds(self, lower, upper, norm: str = "2") -> DeltaBounds:
        return ZERO_BOUNDS


class SinusoidConfig(Strict):
    """Sinusoid in time: Δ(t) = amplitude·sin(2π·frequency·t + phase) + offset."""

    type: Literal["sinusoid"] = "sinusoid"
    amplitude: Vector = Field(description="amplitude per state, in state-derivative units")
    frequency: float = Field(gt=0, description="frequency in Hz (0.2 Hz = 0.4π rad/s)")
    phase: float = Field(default=0.0, description="phase in rad")
    offset: Vector | None = Field(default=None, description="constant added, per state")

    def build(self, n: int):
        return Sinusoid(self.amplitude, self.frequency, self.phase, self.offset or [0.0] * n)

    def delta_bounds(self, lower, upper, norm: str = "2") -> DeltaBounds:
        """Exact: ``a·s + c`` is convex in ``s = sin(·) ∈ [−1, 1]``, so its largest norm is at
        ``s = ±1`` (reached, the frequency being positive); ``‖∂Δ/∂t‖ = 2πf‖a‖ |cos|``."""
        a = np.asarray(self.amplitude, float)
        c = np.asarray(self.offset if self.offset is not None else np.zeros_like(a), float)
        top = max(vector_norm(a + c, norm), vector_norm(c - a, norm))
        rate = 2.0 * np.pi * float(self.frequency) * vector_norm(a, norm)
        return DeltaBounds(top, top, 0.0, rate, (0.0, rate), (0.0, 0.0))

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

    def delta_bounds(self, lower, upper, norm: str = "2") -> DeltaBounds:
        """``M x`` adds ``max_X ‖M x‖`` to ``sup`` (exact: a convex function on a box peaks at a
        vertex; ``‖M‖ max_X ‖x‖`` beyond 14 states), ``‖M‖`` to ``lip_x`` and to ``b_Δx``."""
        M = np.asarray(self.matrix, float)
        lo, hi = np.asarray(lower, float), np.asarray(upper, float)
        Mn = matrix_norm(M, norm)
        if lo.size <= 14:
            top = max(vector_norm(M @ np.array(v), norm) for v in itertools.product(*zip(lo, hi)))
        else:
            top = Mn * vector_norm(np.maximum(np.abs(lo), np.abs(hi)), norm)
        plus = delta_bounds(self.plus, lower, upper, norm)
        return DeltaBounds(top + plus.sup, plus.at_zero, Mn + plus.lip_x, plus.lip_t, plus.dt,
                           (plus.dx[0], Mn + plus.dx[1]), exact=plus is ZERO_BOUNDS and lo.size <= 14)

    def size_problems(self, n: int, m: int, states: int | None = None) -> list[str]:
        """``matrix`` is n×states (Δ ∈ Rⁿ, x ∈ R^states; states = n unless the plant has a
        disturbance input matrix), ``plus`` sized like Δ."""
        cols = n if states is None else states
        shape = (len(self.matrix), *{len(r) for r in self.matrix})
        problems = [f"[matrix] must be {n}×{cols} (got shape {shape})"] if shape != (n, cols) else []
        return problems + under("plus", disturbance_size_problems(self.plus, n, m, cols))


class MultisineConfig(Strict):
    """Sum of K sinusoids in time: Δ_i(t) = Σ_k amplitudes[k][i]·sin(2π·frequencies[k]·t + phases[k][i]) + offset[i]."""

    type: Literal["multisine"] = "multisine"
    amplitudes: Matrix = Field(description="K×n: amplitude of sinusoid k in state i (state-derivative units)")
    frequencies: Vector = Field(description="K frequencies in Hz, each > 0")
    phases: Matrix | None = Field(default=None, description="K×n phases in rad (default 0)")
    offset: Vector | None = Field(default=None, description="constant added, per state")

    def build(self, n: int):
        K = len(self.frequencies)
        phases = self.phases if self.phases is not None else [[0.0] * n] * K
        return Multisine(self.amplitudes, self.frequencies, phases, self.offset or [0.0] * n)

    def delta_bounds(self, lower, upper, norm: str = "2") -> DeltaBounds:
        """Per state ``|Δ_i| ≤ Σ_k |a_ki| + |c_i|`` and ``|Δ̇_i| ≤ Σ_k 2πf_k|a_ki|`` (|sin|, |cos| ≤ 1);
        both norms are monotone in the absolute entries, so ``sup ≤ ‖(Σ_k|a_ki| + |c_i|)_i‖``
        and ``‖Δ̇‖ ≤ ‖(Σ_k 2πf_k|a_ki|)_i‖`` (not exact: the peaks need not align)."""
        a = np.abs(np.asarray(self.amplitudes, float)).reshape(len(self.frequencies), -1)
        w = 2.0 * np.pi * np.asarray(self.frequencies, float)
        top = vector_norm(multisine_peaks(self), norm)
        rate = vector_norm((w[:, None] * a).sum(axis=0), norm)
        return DeltaBounds(top, top, 0.0, rate, (0.0, rate), (0.0, 0.0), exact=False)

    def size_problems(self, n: int, m: int) -> list[str]:
        problems = ["[frequencies] every frequency must be > 0 Hz"] if any(f <= 0 for f in self.frequencies) else []
        return problems + multisine_problems(self, n, "K")


def multisine_problems(cfg, n: int, rows: str) -> list[str]:
    """Sizes of a sum of sinusoids (a ``multisine`` disturbance or noise): ``amplitudes`` and
    ``phases`` one row per frequency (``rows`` names their count), one column per state."""
    problems: list[str] = []
    k = len(cfg.frequencies)
    for name, mat in (("amplitudes", cfg.amplitudes), ("phases", cfg.phases)):
        if mat is not None and (len(mat) != k or any(len(r) != n for r in mat)):
            problems.append(f"[{name}] must be {rows}×n = {k}×{n} (one row per frequency, one "
                            f"column per state; got {len(mat)} rows)")
    check_len(problems, "offset", cfg.offset, n, "state")
    return problems


def multisine_peaks(cfg) -> np.ndarray:
    """Per state ``Σ_k |a_ki| + |c_i|``: a bound of ``|Σ_k a_ki sin(·) + c_i|`` (|sin| ≤ 1)."""
    a = np.abs(np.asarray(cfg.amplitudes, float)).reshape(len(cfg.frequencies), -1)
    c = np.abs(np.asarray(cfg.offset if cfg.offset is not None else np.zeros(a.shape[1]), float))
    return a.sum(axis=0) + c


DISTURBANCES = (NoDisturbanceConfig, SinusoidConfig, AffineStateConfig, MultisineConfig)  # the catalogue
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


class Entered:
    """``E Δ(t, x)``: a disturbance Δ ∈ Rᵖ entering through the n×p matrix ``E``."""

    def __init__(self, E, delta):
        self.E, self.delta = E, delta

    def __call__(self, t, x):
        return self.E @ self.delta(t, x)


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


class Multisine:
    """Δ(t) = Σ_k a_k ⊙ sin(ω_k t + φ_k) + c."""

    def __init__(self, amplitudes, frequencies, phases, offset):
        self.a = np.asarray(amplitudes, float)
        self.w = 2.0 * np.pi * np.asarray(frequencies, float)[:, None]
        self.phase = np.asarray(phases, float)
        self.c = np.asarray(offset, float)

    def __call__(self, t, x):
        return (self.a * np.sin(self.w * t + self.phase)).sum(axis=0) + self.c
