"""One run, in phases: prepare → open the sinks (and build the parts) → loop → close → finalise.

- **prepare**: the run directory, the resolved scenario, the manifest (with
  :func:`~rampc_cli.guarantees.check.check_record`: what the controller can promise); a
  logger process starts meanwhile;
- **open**: the sinks opened with the signals' metadata, plant, controller and backend
  built while the logger process starts up (:func:`~rampc_cli.runner.components.build`);
- **loop**: :func:`~rampc_cli.runner.loop.closed_loop`; whatever ends it, the backend is
  closed (``abort()`` after a failure) and a hardware backend's exit report logged;
- **close**: the manifest marked first, then the record closed (a kill meanwhile leaves
  the right status);
- **finalise**: ``metrics.json`` from the MCAP alone, the final manifest.

SIGINT/SIGTERM end the loop after the current step; the run is marked ``interrupted`` (a
second signal during shutdown is recorded, not obeyed). A backend that reports ``done``
(a stop rule) ends it early: ``completed`` with ``ending: stop_rule``. Any exception marks it
``failed`` with the error in the manifest and the traceback in ``error.txt``; a hardware
fault ``aborted_safe`` (safe stop confirmed on every servo) or ``failed``
(:func:`~rampc_cli.runner.ending.run_ending`).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from rampc_cli.guarantees.check import check_record
from rampc_cli.guarantees.monitors import backend_knows, run_verdict
from rampc_cli.interfaces import RecordSink
from rampc_cli.record.rundir import RunDir, git_commit, utc_now, versions
from rampc_cli.record.sink import Fanout, RunMeta
from rampc_cli.runner.components import build
from rampc_cli.runner.ending import close_backend, record_hardware_exit, run_ending
from rampc_cli.runner.loop import StartupInterrupted, StopFlag, closed_loop
from rampc_cli.runner.sinks import make_sinks, processes, reports, signal_info, start
from rampc_cli.scenario import Scenario


@dataclass
class RunOutcome:
    run_dir: RunDir
    status: str
    metrics: dict
    error: str | None = None
    wall_time: float = 0.0
    rerun_destination: str | None = None


def execute(scn: Scenario, out: Path, *, rerun: str = "auto", show_progress: bool = False,
            source: str | None = None, argv: list[str] | None = None, warn=None,
            run_dir: Path | None = None, logger: str = "process", labels: dict | None = None,
            log: str = "full") -> RunOutcome:
    """Create the run directory (or use ``run_dir``), run the loop with MCAP (+ Rerun)
    logging, finalise it. How the run ended is :func:`~rampc_cli.runner.ending.run_ending`.
    ``labels`` (``name``, ``tags``, ``note``) go into the manifest, for the run index.
    ``log="summary"`` (sweeps): no MCAP, the metrics computed from the record kept in memory
    (the same numbers, :mod:`rampc_cli.record.memory_sink`); manifest and metrics are written.
    SIGINT/SIGTERM are handled from before the run directory is made: from then on the run
    ends ``interrupted`` whatever phase is running (:class:`~rampc_cli.runner.loop.StopFlag`)."""
    warn = warn or (lambda msg: print(f"warning: {msg}", file=sys.stderr))
    stop = StopFlag()  # raises from when the run directory exists (``starting``)
    with signals_to(stop):  # until the manifest is final (a 2nd Ctrl-C cannot cut it short)
        try:
            run = Run.prepare(scn, out, run_dir, rerun, logger, warn, source, argv, labels, stop, log)
            if isinstance(run, RunOutcome):  # interrupted while preparing
                return run
            run.start(show_progress)
            run.close()
            run.finalise()
        finally:
            stop.starting = False
    return RunOutcome(run.rd, run.status, run.metrics, run.error, run.wall, run.rerun_dest)


class Run:
    """One run's state through its phases (the module docstring); :func:`execute` calls them."""

    def __init__(self, scn: Scenario, rd: RunDir, manifest: dict, resolved: dict, early: list,
                 rerun: str, logger: str, warn, stop: StopFlag, log: str = "full"):
        self.scn, self.rd, self.manifest, self.resolved = scn, rd, manifest, resolved
        self.rerun, self.logger, self.warn, self.log = rerun, logger, warn, log
        self.early, self.sinks = early, []  # early: made (and started) while preparing
        self.t_wall = time.perf_counter()
        self.stop = stop
        self.progress = Progress()
        self.status, self.ending, self.error, self.steps = "failed", None, None, 0
        self.fan = self.comp = self.hw = self.rerun_dest = None
        self.metrics, self.wall = {}, 0.0

    @classmethod
    def prepare(cls, scn: Scenario, out: Path, run_dir: Path | None, rerun: str, logger: str, warn,
                source: str | None, argv: list[str] | None, labels: dict | None,
                stop: StopFlag, log: str = "full") -> Run | RunOutcome:
        """The run directory, the resolved scenario, the manifest; a logger process (made
        first) starts up meanwhile, and is closed again if preparing fails. A signal while
        preparing ends the run ``interrupted`` at once (the outcome is returned)."""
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
            start(processes(early))
            resolved = scn.resolved()
            rd.write_scenario(resolved)
            facts.join()
            manifest = rd.start_manifest(scn.name, source, argv, labels)
            manifest["check"] = check_record(scn)  # rampc_cli.guarantees: what the controller can promise
            manifest["monitors"] = backend_knows(scn)  # truth | measurement | None (no monitors)
        except BaseException as exc:
            stop.starting = False
            for sink in early:  # never opened: the child just exits
                sink.close()
            if not isinstance(exc, StartupInterrupted):
                raise
            return interrupted_at_start(scn, rd, stop, source, argv, labels)
        return cls(scn, rd, manifest, resolved, early, rerun, logger, warn, stop, log)

    def start(self, show_progress: bool) -> None:
        """Open, then loop; a failure before the loop (or in recording its end) is the
        run's error, a signal while the components are built ends it ``interrupted``."""
        try:
            self.open(show_progress)
            self.loop()
        except StartupInterrupted:  # while the components were built: no loop ran
            self.status, self.ending = run_ending(self.scn, self.error, self.stop, self.progress.reached, self.hw)
        except Exception as exc:  # noqa: BLE001 - building failed: no loop ran
            self.stop.starting = False
            self.failed(exc)

    def open(self, show_progress: bool) -> None:
        """Open the sinks; build plant, controller and backend while a logger process starts
        up, then wait until it is ready (the loop starts at full speed)."""
        scn, rd = self.scn, self.rd
        self.sinks += self.early or make_sinks(scn, rd, self.rerun, self.logger, self.warn, self.log)
        plant = scn.plant.build()
        self.fan = Fanout(self.sinks)
        self.fan.open(RunMeta(rd.run_id, scn.name, rd.path, self.resolved, self.manifest["versions"],
                              signal_info(plant)))
        self.comp = build(scn, plant)  # while a logger process starts up
        for sink in processes(self.sinks):
            sink.wait_ready()
        self.stop.starting = False  # the loop takes over: a signal now ends it after the step
        if show_progress:
            self.progress.show(scn)

    def loop(self) -> None:
        """The closed loop; whatever ends it, the backend is closed (aborted after a
        failure) and a hardware backend's exit report is logged."""
        fan, stop, progress = self.fan, self.stop, self.progress
        try:
            self.steps = closed_loop(self.scn, self.comp, fan, stop, progress, self.first_update)
            if stop.signal:
                fan.write("/controller/event", progress.reached, self.steps,
                          {"level": "warning", "message": f"run interrupted by {stop.signal}"})
        except Exception as exc:  # noqa: BLE001 - a failed run is an expected, logged event
            self.error = describe(exc)
            fan.write("/controller/event", progress.reached, self.steps, {"level": "error", "message": self.error})
            self.write_traceback()
        finally:
            self.hw = close_backend(self.comp.backend, failed=self.error is not None)
        self.status, self.ending = run_ending(self.scn, self.error, stop, progress.reached, self.hw)
        if self.hw is not None:
            self.error = record_hardware_exit(fan, self.hw, progress.reached, self.steps, self.error)

    def first_update(self) -> None:
        self.manifest["startup_s"] = round(process_age(), 4)

    def failed(self, exc: Exception) -> None:
        """Preparing the loop (or recording its end) failed: the first error is the run's."""
        self.error = self.error or describe(exc)
        self.write_traceback()
        self.status, self.ending = run_ending(self.scn, self.error, self.stop, self.progress.reached, self.hw)

    def write_traceback(self) -> None:
        (self.rd.path / "error.txt").write_text(traceback.format_exc())

    def close(self) -> None:
        """Mark the manifest first, then close the record: a kill while the record is closed
        leaves the right status. A record that fails to close fails the run."""
        self.manifest.update(status=self.status, ending=self.ending, error=self.error,
                             interrupted_by=self.stop.signal, steps=self.steps,
                             t_end=round(self.progress.reached, 9), duration_planned=self.scn.duration)
        if self.hw is not None:
            self.manifest["hardware"] = self.hw
        self.rd.write_json(self.rd.manifest_path, self.manifest)
        self.progress.close()
        try:
            Fanout(self.sinks).close()
        except Exception as exc:  # noqa: BLE001 - the record failed: say so, keep the rest
            self.error = self.error or f"logging failed: {exc}"
            self.status = self.ending = "failed"
        self.rerun_dest = reports(self.sinks, self.warn)

    def finalise(self) -> None:
        """``metrics.json`` from the record alone; the final manifest."""
        self.metrics = record_metrics(self.rd, self.sinks, self.manifest)
        self.wall = time.perf_counter() - self.t_wall
        self.manifest.update(status=self.status, ending=self.ending, ended=utc_now(),
                             wall_time_s=round(self.wall, 4), error=self.error, rerun=self.rerun_dest)
        self.manifest.setdefault("broken", None)
        self.manifest["verdict"] = run_verdict(self.manifest.get("check"), self.manifest.get("monitors"),
                                               self.manifest["broken"])
        if self.stop.later:
            self.manifest["signals_during_shutdown"] = self.stop.later
        self.rd.write_json(self.rd.manifest_path, self.manifest)


