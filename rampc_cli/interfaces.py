"""The contracts between the parts of a run, in code (docs/conventions.md "Contracts").

The closed loop (:mod:`rampc_cli.runner`)::

    y, info = backend.reset(seed)                  # Backend, StepInfo
    while t < duration:
        cmd = controller.step(t, y)                # Controller -> Command
        y, info = backend.advance(cmd.u, until=min(cmd.t_next, duration))

A :class:`Plant` is the model both sides share (boxes, names, units, ``f``, theory
constants); a :class:`Controller` sees only ``y``; the truth in :class:`StepInfo` goes to
the sinks (:class:`rampc_cli.record.sink.Sink`). A :class:`Solver` returns a
:class:`SolveResult` whose ``path`` (:class:`SolvePath`) says what produced the plan.
``Command.t_next`` lets one loop serve every clock: a periodic MPC asks for ``t + δ``,
AMPC for ``t + T_s`` (re-planning every δ), LAMPC for its self-triggered ``t + Δt_0*``.

This is layer 0: it imports nothing of rampc_cli. The catalogue entries that implement
these protocols are listed in :mod:`rampc_cli.registry`; ``tests/test_conformance.py``
checks every entry against them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from enum import Enum
from typing import Any, Protocol, TypedDict, runtime_checkable

import numpy as np

try:
    from enum import StrEnum
except ImportError:  # Python 3.10: the same behaviour from str and Enum

    class StrEnum(str, Enum):  # noqa: UP042 - StrEnum itself is Python ≥ 3.11
        def __str__(self) -> str:
            return str.__str__(self)

        __format__ = str.__format__

# --------------------------------------------------------------------------- seeding

NOISE_STREAM = 0  # spawn key of the measurement noise in the run's SeedSequence


def noise_rng(seed: int | None) -> np.random.Generator:
    """Returns the generator of the measurement noise ω for the run seed ``seed``: stream
    ``NOISE_STREAM`` of ``SeedSequence(seed)`` (the first child of ``SeedSequence(seed).spawn``,
    so the draws are those of every earlier version). A new random source takes the next
    spawn key, so adding one never changes the noise."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(NOISE_STREAM,)))


# --------------------------------------------------------------------------- plant


