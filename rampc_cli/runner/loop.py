"""The closed loop (docs/conventions.md "Contracts"): measure → controller.step → backend.advance, logged.

::

    y, info = backend.reset(seed)
    while t < duration:
        cmd = controller.step(t, y)               # u, t_next, internals
        y, info = backend.advance(cmd.u, until=min(cmd.t_next, duration))
        log(cmd.info)                             # after u is applied (during the wait, on hardware)

The controller sees only ``y``; the truth in ``info`` (:class:`rampc_cli.interfaces.StepInfo`)
goes to the sinks. A backend may add signals of its own: ``info["topics"]`` ({topic:
message}, the state at the sample time) is written with ``/truth/x`` (and once more for the
state the loop ends in), ``info["interval_topics"]`` (about the held interval) with
``/plant/u``. A backend that sets ``info["done"]`` (e.g. a stop rule; ``info["done_reason"]``
says why) ends the loop early. SIGINT/SIGTERM (:class:`StopFlag`) end it after the current
step. What a backend declares (:class:`~rampc_cli.interfaces.StoppableBackend`,
:class:`~rampc_cli.interfaces.WallClockBackend`, :class:`~rampc_cli.interfaces.UpdateAwareBackend`)
is checked once, when the loop is wired.
"""

from __future__ import annotations

import signal

from rampc_cli.guarantees.monitors import Monitors
from rampc_cli.interfaces import StoppableBackend, UpdateAwareBackend, WallClockBackend
from rampc_cli.runner.guard import FallbackGuard


class StartupInterrupted(BaseException):
    """SIGINT/SIGTERM before the loop took over (:class:`StopFlag` ``starting``): start-up
    stops at once and the run ends ``interrupted``."""


class StopFlag:
    """Set by SIGINT/SIGTERM; the loop checks it once per step. It stays installed until the
    manifest is final, so a second signal during shutdown is recorded (``later``), never
    raised: the run's record is always finished. While ``starting`` (from before the run
    directory exists until the components are built) the first signal also raises
    :class:`StartupInterrupted`, so a long start-up phase does not run on."""

    def __init__(self, starting: bool = False):
        self.signal: str | None = None
        self.later: list[str] = []  # signals after the first (during shutdown)
        self.starting = starting

    def __call__(self, signum, frame):
        name = signal.Signals(signum).name
        if self.signal is None:
            self.signal = name
            if self.starting:
                self.starting = False
                raise StartupInterrupted(name)
        else:
            self.later.append(name)


class QueuedWrites:
    """A sink's writes queued until :meth:`flush` (the messages are the loop's own, never
    changed after they are written): on a wall-clock backend the loop's logging is done
    while the backend waits for its deadline. Whatever is queued when the loop raises is
    flushed by :func:`closed_loop`'s ``finally``."""

    def __init__(self, sink):
        self.sink, self.queue = sink, []

    def write(self, topic, t, step, data) -> None:
        self.queue.append((topic, t, step, data))

    def flush(self) -> None:
        queue, self.queue = self.queue, []
        for message in queue:
            self.sink.write(*message)


class PendingUpdate:
    """The update applied last whose signals are not logged yet. Calling it logs them
    (once), and on a wall-clock backend everything queued since its last wait: the backend
    calls it while it waits for the deadline (``set_idle``), so no input and no measurement
    waits on the logging; otherwise the loop calls it right after ``advance``."""

    def __init__(self, sink, log_prediction: bool, flush=None):
        self.sink, self.log_prediction, self.flush = sink, log_prediction, flush
        self.pending = []  # (info, t, k)

    def add(self, info, t: float, k: int) -> None:
        self.pending.append((info, t, k))

    def __call__(self) -> None:
        while self.pending:
            info_k, t_k, k_k = self.pending.pop()
            for topic, data in info_k.items():
                if topic != "/controller/prediction" or self.log_prediction:
                    self.sink.write(topic, t_k, k_k, data)
        if self.flush is not None:
            self.flush()


