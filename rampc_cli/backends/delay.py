"""Computation delay on a simulation backend: ``backend.compute_delay`` (issue 25).

A sampled-data controller measures ``y(t_k)``, computes for ``τ_k`` and only then puts its
input on the actuator: the input computed from ``y(t_k)`` takes effect at ``t_k + τ_k``
and the previous input is held until then (zero-order hold with a computation delay; the
dissertation's loop is the case ``τ_k = 0``). :class:`DelayedBackend` wraps a simulation
backend (``sim``, ``pincherx_sim``) and runs each period as the pieces of constant input
it consists of, one ``advance`` of the wrapped backend per piece:

- ``none`` (default): no wrapper at all, the logs are bit-identical to a run without the key;
- ``fixed``: ``τ_k = tau``;
- ``measured``: ``τ_k = scale ×`` the update's own ``/controller/solve_time`` (the solver's
  wall time; processor-in-the-loop runs — not reproducible, it is a wall clock);
- ``distribution``: ``τ_k`` drawn from a seeded law (``lognormal`` with ``median`` and
  ``sigma`` of ``ln τ``; ``uniform`` on ``[low, high]``; ``empirical``: resampled with
  replacement from ``samples``, e.g. a hardware run's compute windows), on stream
  :data:`DELAY_STREAM` of the run's ``SeedSequence``: reproducible by seed, and the
  measurement noise (stream 0) is unchanged by it.

**Updates.** A step that carries ``/controller/solve_time`` is an update: its input is
computed for ``τ_k`` and takes effect at ``t_k + τ_k`` (in the period it was released in,
or a later one: the delay may span several of a controller's samples, e.g. AMPC's estimator
samples ``T_s`` between its re-plans every ``δ``). A step without one (AMPC's estimator
samples) re-applies the plan already computed: its input is ignored, the actuator is left
as it is.

**Deadline.** An update's deadline is the next update: one released while the previous
input has not arrived yet (``τ_k ≥ t_{k+1} − t_k``, ``t_{k+1}`` the next update) is a
deadline miss of the previous update, handled at that instant by ``deadline``:

- ``hold``: the late input is dropped (its computation is abandoned at the deadline); the
  input on the actuator stays, the new update is computed as usual;
- ``skip``: the late computation runs on and its input takes effect when it arrives; the
  new update is skipped (its input dropped: the processor is busy);
- ``shifted_plan``: the late input is dropped and the plan on the actuator (the last
  update's that took effect), shifted to ``t_{k+1}`` (its input for that instant, from its
  ``/controller/prediction``), is applied at once; without a plan, ``hold``.

Each miss is a ``warning`` event (``/controller/event``) and counts in ``deadline_misses``
(releases that found the previous update unfinished; a late update whose input has not
arrived when the run ends is not counted). In simulation the controller is still called at
every ``t_k`` and keeps its own state (estimator, warm start) as if its input had been
applied: only the actuator sees the delay.

**Logged.** ``/plant/u`` is the input on the actuator at the end of the period, and
``/plant/delay`` per period {``tau`` (s: the computation time of the update released at
its start; null when none was: a skipped update, an estimator sample), ``applied_at`` (s:
when an update's input took effect in this period; null when none did), ``missed`` (a
deadline miss at its start), ``action`` (``on_time`` | ``hold`` | ``skip`` |
``shifted_plan`` | ``none``), ``t_switch`` (the start of each piece of constant input, s),
``u_pieces`` (the input of each piece)}. ``/truth/segment`` is the concatenation of the
pieces' dense trajectories: a switch time appears twice (end of one piece, start of the
next). The metrics (:mod:`rampc_cli.analysis.metrics`) integrate the cost piece by piece
and count ``deadline_misses``, ``skipped_updates`` and ``compute_delay_ms`` median / p95 /
max.

The runner gives the wrapper each update before it applies it (``note_update(cmd)``, an
optional backend method): the measured solve time and, for ``shifted_plan``, the plan.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field, NonNegativeFloat, PositiveFloat, model_validator

from rampc_cli.config.base import Strict
from rampc_cli.interfaces import StoppableBackend

DELAY_STREAM = 1  # spawn key of the computation delay in the run's SeedSequence (noise is 0)
TINY = 1e-12  # s: a delay shorter than this is no delay (a piece must have positive length)

Deadline = Literal["hold", "skip", "shifted_plan"]
_DEADLINE = Field(default="hold", description="what a deadline miss (τ_k ≥ the period) does: "
                                               "hold | skip | shifted_plan (rampc_cli.backends.delay)")


def delay_rng(seed: int | None) -> np.random.Generator:
    """The generator of the computation delays for the run seed ``seed``: stream
    :data:`DELAY_STREAM` of ``SeedSequence(seed)`` (docs/conventions.md "Seeding")."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(DELAY_STREAM,)))