@dataclass
class Box:
    """An axis-aligned box ``{z : lower ≤ z ≤ upper}`` (bounds may be ±inf): the state box
    ``X`` and the input box ``U`` of every plant, the one place constraint violation is
    measured."""

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self):
        self.lower = np.asarray(self.lower, dtype=float).reshape(-1)
        self.upper = np.asarray(self.upper, dtype=float).reshape(-1)

    @property
    def dim(self) -> int:
        return self.lower.size

    def contains(self, z, tol: float = 0.0) -> bool:
        """Returns whether ``z`` lies in the box, each bound widened by ``tol``."""
        z = np.asarray(z, dtype=float)
        return bool(np.all(z >= self.lower - tol) and np.all(z <= self.upper + tol))

    def violation(self, z) -> np.ndarray:
        """Returns the largest amount by which each sample of ``z`` (k, dim) leaves the box
        (0 inside), shape (k,)."""
        return self.violation_per_coordinate(z).max(axis=1)

    def violation_per_coordinate(self, z) -> np.ndarray:
        """Returns ``max(z − upper, lower − z, 0)`` elementwise for ``z`` (k, dim), shape (k, dim)."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        return np.maximum(np.maximum(z - self.upper, self.lower - z), 0.0)

    def clip(self, z) -> np.ndarray:
        """Returns ``z`` clipped to the box."""
        return np.clip(z, self.lower, self.upper)

    def max_norm(self) -> float:
        """Returns ``max_{z ∈ box} ‖z‖₂`` (attained at a vertex); takes no arguments."""
        return float(np.linalg.norm(np.maximum(np.abs(self.lower), np.abs(self.upper))))

    def describe(self, symbol: str = "x") -> str:
        """Returns the box as text in ``symbol``: ``|x_i| ≤ [..]`` for a box symmetric about 0,
        else ``[..] ≤ x ≤ [..]``."""
        if np.array_equal(self.lower, -self.upper):
            return f"|{symbol}_i| ≤ {self.upper.tolist()}"
        return f"{self.lower.tolist()} ≤ {symbol} ≤ {self.upper.tolist()}"


@dataclass
class TheoryConstants:
    """The constants of a plant the theory needs (None: the plant does not know it; the
    scenario must then give it). Norms as each plant's manual page says.

    ``l_x``, ``l_u``: Lipschitz constants of ``f`` in ``x`` and ``u`` (2.3), (4.6);
    ``L_f``: Lipschitz constant of ``f`` in ``x`` over ``X × U`` (Ch. 3, (3.13));
    ``f_max``: a bound on ``‖f‖`` over ``X`` (× ``U``) (4.7);
    ``l_x_inf_true``, ``f_inf_max_true``: the true ∞-norm values where the dissertation's
    differ (poly2, docs/algorithms.md §6); ``parameters``: the plant's physical parameters (for
    reference, never read by a controller); ``exact``: the names of the constants the plant
    derives in closed form (its manual page gives the derivation): ``rampc check`` calls them
    ``analytic`` and checks them against the certified lower bound.

    ``get(name, default)`` (returns the value, ``default`` when unknown), ``name in c`` and
    ``c[name]`` read it like the dict it replaced.
    """

    l_x: float | None = None
    l_u: float | None = None
    L_f: float | None = None
    f_max: float | None = None
    l_x_inf_true: float | None = None
    f_inf_max_true: float | None = None
    parameters: dict[str, float] = field(default_factory=dict)
    exact: tuple[str, ...] = ()

    def get(self, name: str, default=None):
        if name in _THEORY_FIELDS:
            value = getattr(self, name)
            return default if value is None else value
        return self.parameters.get(name, default)

    def __contains__(self, name: str) -> bool:
        return self.get(name) is not None

    def __getitem__(self, name: str) -> float:
        value = self.get(name)
        if value is None:
            raise KeyError(name)
        return value


_THEORY_FIELDS = {f.name for f in fields(TheoryConstants)} - {"parameters", "exact"}


@runtime_checkable
class Plant(Protocol):
    """A continuous-time plant ``ẋ = f(x, u)`` (nominal: ``Δ`` lives in the disturbance
    models) with its constraint boxes; :class:`rampc_cli.plants.base.Plant` implements it.

    Shapes ``(n,)`` per sample, trajectories ``(k, n)``; SI units unless the plant says
    otherwise (``state_units``). ``A``, ``B`` are set exactly when ``f(x, u) = A x + B u``.
    A control-affine plant (``ẋ = f(x) + B u``, Ch. 4) also has ``drift`` (CasADi
    ``x -> f(x)``), ``drift_numpy`` and ``input_matrix``.
    """

    name: str
    state_names: list[str]  # n entries
    input_names: list[str]  # m entries
    state_units: list[str]  # n entries
    input_units: list[str]  # m entries
    X: Box  # state box, dim n
    U: Box  # input box, dim m
    f: Any  # casadi.Function (x (n,), u (m,)) -> ẋ (n,)
    A: np.ndarray | None
    B: np.ndarray | None
    constants: TheoryConstants

    @property
    def n(self) -> int: ...

    @property
    def m(self) -> int: ...

    @property
    def is_linear(self) -> bool: ...

    def f_numpy(self, x, u) -> np.ndarray:
        """Returns ``f(x, u)`` as a numpy array (n,)."""
        ...


# --------------------------------------------------------------------------- backend


class StepInfo(TypedDict, total=False):
    """What a backend returns next to ``y`` (the truth, for the sinks; never the controller).

    Always: ``x`` (n,) the true state at the sample time; ``delta`` (n,) the true ``Δ(t, x)``
    there (or the backend's own mismatch, see its manual page); ``omega`` (n,) the
    measurement noise (set by :class:`rampc_cli.backends.noisy.NoisyBackend`). From
    ``advance`` also: ``u_applied`` (m,) the input held over the interval (after
    saturation); ``segment`` ``(t (k,), x (k, n))`` the dense true trajectory over it.
    Optional: ``segment_xdot`` (k, n) the true ``ẋ`` at the segment's points (a backend that
    knows the truth: the run-time monitors' ``f + Δ``); ``events`` [(level, message)];
    ``topics`` {topic: message} about the sample time (logged with ``/truth/x``, and once
    more for the state the loop ends in);
    ``interval_topics`` {topic: message} about the held interval (logged with
    ``/plant/u``); ``done`` True ends the run early (``done_reason`` says why). The runner
    reads nothing else: a signal worth keeping goes into ``topics``/``interval_topics``.
    """

    x: np.ndarray
    delta: np.ndarray
    omega: np.ndarray
    u_applied: np.ndarray
    segment: tuple[np.ndarray, np.ndarray]
    segment_xdot: np.ndarray
    events: list[tuple[str, str]]
    topics: dict[str, dict[str, Any]]
    interval_topics: dict[str, dict[str, Any]]
    done: bool
    done_reason: str


STEP_INFO_RESET_KEYS = ("x", "delta")  # every reset() info has these (+ omega when wrapped)
STEP_INFO_ADVANCE_KEYS = ("x", "delta", "u_applied", "segment")  # every advance() info


class Backend(Protocol):
    """Where the plant lives (simulation or hardware), Gymnasium's shape.

    ``reset(seed)`` restarts at the initial state and reseeds every random source the
    backend has from ``seed`` (Gymnasium ``Env.reset(seed)``): the same seed gives the same
    signals. A backend without a random source (sim, pincherx_sim, dynamixel) has nothing
    to reseed; the measurement noise is :class:`rampc_cli.backends.noisy.NoisyBackend`'s,
    reseeded from :func:`noise_rng`. ``advance(u, until)`` holds ``u`` (saturated to ``U``,
    reported in ``events``) from the current time to ``until`` > now. ``close()`` releases
    what the backend holds (ports, torque), always called once, also after a failure.

    Optional behaviour is declared by implementing one of the small protocols below
    (:class:`StoppableBackend`, :class:`WallClockBackend`, :class:`UpdateAwareBackend`,
    :class:`SafeStopBackend`); the
    runner checks them once per run, never per step. A wrapper (the noise) declares what its
    inner backend declares.
    """

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, StepInfo]: ...

    def advance(self, u: np.ndarray, until: float) -> tuple[np.ndarray, StepInfo]: ...

    def close(self) -> None: ...


@runtime_checkable
class StoppableBackend(Protocol):
    """A backend that honours a stop request inside a long ``advance`` (``sim``'s
    integration): ``set_stop(check)`` hands it the check; ``check()`` True means a stop was
    asked (SIGINT/SIGTERM)."""

    def set_stop(self, check: Callable[[], bool]) -> None: ...


@runtime_checkable
class WallClockBackend(Protocol):
    """A backend that waits on a wall clock (``dynamixel``): ``set_idle(work)`` hands it the
    runner's logging, and it calls ``work()`` once per ``advance`` after applying ``u``,
    before the deadline. The runner then queues its sink writes and does all its logging
    there, so neither an input nor a measurement waits on it."""

    def set_idle(self, work: Callable[[], None]) -> None: ...


@runtime_checkable
class UpdateAwareBackend(Protocol):
    """A backend told each update before its ``advance``: ``note_update(cmd)`` with the
    :class:`Command` (a computation delay, ``backends/delay.py``, reads the update's solve
    time and plan from it)."""

    def note_update(self, cmd: Command) -> None: ...


@runtime_checkable
class SafeStopBackend(Protocol):
    """A backend that, after a failure, is stopped by ``abort()`` instead of ``close()``
    (hardware: made safe without moving); it returns the exit report ``close()`` would."""

    def abort(self) -> dict: ...


# --------------------------------------------------------------------------- sinks (optional behaviour)
# A sink is ``open(meta)``, ``write(topic, t, step, data)``, ``close()``
# (:class:`rampc_cli.record.sink.Sink`); these are what some sinks declare besides.


@runtime_checkable
class ProcessSink(Protocol):
    """A sink that lives in a process of its own (the logger process): ``start()`` early,
    so its start-up overlaps the run's preparation (an ``OSError`` there surfaces when it is
    opened), and ``wait_ready()`` after ``open`` (the loop then starts at full speed)."""

    def start(self) -> None: ...

    def wait_ready(self) -> None: ...


@runtime_checkable
class ReportingSink(Protocol):
    """A sink that reports after ``close()``: ``report`` holds ``rerun`` (where the Rerun
    recording went) and ``warnings`` (shown to the user), each optional."""

    report: dict


@runtime_checkable
class RecordSink(Protocol):
    """A sink that keeps the run's record in memory (``--log summary``): ``log()`` returns
    it, read as a ``log.mcap`` would be (the runner computes the metrics from it)."""

    def log(self) -> Any:
        """Takes no argument; returns the record (a :class:`rampc_cli.record.mcap_read.RunLog`)."""


# --------------------------------------------------------------------------- controller


@dataclass(slots=True)
class Command:
    """What a controller's ``step`` returns: the input ``u`` (m,) to hold until ``t_next``
    (> t), ``info`` {topic: message} of its internals for the sinks (e.g.
    ``/controller/cost``, ``/controller/status``, ``/controller/prediction``) and
    ``events`` [(level, message)] with level ``info`` | ``warning`` | ``error``.

    The runner reads ``info["/controller/status"]`` before it applies ``u`` and the rest
    after, so ``info`` may be any mapping that computes what is only logged when it is
    read (``nmpc``'s :class:`~rampc_cli.controllers.nmpc.NmpcInfo`)."""

    u: np.ndarray
    t_next: float
    info: Mapping[str, dict[str, Any]] = field(default_factory=dict)
    events: list[tuple[str, str]] = field(default_factory=list)  # (level, message)


class Controller(Protocol):
    """A controller: ``reset(seed)`` forgets every past measurement (a solver's warm start
    may survive it: the same measurement then gives the same input to the solver's
    tolerance) and would reseed a random source — no controller has one, so a controller
    is a deterministic function of the measurements it was given; ``step(t, y)`` at the
    time it asked for last (``t = 0`` first)."""

    def reset(self, seed: int | None = None) -> None: ...

    def step(self, t: float, y: np.ndarray) -> Command: ...


# --------------------------------------------------------------------------- solvers


class SolvePath(StrEnum):
    """What produced the input a controller applied: the ``path`` of ``/controller/status``.

    A ``str`` (``StrEnum``): it compares, hashes and is logged as its value (``"qp"``), the
    strings of every earlier version."""

    QP = "qp"  # a QP (condensed, tube, scenario tree, min-max), solved (DAQP)
    NLP = "nlp"  # an NLP, solved (IPOPT)
    SQP = "sqp"  # lampc: the single-shooting SQP (sqpmethod + DAQP), converged
    IPOPT_RESCUE = "ipopt_rescue"  # lampc: the SQP did not converge, IPOPT did
    EXPLICIT = "explicit"  # eampc: the explicit law of a known critical region (4.4)
    ONLINE = "online"  # eampc: the same mp-QP solved online (DAQP)
    SOFT = "soft"  # the optimum of the ℓ1-softened problem (relaxed: the hard one failed, or a slack > 0)
    SHIFTED_FALLBACK = "shifted_fallback"  # the solve failed: the last good plan, shifted
    UNSOLVED_CLIPPED = "unsolved_clipped"  # no plan at all: the iterate (or a law) clipped to U
    TERMINAL_LAW = "terminal_law"  # eampc: no plan: the terminal law h clipped to U

    @property
    def solved(self) -> bool:
        """The input is the optimum of the problem as stated (not relaxed, not a fallback)."""
        return self in _SOLVED_PATHS


_SOLVED_PATHS = frozenset({SolvePath.QP, SolvePath.NLP, SolvePath.SQP, SolvePath.IPOPT_RESCUE,
                           SolvePath.EXPLICIT, SolvePath.ONLINE})


@dataclass(slots=True, kw_only=True, eq=False)
class SolveStats:
    """How one call of a solver fared: ``success``, the solver's ``status``, its
    ``iterations`` and ``solve_time`` (s); the root of the result family (a QP or NLP core's
    own result adds its decision vector ``z``, an optimal control problem's adds the plan:
    :class:`SolveResult`)."""

    success: bool
    status: str  # the solver's own word: "optimal", "Solve_Succeeded", "infeasible", …
    iterations: int
    solve_time: float  # seconds, wall clock, solver call only


@dataclass(slots=True, kw_only=True, eq=False)
class SolveResult(SolveStats):
    """One solve of an optimal control problem (every :class:`Solver` returns one): the plan
    ``u_seq`` (N, m), the predicted states ``x_pred`` (N+1, n) from ``x_pred[0] = x̄``, its
    ``cost``, how the solver fared (``success``, ``status``, ``iterations``, ``solve_time``,
    as :class:`SolveStats`), and ``path``, what the plan is (a solver's own
    ``path`` when it succeeded; ``soft`` for a relaxed optimum). ``extra``: the solver's
    own numbers (e.g. ``slack``). A subclass may compute ``cost``/``x_pred`` when first read
    (:class:`rampc_cli.solvers.qp.QpSolveResult`)."""

    u_seq: np.ndarray  # (N, m)
    x_pred: np.ndarray  # (N+1, n)
    cost: float
    path: SolvePath
    extra: Mapping[str, Any] = field(default_factory=dict)


@runtime_checkable
class Solver(Protocol):
    """An optimal control problem (:class:`rampc_cli.solvers.ocp.OcpSpec` or a robust variant)
    transcribed once and solved many times; ``path`` is what a successful solve produced.

    ``solve(x0, *, x_ref, u_ref, w, x_bounds, warm)`` from the measured state ``x0`` (n,):
    ``x_ref`` (n,), ``u_ref`` (m,) the references (None: 0); ``w`` (N, n) the offsets held
    on the intervals (None: 0); ``x_bounds = (lo, hi)``, (N, n) each, the node bounds
    ``X_1..X_N`` (None: the problem's own); ``warm = (x_pred, u_seq)`` an initial guess (a
    solver that keeps its own warm start ignores it). A solver whose problem has no place
    for ``w`` or ``x_bounds`` refuses them (``ValueError``); a solver may take more keywords
    (the min-max solvers' uncertainty ``sets``). Returns a :class:`SolveResult`, also when the
    solve failed (``success`` False: the solver's iterate). ``reset()`` forgets what the
    solver carries from one solve to the next as part of its algorithm (a carried worst
    case, a scenario NLP's start); a warm start that only saves time may stay.
    """

    path: SolvePath

    def solve(self, x0, *, x_ref=None, u_ref=None, w=None, x_bounds=None,
              warm=None) -> SolveResult: ...

    def reset(self) -> None: ...