def wire(scn, comp, sink, stop: StopFlag):
    """Reset controller and backend, hook up what the backend declares, once per run:
    ``(sink, update, monitor, y, info)``. A wall-clock backend gets the loop's logging as its
    idle work (the sink's writes are queued until then); a stoppable one the stop check."""
    backend = comp.backend
    wall_clock = isinstance(backend, WallClockBackend)
    if wall_clock:
        sink = QueuedWrites(sink)
    update = PendingUpdate(sink, scn.logging.prediction, sink.flush if wall_clock else None)
    comp.controller.reset(scn.seed)
    y, info = backend.reset(scn.seed)
    monitor = Monitors(scn, comp.plant, comp.controller)  # rampc_cli.guarantees.monitors: bounds vs truth (or y)
    if isinstance(backend, StoppableBackend):  # honoured inside long integrations, not only between steps
        backend.set_stop(lambda: stop.signal is not None)
    if wall_clock:
        backend.set_idle(update)
    return sink, update, monitor, y, info


def update_hook(backend):
    """What is told each update before its ``advance``: ``note_update`` of a backend that
    declares it (:class:`~rampc_cli.interfaces.UpdateAwareBackend`: a computation delay reads
    the update's solve time and plan), else nothing."""
    return backend.note_update if isinstance(backend, UpdateAwareBackend) else lambda cmd: None


def closed_loop(scn, comp, sink, stop: StopFlag, progress=None, on_first_update=None) -> int:
    """Run the loop to ``scn.duration`` (or a stop signal); return the number of steps.

    Messages carry numpy arrays as they are: the sinks encode them (orjson, no copies)."""
    ctrl, backend, duration = comp.controller, comp.backend, scn.duration
    sink, update, monitor, y, info = wire(scn, comp, sink, stop)
    guard = FallbackGuard()
    note_update = update_hook(backend)
    t, k = 0.0, 0
    try:  # whatever ends the loop, the applied update and everything queued are logged
        while t < duration - 1e-9 and stop.signal is None:
            log_sample(sink, t, k, y, info)
            cmd = ctrl.step(t, y)
            if k == 0 and on_first_update is not None:
                on_first_update()
            before, y_before = info, y
            update.add(cmd.info, t, k)  # logged after u is applied
            guard.check(t, cmd.info)
            t_next = min(cmd.t_next, duration)
            if not t_next > t:
                raise RuntimeError(f"controller asked for t_next={cmd.t_next} ≤ t={t}")
            note_update(cmd)
            y, info = backend.advance(cmd.u, until=t_next)
            update()
            log_interval(sink, t, k, cmd, info)
            log_topics(sink, t, k, monitor.update(t, t_next, cmd, before, info, y_before, y))
            if progress is not None:
                progress(t_next)
            t, k = t_next, k + 1
            if info.get("done"):
                log_early_end(sink, t, k, info)
                break
        log_topics(sink, t, k, info.get("topics", {}).items())  # the state the loop ended in
    finally:
        update()
    return k


def log_topics(sink, t: float, k: int, items) -> None:
    for topic, data in items:
        sink.write(topic, t, k, data)


def log_sample(sink, t: float, k: int, y, info) -> None:
    """The measurement and the truth at the sample time (and the backend's ``topics``)."""
    sink.write("/plant/y", t, k, {"y": y})
    sink.write("/truth/x", t, k, {"x": info["x"]})
    sink.write("/truth/delta", t, k, {"delta": info["delta"]})
    sink.write("/truth/noise", t, k, {"omega": info["omega"]})
    log_topics(sink, t, k, info.get("topics", {}).items())


def log_interval(sink, t: float, k: int, cmd, info) -> None:
    """The held interval: events, the applied input, the dense truth, the backend's
    ``interval_topics``; stamped with the interval's start."""
    for level, message in cmd.events + info.get("events", []):
        sink.write("/controller/event", t, k, {"level": level, "message": message})
    sink.write("/plant/u", t, k, {"u": info["u_applied"]})
    ts, xs = info["segment"]
    sink.write("/truth/segment", t, k, {"t": ts, "x": xs})
    log_topics(sink, t, k, info.get("interval_topics", {}).items())


def log_early_end(sink, t: float, k: int, info) -> None:
    reason = info.get("done_reason") or "the backend reported done"
    sink.write("/controller/event", t, k,
               {"level": "info", "message": f"{reason} at t={t:.3f} s: the run ends early"})
