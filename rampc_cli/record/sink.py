"""Sinks: where the runner's signals go (docs/conventions.md "Contracts").

The runner fans every message out to all sinks. A message is one JSON-able dict
published on a topic at simulated time ``t`` (seconds) and controller step ``step``.
Topics form one hierarchy shared by MCAP channels and Rerun entity paths:

    /plant/y              {"y": [n]}            measurement y = x + ω the controller sees
    /plant/u              {"u": [m]}            input applied (zero-order hold until next step;
                                                with a computation delay: the input on the
                                                actuator at the end of the interval)
    /plant/delay          {"tau", "applied_at", "missed", "action", "t_switch": [p], "u_pieces": [[m]]*p}
                                                backend.compute_delay only (backends/delay.py)
    /truth/x              {"x": [n]}            true state at the step (sim only)
    /truth/delta          {"delta": [n]}        true Δ(t, x) at the step (sim only)
    /truth/noise          {"omega": [n]}        measurement noise ω
    /truth/segment        {"t": [k], "x": [[n]]*k}  dense true trajectory over the held interval
    /controller/cost      {"cost": float}
    /controller/solve_time {"solve_time": float}  seconds, wall clock
    /controller/status    {"status": str, "success": bool, "iterations": int, "path": str}
    /controller/prediction {"t": [N+1], "x": [[n]]*(N+1), "u": [[m]]*N}
    /controller/event     {"level": "info"|"warning"|"error", "message": str}

Every message also carries ``"t"`` (float seconds) and ``"step"`` (int), except that in
``/truth/segment`` and ``/controller/prediction`` the ``t`` field is the time grid and the
message time is the start of the segment.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import orjson


def to_json_default(obj):
    """orjson fallback: non-contiguous numpy arrays and numpy scalars."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"cannot log a {type(obj).__name__}")


def dumps(msg: dict) -> bytes:
    """The one JSON encoder of every message (numpy arrays welcome)."""
    return orjson.dumps(msg, option=orjson.OPT_SERIALIZE_NUMPY, default=to_json_default)


@dataclass
class SignalInfo:
    """Names and unit of one vector signal (metadata written once)."""

    names: list[str]
    unit: str = ""
    description: str = ""


@dataclass
class RunMeta:
    run_id: str
    scenario_name: str
    run_dir: Path
    scenario: dict[str, Any]  # the fully resolved scenario, JSON-able
    versions: dict[str, str] = field(default_factory=dict)
    # topic -> field -> SignalInfo (e.g. "/plant/y" -> "y" -> names x1, x2)
    signals: dict[str, dict[str, SignalInfo]] = field(default_factory=dict)


class Sink(Protocol):
    """Where messages go: ``open(meta)`` once, ``write`` per message (JSON-able dict, or numpy
    arrays inside it), ``close()`` once, always — also after a failure (the record is finished)."""

    def open(self, meta: RunMeta) -> None: ...

    def write(self, topic: str, t: float, step: int, data: dict[str, Any]) -> None: ...

    def close(self) -> None: ...


class NullSink:
    """Discards everything (benchmarks measure the loop without logging against it)."""

    def open(self, meta: RunMeta) -> None:
        pass

    def write(self, topic: str, t: float, step: int, data: dict[str, Any]) -> None:
        pass

    def close(self) -> None:
        pass


class Fanout:
    """Send every message to several sinks; close all of them even if one fails."""

    def __init__(self, sinks: list[Sink]):
        self.sinks = list(sinks)
        if len(self.sinks) == 1:  # a sweep point's one sink: its messages go straight to it
            self.write = self.sinks[0].write

    def open(self, meta: RunMeta) -> None:
        for s in self.sinks:
            s.open(meta)

    def write(self, topic: str, t: float, step: int, data: dict[str, Any]) -> None:
        for s in self.sinks:
            s.write(topic, t, step, data)

    def close(self) -> None:
        errors = []
        for s in self.sinks:
            try:
                s.close()
            except Exception as exc:  # noqa: BLE001 - finalise the others first
                errors.append(exc)
        if errors:
            raise errors[0]


# The sink catalogue: kind -> (module, class). A sink is built from a JSON-able spec (its
# constructor's keyword arguments), so the same spec serves the runner (inline sinks) and the
# logger process (which receives the specs over its pipe). ``warn`` is passed to sinks whose
# constructor takes it. Each class also has the static methods ``example_spec(directory)``
# and ``read_series(spec, topic, key) -> (t, values)`` (tests/test_conformance.py).
SINKS: dict[str, tuple[str, str]] = {
    "mcap": ("rampc_cli.record.mcap_sink", "McapSink"),
    "rerun": ("rampc_cli.record.rerun_sink", "RerunSink"),
}


def make_sink(kind: str, spec: dict[str, Any], warn=None) -> Sink:
    """Build the sink ``kind`` of :data:`SINKS` from its spec."""
    import importlib
    import inspect

    module, name = SINKS[kind]
    cls = getattr(importlib.import_module(module), name)
    kwargs = dict(spec)
    if warn is not None and "warn" in inspect.signature(cls).parameters:
        kwargs["warn"] = warn
    return cls(**kwargs)
