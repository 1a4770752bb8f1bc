"""The closed loop (docs/conventions.md "Contracts"): measure → controller.step → backend.advance, logged.

::

    y, info = backend.reset(seed)
    while t < duration:
        cmd = controller.step(t, y)               # u, t_next, internals
        y, info = backend.advance(cmd.u, until=min(cmd.t_next, duration))
        log(cmd.info)                             # after u is applied (during the wait, on hardware)

The controller sees only ``y``; the truth in ``info`` (:class:`rampc_cli.interfaces.StepInfo`)
goes to the sinks. A backend may add
signals of its own: ``info["topics"]`` ({topic: message}, the state at the sample time) is
written with ``/truth/x`` (and once more for the state the loop ends in),
``info["interval_topics"]`` (about the held interval) with ``/plant/u``. A backend that sets
``info["done"]`` (e.g. a stop rule; ``info["done_reason"]`` says why) ends the run early:
an event records it and the run is ``completed`` with ``ending: stop_rule``. SIGINT/SIGTERM
end the loop after the current step; the run is marked ``interrupted`` (a second signal
during shutdown is recorded, not obeyed). Any exception marks it ``failed`` with the error in
the manifest; a hardware fault ``aborted_safe`` (safe stop confirmed on every servo) or
``failed``. The manifest is marked before the record is closed; the MCAP is finalised either
way and ``metrics.json`` computed from it.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from rampc_cli.guarantees.check import check_record
from rampc_cli.guarantees.monitors import Monitors
from rampc_cli.interfaces import Backend, Controller, Plant
from rampc_cli.record.logger import LoggerClient
from rampc_cli.record.rundir import RunDir, git_commit, utc_now, versions
from rampc_cli.record.sink import Fanout, RunMeta, SignalInfo, make_sink
from rampc_cli.runner.guard import FallbackGuard
from rampc_cli.scenario import Scenario


@dataclass
class RunOutcome:
    run_dir: RunDir
    status: str
    metrics: dict
    error: str | None = None
    wall_time: float = 0.0
    rerun_destination: str | None = None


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


@dataclass
class Components:
    plant: Plant
    controller: Controller
    backend: Backend


def build(scn: Scenario, plant=None) -> Components:
    """The plant, controller and backend of a scenario; nothing random is drawn yet (every
    random source is seeded by ``reset(seed)``, see :func:`closed_loop`)."""
    from rampc_cli.backends.disturbances import build_disturbance
    from rampc_cli.backends.noisy import NoisyBackend

    plant = plant or scn.plant.build()
    noise, n = scn.noise, plant.n  # reseeded by backend.reset(seed) (NoisyBackend)
    backend = NoisyBackend(scn.backend.build(plant, build_disturbance(scn.disturbance, plant.n),
                                             scn.plant.x0), lambda rng: noise.build(n, rng))
    controller = scn.controller.build(plant)
    return Components(plant, controller, backend)


def signal_info(plant) -> dict[str, dict[str, SignalInfo]]:
    xs = SignalInfo(plant.state_names, ",".join(plant.state_units))
    return {
        "/plant/y": {"y": SignalInfo([f"{n} measured" for n in plant.state_names], xs.unit,
                                     "measurement y = x + ω")},
        "/plant/u": {"u": SignalInfo(plant.input_names, ",".join(plant.input_units), "applied input")},
        "/truth/x": {"x": SignalInfo(plant.state_names, xs.unit, "true state")},
        "/truth/delta": {"delta": SignalInfo([f"Δ{i + 1}" for i in range(plant.n)], "", "true Δ(t, x)")},
        "/truth/noise": {"omega": SignalInfo([f"ω{i + 1}" for i in range(plant.n)], xs.unit, "noise ω")},
        "/controller/cost": {"cost": SignalInfo(["J*"], "", "optimal cost of the update")},
        "/controller/solve_time": {"solve_time": SignalInfo(["solve"], "s", "solver wall time")},
    }


def process_age() -> float:
    """Seconds since this process started: on Linux the kernel's start time of the process
    (``/proc/self/stat``, clock ticks since boot) against ``CLOCK_BOOTTIME``, the same clock,
    10 ms resolution. (``psutil``'s ``create_time`` adds the boot time that ``/proc/stat``
    rounds down to a whole second, so its ages come out too long by up to 1 s, the same
    amount for every process since boot.) Elsewhere psutil; NaN if neither works."""
    try:
        with open("/proc/self/stat", "rb") as fh:
            fields = fh.read().rsplit(b")", 1)[1].split()  # after the command name
        start = int(fields[19]) / os.sysconf("SC_CLK_TCK")  # field 22, starttime
        return time.clock_gettime(time.CLOCK_BOOTTIME) - start
    except (OSError, ValueError, IndexError, AttributeError):
        pass
    try:
        import psutil

        return time.time() - psutil.Process().create_time()
    except Exception:  # noqa: BLE001 - a nicety for the manifest, never fatal
        return float("nan")


def closed_loop(scn: Scenario, comp: Components, sink, stop: StopFlag, progress=None,
                on_first_update=None) -> int:
    """Run the loop to ``scn.duration`` (or a stop signal); return the number of steps.

    Messages carry numpy arrays as they are: the sinks encode them (orjson, no copies)."""
    ctrl, backend = comp.controller, comp.backend
    flush = None
    if hasattr(backend, "set_idle"):  # a wall-clock backend: log while it waits (log_update)
        sink = QueuedWrites(sink)
        flush = sink.flush
    log_prediction = scn.logging.prediction
    duration = scn.duration
    ctrl.reset(scn.seed)
    y, info = backend.reset(scn.seed)
    monitor = Monitors(scn, getattr(comp, "plant", None), ctrl)  # rampc_cli.guarantees.monitors: bounds vs truth
    t, k = 0.0, 0
    if hasattr(backend, "set_stop"):  # honoured inside long integrations, not only between steps
        backend.set_stop(lambda: stop.signal is not None)
    pending = []  # the update applied last whose signals are not logged yet: (info, t, k)

    def log_update():
        """Log the pending update's signals (once), and on a wall-clock backend everything
        queued since its last wait: it calls this while it waits for the deadline
        (``set_idle``), so no input and no measurement waits on the logging; otherwise the
        loop calls it right after ``advance``."""
        while pending:
            info_k, t_k, k_k = pending.pop()
            for topic, data in info_k.items():
                if topic != "/controller/prediction" or log_prediction:
                    sink.write(topic, t_k, k_k, data)
        if flush is not None:
            flush()

    if hasattr(backend, "set_idle"):
        backend.set_idle(log_update)
    guard = FallbackGuard()
    note_update = getattr(backend, "note_update", None)  # optional: a backend that models delay
    try:  # whatever ends the loop, the applied update and everything queued are logged
        while t < duration - 1e-9 and stop.signal is None:
            sink.write("/plant/y", t, k, {"y": y})
            sink.write("/truth/x", t, k, {"x": info["x"]})
            sink.write("/truth/delta", t, k, {"delta": info["delta"]})
            sink.write("/truth/noise", t, k, {"omega": info["omega"]})
            for topic, data in info.get("topics", {}).items():
                sink.write(topic, t, k, data)
            cmd = ctrl.step(t, y)
            if k == 0 and on_first_update is not None:
                on_first_update()
            before = info
            pending.append((cmd.info, t, k))  # logged after u is applied (log_update)
            guard.check(t, cmd.info)
            t_next = min(cmd.t_next, duration)
            if not t_next > t:
                raise RuntimeError(f"controller asked for t_next={cmd.t_next} ≤ t={t}")
            if note_update is not None:  # e.g. backends.delay: the update's solve time, its plan
                note_update(cmd)
            y, info = backend.advance(cmd.u, until=t_next)
            log_update()
            for level, message in cmd.events + info.get("events", []):
                sink.write("/controller/event", t, k, {"level": level, "message": message})
            sink.write("/plant/u", t, k, {"u": info["u_applied"]})
            ts, xs = info["segment"]
            sink.write("/truth/segment", t, k, {"t": ts, "x": xs})
            for topic, data in info.get("interval_topics", {}).items():
                sink.write(topic, t, k, data)
            for topic, data in monitor.update(t, t_next, cmd, before, info):
                sink.write(topic, t, k, data)
            if progress is not None:
                progress(t_next)
            t, k = t_next, k + 1
            if info.get("done"):
                reason = info.get("done_reason") or "the backend reported done"
                sink.write("/controller/event", t, k,
                           {"level": "info", "message": f"{reason} at t={t:.3f} s: the run ends early"})
                break
        for topic, data in info.get("topics", {}).items():  # the state the loop ended in
            sink.write(topic, t, k, data)
    finally:
        log_update()
    return k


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


def make_sinks(scn: Scenario, rd: RunDir, rerun: str, logger: str, warn, log: str = "full") -> list:
    """``logger="process"``: the sinks live in a logger process (the loop never waits on
    them); ``"inline"``: in this process (cheaper start, for sweeps of short runs).
    ``log="summary"``: no MCAP; the record is kept in memory for the metrics only."""
    if log == "summary":
        from rampc_cli.record.memory_sink import MemorySink

        return [MemorySink()]
    specs = [("mcap", {"path": str(rd.mcap), "flush_interval": scn.logging.flush_interval,
                       "compression": scn.logging.compression})]
    if rerun != "off":
        specs.append(("rerun", {"mode": rerun, "rrd_path": str(rd.rrd)}))
    if logger == "inline":
        return [make_sink(kind, spec, warn=warn) for kind, spec in specs]
    return [LoggerClient(specs, flush_interval=min(0.05, scn.logging.flush_interval))]


def execute(scn: Scenario, out: Path, *, rerun: str = "auto", show_progress: bool = False,
            source: str | None = None, argv: list[str] | None = None, warn=None,
            run_dir: Path | None = None, logger: str = "process", labels: dict | None = None,
            log: str = "full") -> RunOutcome:
    """Create the run directory (or use ``run_dir``), run the loop with MCAP (+ Rerun)
    logging, finalise it. How the run ended is :func:`run_ending`. ``labels`` (``name``,
    ``tags``, ``note``) go into the manifest, for the run index. ``log="summary"``
    (sweeps): no MCAP, the metrics computed from the record kept in memory (the same
    numbers, :mod:`rampc_cli.record.memory_sink`); manifest and metrics are written.
    SIGINT/SIGTERM are handled from before the run directory is made: from then on the run
    ends ``interrupted`` whatever phase is running (:class:`StopFlag`)."""
    stop = StopFlag()  # raises from when the run directory exists (``starting``)
    restore = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            restore[sig] = signal.signal(sig, stop)
    try:  # the handlers stay until the manifest is final (a 2nd Ctrl-C cannot cut it short)
        return _execute(scn, out, stop, rerun=rerun, show_progress=show_progress, source=source,
                        argv=argv, warn=warn, run_dir=run_dir, logger=logger, labels=labels,
                        log=log)
    finally:
        for sig, handler in restore.items():
            signal.signal(sig, handler)


def _execute(scn: Scenario, out: Path, stop: StopFlag, *, rerun, show_progress, source, argv,
             warn, run_dir, logger, labels, log) -> RunOutcome:
    warn = warn or (lambda msg: print(f"warning: {msg}", file=sys.stderr))
    # the manifest's package versions and git commit (cached per process) are looked up
    # while the run directory is made and the logger process starts
    facts = threading.Thread(target=lambda: (versions(), git_commit()), daemon=True)
    facts.start()
    rd = RunDir.at(run_dir) if run_dir is not None else RunDir.create(out, scn.name)
    stop.starting = True
    # the logger process starts up while the run is prepared and built (start-up to the
    # first update); a failure to start surfaces when it is opened, inside the run
    early = []
    try:
        if stop.signal:  # it came while the directory was made
            raise StartupInterrupted(stop.signal)
        early += make_sinks(scn, rd, rerun, logger, warn) if logger == "process" and log == "full" else []
        for sink in early:
            try:
                sink.start()
            except OSError:
                pass
        resolved = scn.resolved()
        rd.write_scenario(resolved)
        facts.join()
        manifest = rd.start_manifest(scn.name, source, argv, labels)
        manifest["check"] = check_record(scn)  # rampc_cli.guarantees: what the controller can promise
    except BaseException as exc:
        stop.starting = False
        for sink in early:  # never opened: the child just exits
            sink.close()
        if not isinstance(exc, StartupInterrupted):
            raise
        manifest = rd.read_manifest() if rd.manifest_path.exists() else rd.start_manifest(scn.name, source, argv, labels)
        manifest.update(status="interrupted", ending="interrupted", error=None, interrupted_by=stop.signal,
                        steps=0, t_end=0.0, duration_planned=scn.duration, ended=utc_now())
        rd.write_json(rd.manifest_path, manifest)
        return RunOutcome(rd, "interrupted", {})
    t_wall = time.perf_counter()
    status, error, steps, bar, rerun_dest = "failed", None, 0, None, None
    sinks, reached, hw = [], [0.0], None
    try:
        try:
            sinks += early or make_sinks(scn, rd, rerun, logger, warn, log)
            plant = scn.plant.build()
            fan = Fanout(sinks)
            fan.open(RunMeta(rd.run_id, scn.name, rd.path, resolved, manifest["versions"],
                             signal_info(plant)))
            comp = build(scn, plant)  # while a logger process starts up
            for sink in sinks:
                if hasattr(sink, "wait_ready"):
                    sink.wait_ready()
            stop.starting = False  # the loop takes over: a signal now ends it after the step
            if show_progress:
                from tqdm import tqdm

                bar = tqdm(total=scn.duration, unit="s", desc=scn.name, delay=0.5, leave=False,
                           bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s sim [{elapsed}<{remaining}]")

            def progress(t):
                reached[0] = t  # the simulated time actually run
                if bar is not None:
                    bar.n = t
                    bar.refresh() if bar.n >= bar.total else bar.update(0)

            try:
                def first_update():
                    manifest["startup_s"] = round(process_age(), 4)

                steps = closed_loop(scn, comp, fan, stop, progress, first_update)
                if stop.signal:
                    fan.write("/controller/event", reached[0], steps,
                              {"level": "warning", "message": f"run interrupted by {stop.signal}"})
            except Exception as exc:  # noqa: BLE001 - a failed run is an expected, logged event
                error = f"{type(exc).__name__}: {exc}"
                fan.write("/controller/event", reached[0], steps, {"level": "error", "message": error})
                (rd.path / "error.txt").write_text(traceback.format_exc())
            finally:
                hw = close_backend(comp.backend, failed=error is not None)
            status, ending = run_ending(scn, error, stop, reached[0], hw)
            if hw is not None:
                error = record_hardware_exit(fan, hw, reached[0], steps, error)
        except StartupInterrupted:  # while the components were built: no loop ran
            status, ending = run_ending(scn, error, stop, reached[0], hw)
        except Exception as exc:  # noqa: BLE001 - building failed: no loop ran
            stop.starting = False
            error = error or f"{type(exc).__name__}: {exc}"
            (rd.path / "error.txt").write_text(traceback.format_exc())
            status, ending = run_ending(scn, error, stop, reached[0], hw)
        # mark first, then close: a kill while the record is closed leaves the right status
        manifest.update(status=status, ending=ending, error=error, interrupted_by=stop.signal,
                        steps=steps, t_end=round(reached[0], 9), duration_planned=scn.duration)
        if hw is not None:
            manifest["hardware"] = hw
        rd.write_json(rd.manifest_path, manifest)
        if bar is not None:
            bar.close()
        try:
            Fanout(sinks).close()
        except Exception as exc:  # noqa: BLE001 - the record failed: say so, keep the rest
            error = error or f"logging failed: {exc}"
            status = ending = "failed"
        for sink in sinks:
            report = getattr(sink, "report", {})
            rerun_dest = report.get("rerun") or rerun_dest
            for w in report.get("warnings", []):
                warn(w)
        metrics = {}
        memory = [s.log() for s in sinks if hasattr(s, "log")]
        if memory:
            from rampc_cli.analysis.metrics import compute_metrics

            manifest["log"] = "summary"  # no log.mcap: the metrics are the record
            if memory[0].messages:
                metrics = compute_metrics(memory[0])
            rd.write_json(rd.metrics_path, metrics)
        elif rd.mcap.exists():
            from rampc_cli.analysis.metrics import compute_metrics  # after the loop: start-up
            from rampc_cli.record.mcap_read import read_mcap

            log = read_mcap(rd.mcap)
            if log.messages:
                metrics = compute_metrics(log)
            rd.write_json(rd.metrics_path, metrics)
        wall = time.perf_counter() - t_wall
        manifest.update(status=status, ending=ending, ended=utc_now(), wall_time_s=round(wall, 4),
                        error=error, rerun=rerun_dest)
        if stop.later:
            manifest["signals_during_shutdown"] = stop.later
        rd.write_json(rd.manifest_path, manifest)
    finally:
        stop.starting = False
    return RunOutcome(rd, status, metrics, error, wall, rerun_dest)


# --- how a run ended ---------------------------------------------------------------------

ENDINGS = ("completed", "stop_rule", "interrupted", "failed", "aborted_safe")


def run_ending(scn: Scenario, error, stop: StopFlag, t_reached: float, hw: dict | None):
    """``(status, ending)``. ``ending`` is one of :data:`ENDINGS`; ``status`` is the same
    except that a run ended by the plant's stop rule has status ``completed`` (it finished
    its experiment). A hardware fault (``hw["fault"]``, from the backend's exit report)
    ends ``aborted_safe`` when every servo confirmed the safe stop, else ``failed``."""
    fault = (hw or {}).get("fault")
    if fault:
        status = "aborted_safe" if hw.get("safe") else "failed"
    elif error:
        status = "failed"
    elif stop.signal:
        status = "interrupted"
    else:
        status = "completed"
    ending = "stop_rule" if status == "completed" and t_reached < scn.duration - 1e-9 else status
    return status, ending


def close_backend(backend, failed: bool) -> dict | None:
    """Close the backend (``abort()`` after a failure, when it has one: a hardware backend
    then makes the arm safe without moving it). Returns its exit report, if it gives one."""
    closer = getattr(backend, "abort", None) if failed else None
    report = (closer or backend.close)()
    return report if isinstance(report, dict) else None


def record_hardware_exit(sink, hw: dict, t: float, k: int, error: str | None) -> str | None:
    """Log a hardware backend's exit report: ``/hardware/safe_stop`` (per servo: torque,
    hardware error, result), ``/hardware/fault`` and a ``/controller/event``; return the
    run's error (the fault, when it happened at the exit)."""
    servos = hw.get("servos") or {}
    ids = sorted(servos)
    sink.write("/hardware/safe_stop", t, k, {
        "ids": ids, "torque": [-1 if servos[i]["torque"] is None else servos[i]["torque"] for i in ids],
        "hw_error": [-1 if servos[i]["hw_error"] is None else servos[i]["hw_error"] for i in ids],
        "result": [servos[i]["result"] for i in ids], "safe": bool(hw.get("safe")),
        "message": hw.get("exit") or ""})
    fault = hw.get("fault")
    if fault:
        sink.write("/hardware/fault", t, k, {"message": fault})
        if error is None:
            error = f"HardwareError: {fault}; safe stop: {hw.get('exit')}"
            sink.write("/controller/event", t, k, {"level": "error", "message": error})
    level = "info" if hw.get("safe") else "error"
    sink.write("/controller/event", t, k, {"level": level, "message": f"arm: {hw.get('exit')}"})
    return error