def interrupted_at_start(scn: Scenario, rd: RunDir, stop: StopFlag, source, argv, labels) -> RunOutcome:
    """A signal while the run was prepared: the manifest says ``interrupted``, no step ran."""
    manifest = rd.read_manifest() if rd.manifest_path.exists() else rd.start_manifest(scn.name, source, argv, labels)
    manifest.update(status="interrupted", ending="interrupted", error=None, interrupted_by=stop.signal,
                    steps=0, t_end=0.0, duration_planned=scn.duration, ended=utc_now())
    rd.write_json(rd.manifest_path, manifest)
    return RunOutcome(rd, "interrupted", {})


def describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def record_metrics(rd: RunDir, sinks: list, manifest: dict) -> dict:
    """The run's metrics from its record alone (written to ``metrics.json``; ``{}`` for an
    empty record, none without one): the MCAP, or the record a sink kept in memory
    (``--log summary``; the manifest then says ``log: summary``). The manifest's ``broken``
    (the first broken monitor bound, :func:`~rampc_cli.guarantees.monitors.first_broken`)
    comes from the same record."""
    from rampc_cli.guarantees.monitors import first_broken

    metrics = {}
    memory = [s.log() for s in sinks if isinstance(s, RecordSink)]
    log = None
    if memory:
        manifest["log"] = "summary"  # no log.mcap: the metrics are the record
        log = memory[0]
    elif rd.mcap.exists():
        from rampc_cli.record.mcap_read import read_mcap  # after the loop: start-up

        log = read_mcap(rd.mcap)
    if log is not None:
        from rampc_cli.analysis.metrics import compute_metrics

        if log.messages:
            metrics = compute_metrics(log)
            manifest["broken"] = first_broken(log)
        rd.write_json(rd.metrics_path, metrics)
    return metrics


@contextmanager
def signals_to(stop: StopFlag):
    """SIGINT/SIGTERM set ``stop`` inside the block (in the main thread; elsewhere no
    handler can be installed); the previous handlers come back after it."""
    restore = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            restore[sig] = signal.signal(sig, stop)
    try:
        yield
    finally:
        for sig, handler in restore.items():
            signal.signal(sig, handler)


class Progress:
    """The simulated time actually run (``reached``), and a progress bar when shown."""

    def __init__(self):
        self.reached, self.bar = 0.0, None

    def show(self, scn: Scenario) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=scn.duration, unit="s", desc=scn.name, delay=0.5, leave=False,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s sim [{elapsed}<{remaining}]")

    def __call__(self, t: float) -> None:
        self.reached = t
        if self.bar is not None:
            self.bar.n = t
            self.bar.refresh() if self.bar.n >= self.bar.total else self.bar.update(0)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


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
