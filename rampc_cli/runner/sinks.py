"""The sinks of one run: which, their signal metadata, and the optional behaviour they
declare (:class:`~rampc_cli.interfaces.ProcessSink`, :class:`~rampc_cli.interfaces.ReportingSink`)."""

from __future__ import annotations

from rampc_cli.interfaces import ProcessSink, ReportingSink
from rampc_cli.record.logger import LoggerClient
from rampc_cli.record.rundir import RunDir
from rampc_cli.record.sink import SignalInfo, make_sink
from rampc_cli.scenario import Scenario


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


def processes(sinks: list) -> list[ProcessSink]:
    """The sinks that live in a process of their own (checked once, when they are made)."""
    return [sink for sink in sinks if isinstance(sink, ProcessSink)]


def start(sinks: list[ProcessSink]) -> None:
    """Start their processes early; a failure to start surfaces when the sink is opened."""
    for sink in sinks:
        try:
            sink.start()
        except OSError:
            pass


def reports(sinks: list, warn) -> str | None:
    """Pass on what the sinks reported when they closed: their warnings (to ``warn``) and
    where the Rerun recording went (returned, None when no sink says)."""
    destination = None
    for sink in sinks:
        report = sink.report if isinstance(sink, ReportingSink) else {}
        destination = report.get("rerun") or destination
        for w in report.get("warnings", []):
            warn(w)
    return destination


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