class NoDelayConfig(Strict):
    """No computation delay: the input computed from y(t_k) acts at t_k."""

    type: Literal["none"] = "none"

    def wrap(self, inner, plant):
        return inner


class _DelayBase(Strict):
    deadline: Deadline = _DEADLINE

    def wrap(self, inner, plant):
        return DelayedBackend(inner, self, plant)

    def nominal(self) -> float | None:
        """The declared delay τ̂ (s) a compensating controller may assume; None: not declared."""
        return None


class FixedDelayConfig(_DelayBase):
    """The same computation time τ for every update."""

    type: Literal["fixed"]
    tau: NonNegativeFloat = Field(description="τ, s: the input computed from y(t_k) acts at t_k + τ")

    def draw(self, rng, solve_time: float) -> float:
        return self.tau

    def nominal(self) -> float | None:
        return self.tau


class MeasuredDelayConfig(_DelayBase):
    """τ_k = scale × the update's own measured solve time (wall clock: not reproducible)."""

    type: Literal["measured"]
    scale: PositiveFloat = Field(default=1.0, description="factor on the measured solve time "
                                                          "(a slower target processor: > 1)")

    def draw(self, rng, solve_time: float) -> float:
        return self.scale * solve_time


class DistributionDelayConfig(_DelayBase):
    """τ_k drawn from a seeded law (reproducible by the run seed)."""

    type: Literal["distribution"]
    law: Literal["lognormal", "uniform", "empirical"] = Field(
        description="lognormal (median, sigma) | uniform (low, high) | empirical (samples)")
    median: PositiveFloat | None = Field(default=None, description="lognormal: median of τ, s")
    sigma: NonNegativeFloat | None = Field(default=None, description="lognormal: standard deviation of ln τ")
    low: NonNegativeFloat | None = Field(default=None, description="uniform: smallest τ, s")
    high: NonNegativeFloat | None = Field(default=None, description="uniform: largest τ, s")
    samples: list[NonNegativeFloat] | None = Field(
        default=None, min_length=1, max_length=1_000_000,
        description="empirical: measured computation times, s, resampled with replacement")

    @model_validator(mode="after")
    def _parameters(self):
        need = {"lognormal": ("median", "sigma"), "uniform": ("low", "high"), "empirical": ("samples",)}
        wanted = need[self.law]
        missing = [k for k in wanted if getattr(self, k) is None]
        if missing:
            raise ValueError(f"[{missing[0]}] law {self.law} needs {' and '.join(wanted)}; "
                             f"add {missing[0]}: …")
        extra = [k for ks in need.values() for k in ks if k not in wanted and getattr(self, k) is not None]
        if extra:
            raise ValueError(f"[{extra[0]}] not a parameter of law {self.law} (it takes "
                             f"{' and '.join(wanted)}); remove it")
        if self.law == "uniform" and self.high < self.low:
            raise ValueError(f"[high] high = {self.high} s is below low = {self.low} s; swap them")
        return self

    def draw(self, rng, solve_time: float) -> float:
        if self.law == "lognormal":
            return float(self.median * np.exp(self.sigma * rng.standard_normal()))
        if self.law == "uniform":
            return float(rng.uniform(self.low, self.high))
        return float(self.samples[int(rng.integers(len(self.samples)))])

    def nominal(self) -> float | None:
        if self.law == "lognormal":
            return self.median
        if self.law == "uniform":
            return 0.5 * (self.low + self.high)
        return float(np.median(self.samples))


