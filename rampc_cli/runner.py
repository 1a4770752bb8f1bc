"""The closed loop (docs/conventions.md "Contracts"): measure → controller.step → backend.advance, logged.

::

    y, info = backend.reset(seed)
    while t < duration:
        cmd = controller.step(t, y)               # u, t_next, internals
        y, info = backend.advance(cmd.u, until=min(cmd.t_next, duration))

The controller sees only ``y``; the truth in ``info`` (:class:`rampc_cli.interfaces.StepInfo`)
goes to the sinks. A backend may add
signals of its own: ``info["topics"]`` ({topic: message}, the state at the sample time) is
written with ``/truth/x`` (and once more for the state the loop ends in),
``info["interval_topics"]`` (about the held interval) with ``/plant/u``. A backend that sets
``info["done"]`` (e.g. a stop rule; ``info["done_reason"]`` says why) ends the run early:
an event records it and the run is ``completed``. SIGINT/SIGTERM
end the loop after the current step; the files are finalised and the run is marked
``interrupted``. Any exception marks it ``failed`` with the error in the manifest; the
MCAP is finalised either way and ``metrics.json`` computed from it.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from rampc_cli.analysis.metrics import compute_metrics
from rampc_cli.backends.guard import FallbackGuard
from rampc_cli.interfaces import Backend, Controller, Plant
from rampc_cli.record.logger import LoggerClient
from rampc_cli.record.mcap_read import read_mcap
from rampc_cli.record.rundir import RunDir, utc_now
from rampc_cli.record.sink import Fanout, RunMeta, SignalInfo, make_sink
from rampc_cli.scenario import Scenario


@dataclass
class RunOutcome:
    run_dir: RunDir
    status: str
    metrics: dict
    error: str | None = None
    wall_time: float = 0.0
    rerun_destination: str | None = None


class StopFlag:
    """Set by SIGINT/SIGTERM; the loop checks it once per step."""

    def __init__(self):
        self.signal: str | None = None

    def __call__(self, signum, frame):
        self.signal = signal.Signals(signum).name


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
        "/plant/y": {"y": SignalInfo(plant.state_names, xs.unit, "measurement y = x + ω")},
        "/plant/u": {"u": SignalInfo(plant.input_names, ",".join(plant.input_units), "applied input")},
        "/truth/x": {"x": SignalInfo(plant.state_names, xs.unit, "true state")},
        "/truth/delta": {"delta": SignalInfo([f"Δ{i + 1}" for i in range(plant.n)], "", "true Δ(t, x)")},
        "/truth/noise": {"omega": SignalInfo([f"ω{i + 1}" for i in range(plant.n)], xs.unit, "noise ω")},
        "/controller/cost": {"cost": SignalInfo(["J*"], "", "optimal cost of the update")},
        "/controller/solve_time": {"solve_time": SignalInfo(["solve"], "s", "solver wall time")},
    }


def process_age() -> float:
    """Seconds since this process started (Linux /proc; NaN elsewhere)."""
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
    log_prediction = scn.logging.prediction
    duration = scn.duration
    ctrl.reset(scn.seed)
    y, info = backend.reset(scn.seed)
    t, k = 0.0, 0
    if hasattr(backend, "set_stop"):  # honoured inside long integrations, not only between steps
        backend.set_stop(lambda: stop.signal is not None)
    guard = FallbackGuard()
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
        for topic, data in cmd.info.items():
            if topic != "/controller/prediction" or log_prediction:
                sink.write(topic, t, k, data)
        guard.check(t, cmd.info)  # after the update is logged
        t_next = min(cmd.t_next, duration)
        if not t_next > t:
            raise RuntimeError(f"controller asked for t_next={cmd.t_next} ≤ t={t}")
        y, info = backend.advance(cmd.u, until=t_next)
        for level, message in cmd.events + info.get("events", []):
            sink.write("/controller/event", t, k, {"level": level, "message": message})
        sink.write("/plant/u", t, k, {"u": info["u_applied"]})
        ts, xs = info["segment"]
        sink.write("/truth/segment", t, k, {"t": ts, "x": xs})
        for topic, data in info.get("interval_topics", {}).items():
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
    return k


def make_sinks(scn: Scenario, rd: RunDir, rerun: str, logger: str, warn) -> list:
    """``logger="process"``: the sinks live in a logger process (the loop never waits on
    them); ``"inline"``: in this process (cheaper start, for sweeps of short runs)."""
    specs = [("mcap", {"path": str(rd.mcap), "flush_interval": scn.logging.flush_interval,
                       "compression": scn.logging.compression})]
    if rerun != "off":
        specs.append(("rerun", {"mode": rerun, "rrd_path": str(rd.rrd)}))
    if logger == "inline":
        return [make_sink(kind, spec, warn=warn) for kind, spec in specs]
    return [LoggerClient(specs, flush_interval=min(0.05, scn.logging.flush_interval))]


def execute(scn: Scenario, out: Path, *, rerun: str = "auto", show_progress: bool = False,
            source: str | None = None, argv: list[str] | None = None, warn=None,
            run_dir: Path | None = None, logger: str = "process") -> RunOutcome:
    """Create the run directory (or use ``run_dir``), run the loop with MCAP (+ Rerun)
    logging, finalise it."""
    warn = warn or (lambda msg: print(f"warning: {msg}", file=sys.stderr))
    rd = RunDir.at(run_dir) if run_dir is not None else RunDir.create(out, scn.name)
    resolved = scn.resolved()
    rd.write_scenario(resolved)
    manifest = rd.start_manifest(scn.name, source, argv)
    t_wall = time.perf_counter()
    stop = StopFlag()
    restore = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            restore[sig] = signal.signal(sig, stop)
    status, error, steps, bar, rerun_dest = "failed", None, 0, None, None
    sinks = []
    try:
        plant = scn.plant.build()
        sinks += make_sinks(scn, rd, rerun, logger, warn)
        fan = Fanout(sinks)
        fan.open(RunMeta(rd.run_id, scn.name, rd.path, resolved, manifest["versions"],
                         signal_info(plant)))
        comp = build(scn, plant)  # while a logger process starts up
        for sink in sinks:
            if hasattr(sink, "wait_ready"):
                sink.wait_ready()
        progress = None
        if show_progress:
            from tqdm import tqdm

            bar = tqdm(total=scn.duration, unit="s", desc=scn.name, delay=0.5, leave=False,
                       bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s sim [{elapsed}<{remaining}]")

            def progress(t):
                bar.n = t
                bar.refresh() if bar.n >= bar.total else bar.update(0)

        try:
            def first_update():
                manifest["startup_s"] = round(process_age(), 4)

            steps = closed_loop(scn, comp, fan, stop, progress, first_update)
            status = "interrupted" if stop.signal else "completed"
            if stop.signal:
                fan.write("/controller/event", 0.0, steps,
                          {"level": "warning", "message": f"run interrupted by {stop.signal}"})
        except Exception as exc:  # noqa: BLE001 - a failed run is an expected, logged event
            error = f"{type(exc).__name__}: {exc}"
            fan.write("/controller/event", 0.0, steps, {"level": "error", "message": error})
            (rd.path / "error.txt").write_text(traceback.format_exc())
        finally:
            comp.backend.close()
    except Exception as exc:  # noqa: BLE001 - building failed: no loop ran
        error = f"{type(exc).__name__}: {exc}"
        (rd.path / "error.txt").write_text(traceback.format_exc())
    finally:
        if bar is not None:
            bar.close()
        try:
            Fanout(sinks).close()
        except Exception as exc:  # noqa: BLE001 - the record failed: say so, keep the rest
            error = error or f"logging failed: {exc}"
            status = "failed"
        finally:
            for sig, handler in restore.items():
                signal.signal(sig, handler)
    for sink in sinks:
        report = getattr(sink, "report", {})
        rerun_dest = report.get("rerun") or rerun_dest
        for w in report.get("warnings", []):
            warn(w)
    metrics = {}
    if rd.mcap.exists():
        log = read_mcap(rd.mcap)
        if log.messages:
            metrics = compute_metrics(log)
        rd.write_json(rd.metrics_path, metrics)
    wall = time.perf_counter() - t_wall
    manifest.update(status=status, ended=utc_now(), wall_time_s=round(wall, 4), steps=steps,
                    error=error, interrupted_by=stop.signal, rerun=rerun_dest)
    rd.write_json(rd.manifest_path, manifest)
    return RunOutcome(rd, status, metrics, error, wall, rerun_dest)
