"""Optional behaviour is declared (the small protocols of ``rampc_cli.interfaces``), not
probed: the shipped parts declare what they do, the noise wrapper declares exactly what the
backend inside it declares (also where ``isinstance`` looks attributes up statically, as
Python 3.12 does), and a wall-clock backend reached through the runner's own ``build``
gets the loop's logging as its idle work."""

import inspect

import numpy as np

from conftest import SCENARIOS
from rampc_cli.backends.dynamixel import DynamixelBackend
from rampc_cli.backends.noisy import NoisyBackend
from rampc_cli.backends.sim import SimBackend
from rampc_cli.interfaces import (
    ProcessSink,
    ReportingSink,
    SafeStopBackend,
    StoppableBackend,
    WallClockBackend,
)
from rampc_cli.record.logger import LoggerClient
from rampc_cli.record.mcap_sink import McapSink
from rampc_cli.runner import StopFlag, build, closed_loop
from rampc_cli.runner.sinks import reports
from rampc_cli.scenario import load_scenario

BACKEND_PROTOCOLS = {"set_stop": StoppableBackend, "set_idle": WallClockBackend, "abort": SafeStopBackend}


def declared(obj) -> set[str]:
    """What ``obj`` declares, found without ``__getattr__`` (``inspect.getattr_static``)."""
    found = set()
    for name, protocol in BACKEND_PROTOCOLS.items():
        try:
            inspect.getattr_static(obj, name)
        except AttributeError:
            continue
        assert isinstance(obj, protocol), name
        found.add(name)
    return found


def test_the_shipped_parts_declare_their_optional_behaviour():
    assert issubclass(SimBackend, StoppableBackend) and not issubclass(SimBackend, WallClockBackend)
    assert issubclass(DynamixelBackend, WallClockBackend) and issubclass(DynamixelBackend, SafeStopBackend)
    assert not issubclass(DynamixelBackend, StoppableBackend)
    client = LoggerClient([("mcap", {"path": "/nonexistent/never.mcap"})])  # no process until start()
    assert isinstance(client, ProcessSink) and isinstance(client, ReportingSink)
    mcap = McapSink.__new__(McapSink)
    assert not isinstance(mcap, ProcessSink) and not isinstance(mcap, ReportingSink)


class _WallClock:
    """The aircraft simulation behind a wall clock: ``advance`` does the idle work first
    and notes which updates the sink held then."""

    def __init__(self, inner, sink):
        self.inner, self.sink, self.idle, self.held = inner, sink, None, []

    def set_idle(self, work):
        self.idle = work

    def reset(self, seed=None):
        return self.inner.reset(seed)

    def advance(self, u, until):
        self.idle()
        self.held.append({s for tp, s in self.sink.messages if tp == "/controller/status"})
        return self.inner.advance(u, until)

    def close(self):
        return self.inner.close()


class _Sink:
    def __init__(self):
        self.messages = []

    def write(self, topic, t, step, data):
        self.messages.append((topic, step))


def test_the_noise_wrapper_declares_what_its_backend_declares_and_the_idle_work_reaches_it():
    scn = load_scenario(str(SCENARIOS / "aircraft_nmpc.yaml"), duration=0.5)
    comp = build(scn)  # NoisyBackend(SimBackend)
    sim = comp.backend.inner
    assert declared(comp.backend) == {"set_stop"}
    sink = _Sink()
    wall = _WallClock(sim, sink)
    comp.backend = NoisyBackend(wall, lambda rng: lambda: np.zeros(2))
    assert declared(comp.backend) == {"set_idle"}  # not sim's set_stop: the wrapper holds _WallClock
    steps = closed_loop(scn, comp, sink, StopFlag())
    assert steps == 5 and len(wall.held) == steps
    for k, held in enumerate(wall.held):  # during its own wait, each update is in the sink
        assert held == set(range(k + 1))


def test_what_the_sinks_report_reaches_the_user():
    class Reporting:
        def __init__(self, report):
            self.report = report

    warned = []
    sinks = [Reporting({"warnings": ["rerun viewer gone"], "rerun": "saved to x.rrd"}), object(),
             Reporting({})]
    assert reports(sinks, warned.append) == "saved to x.rrd" and warned == ["rerun viewer gone"]