ComputeDelay = Annotated[
    Union[NoDelayConfig, FixedDelayConfig, MeasuredDelayConfig, DistributionDelayConfig],
    Field(discriminator="type")]
COMPUTE_DELAY_FIELD = Field(
    default_factory=NoDelayConfig,
    description="computation delay: none | fixed (tau) | measured (scale) | distribution "
                "(law …); the input computed from y(t_k) acts at t_k + τ_k")


class DelayedBackend:
    """A simulation backend with a computation delay (a Backend, rampc_cli.interfaces).

    ``note_update(cmd)`` (called by the runner before ``advance``) hands over the update;
    ``advance(u, until)`` runs the period as its pieces of constant input."""

    def __init__(self, inner, cfg: _DelayBase, plant):
        self.inner, self.cfg = inner, cfg
        self.U = plant.U
        self._m = plant.m
        self.reset_state(None)

    def reset_state(self, seed) -> None:
        self.rng = delay_rng(seed)
        self.held = self.U.clip(np.zeros(self._m))  # the actuator before the first input: at rest
        self.pending = None  # the update being computed: (arrival time, u, release time, τ)
        self._pending_plan = None  # its plan (shifted_plan)
        self.plan = None  # shifted_plan: (t grid, u rows) of the plan on the actuator
        self.cmd = None
        self.t = 0.0
        self.warned_no_solve_time = False

    def set_stop(self, stop) -> None:
        if isinstance(self.inner, StoppableBackend):
            self.inner.set_stop(stop)

    def reset(self, seed: int | None = None):
        self.reset_state(seed)
        return self.inner.reset(seed)

    def note_update(self, cmd) -> None:
        """The update about to be applied (its ``info`` is read for the solve time and, with
        ``shifted_plan``, the plan)."""
        self.cmd = cmd

    def _solve_time(self, events: list) -> float:
        info = getattr(self.cmd, "info", None) or {}
        st = info.get("/controller/solve_time")
        if isinstance(st, dict) and st.get("solve_time") is not None:
            return float(st["solve_time"])
        if not self.warned_no_solve_time:
            self.warned_no_solve_time = True
            events.append(("warning", "compute_delay measured: the controller logs no "
                                      "/controller/solve_time; τ = 0 is used"))
        return 0.0

    def _plan_of(self, cmd):
        info = getattr(cmd, "info", None) or {}
        pred = info.get("/controller/prediction")
        if not isinstance(pred, dict) or "u" not in pred or "t" not in pred:
            return None
        u = np.atleast_2d(np.asarray(pred["u"], float))
        tg = np.asarray(pred["t"], float).reshape(-1)
        return (tg, u) if u.size and tg.size >= 1 else None

    def _shifted(self, t0: float):
        """The applied plan's input for the period starting at ``t0`` (None: no plan)."""
        if self.plan is None:
            return None
        tg, u = self.plan
        j = int(np.searchsorted(tg, t0 + TINY, side="right")) - 1
        return self.U.clip(u[min(max(j, 0), len(u) - 1)])

    def _solves(self) -> bool:
        """Whether the update brings a new input: it carries ``/controller/solve_time`` (a
        step without one — AMPC's estimator samples between re-plans — re-applies the plan
        already computed: no computation, the actuator is left as it is)."""
        info = getattr(self.cmd, "info", None)
        return info is None or "/controller/solve_time" in info

    def advance(self, u, until: float):
        t0, until = self.t, float(until)
        events: list = []
        cfg = self.cfg
        record = {"tau": None, "applied_at": None, "missed": False, "action": "none"}
        pieces: list[tuple[float, np.ndarray]] = [(t0, self.held)]  # (start, input)
        release = self._solves()
        if release and self.pending is not None:  # the previous update is late: its deadline is now
            t_arr, _, t_rel, tau_late = self.pending
            record["missed"], record["action"] = True, cfg.deadline
            what = {"hold": "dropped; the previous input is held",
                    "skip": f"applied late at t={t_arr:.4g}s; this update is skipped",
                    "shifted_plan": "dropped; the previous plan, shifted, is applied"}[cfg.deadline]
            events.append(("warning", f"t={t0:.4g}s: deadline miss: the update of t={t_rel:.4g}s "
                                      f"took τ={tau_late:.4g}s; its input is {what}"))
            if cfg.deadline == "skip":
                release = False  # the processor is busy: this update is dropped
            else:
                self.pending = None
                shifted = self._shifted(t0) if cfg.deadline == "shifted_plan" else None
                if shifted is not None:
                    pieces = [(t0, shifted)]
        if release:
            solve_time = self._solve_time(events) if isinstance(cfg, MeasuredDelayConfig) else 0.0
            tau = float(cfg.draw(self.rng, solve_time))
            record["tau"] = tau
            if record["action"] == "none":
                record["action"] = "on_time"
            self.pending = (t0 + max(tau, 0.0), np.asarray(u, float), t0, tau)
            self._pending_plan = self._plan_of(self.cmd) if cfg.deadline == "shifted_plan" else None
        if self.pending is not None and self.pending[0] < until - TINY:  # the input arrives
            t_arr, u_new = self.pending[0], self.pending[1]
            if t_arr <= t0 + TINY:
                pieces = [(t0, u_new)]
            else:
                pieces = [*pieces, (t_arr, u_new)]
            record["applied_at"] = max(t_arr, t0)
            self.pending = None
            if cfg.deadline == "shifted_plan":
                self.plan = self._pending_plan
        return self._run(pieces, until, events, record)

    def _run(self, pieces, until: float, events: list, record: dict):
        infos, applied = [], []
        for i, (start, ui) in enumerate(pieces):
            end = pieces[i + 1][0] if i + 1 < len(pieces) else until
            y, info = self.inner.advance(ui, end)
            infos.append(info)
            applied.append(np.asarray(info["u_applied"], float))
            if len(info["segment"][0]) < 2 and end > start:  # stopped inside: nothing past it
                break
        last = infos[-1]
        self.t = float(until)
        self.held = applied[-1]
        out = dict(last)
        out["u_applied"] = applied[-1]
        ts = np.concatenate([np.asarray(inf["segment"][0], float) for inf in infos])
        xs = np.concatenate([np.asarray(inf["segment"][1], float) for inf in infos])
        out["segment"] = (ts, xs)
        if all("segment_xdot" in inf for inf in infos):  # the true rate, piece by piece
            out["segment_xdot"] = np.concatenate([np.asarray(inf["segment_xdot"], float) for inf in infos])
        else:
            out.pop("segment_xdot", None)
        out["events"] = [*events, *(e for inf in infos for e in inf.get("events", []))]
        if getattr(self.inner, "delta_is_interval_mismatch", False) and len(infos) > 1:
            # the model's mismatch over the whole period, (x_{k+1} − x_k − Σ T_j u_j)/T
            starts = [p[0] for p in pieces[:len(infos)]] + [until]
            moved = sum((b - a) * uj for a, b, uj in zip(starts[:-1], starts[1:], applied))
            T = until - pieces[0][0]
            out["delta"] = (xs[-1] - xs[0] - moved) / T
        record["t_switch"] = [float(p[0]) for p in pieces[:len(infos)]]
        record["u_pieces"] = [a for a in applied]
        out["interval_topics"] = {**last.get("interval_topics", {}), "/plant/delay": record}
        return y, out

    def close(self):
        return self.inner.close()

    def __getattr__(self, name):  # abort(), report, …: the wrapped backend's own
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)
