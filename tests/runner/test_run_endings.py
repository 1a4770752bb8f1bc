"""How a run ended, recorded honestly: ``ending`` in the manifest (completed, stop_rule,
interrupted, failed, aborted_safe), ``metrics.duration`` = the simulated time actually run,
and a second signal during shutdown that cannot leave the manifest ``running``.

Real signals to a real ``rampc run`` subprocess; MCAP files read back."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from conftest import SCENARIOS, rampc_cmd
from rampc_cli.record.mcap_read import read_mcap
from rampc_cli.runner import StopFlag, build, closed_loop, execute
from rampc_cli.scenario import load_scenario


def wait_for(pred, timeout=60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.02)
    return False


def last_segment_end(run_dir: Path) -> float:
    return float(read_mcap(run_dir / "log.mcap").messages["/truth/segment"][-1]["t"][-1])


def test_a_stop_rule_run_records_its_ending_and_the_time_it_ran(tmp_path):
    """pincherx_reach: 37.5 s planned, the stop rule ends it at 8.25 s."""
    scn = load_scenario(str(SCENARIOS / "pincherx_reach.yaml"))
    out = execute(scn, tmp_path, rerun="off", logger="inline")
    d = out.run_dir.path
    m = json.loads((d / "manifest.json").read_text())
    metrics = json.loads((d / "metrics.json").read_text())
    assert m["status"] == "completed" and m["ending"] == "stop_rule" and m["duration_planned"] == 37.5
    assert m["t_end"] == pytest.approx(8.25) == last_segment_end(d)
    assert metrics["duration"] == pytest.approx(8.25) and out.metrics["duration"] == metrics["duration"]
    from click.testing import CliRunner

    from rampc_cli.cli.main import cli

    show = CliRunner().invoke(cli, ["show", str(d)])
    assert show.exit_code == 0 and "completed (ending: stop_rule at t = 8.25 s)" in show.output
    cmp = CliRunner().invoke(cli, ["compare", str(d), str(d), "--format", "json"])
    assert cmp.exit_code == 0, cmp.output
    assert {r["status"] for r in json.loads(cmp.output)["runs"]} == {"completed/stop_rule"}


def test_a_full_length_run_ends_completed_with_its_planned_duration(tmp_path):
    scn = load_scenario(str(SCENARIOS / "aircraft_nmpc.yaml"), duration=1.0)
    out = execute(scn, tmp_path, rerun="off", logger="inline")
    m = out.run_dir.read_manifest()
    assert (m["status"], m["ending"]) == ("completed", "completed")
    assert m["t_end"] == 1.0 == out.metrics["duration"]  # exactly (to 1 ns), not 0.9999999999999999


def start_long_run(tmp_path):
    proc = subprocess.Popen(rampc_cmd("run", SCENARIOS / "aircraft_nmpc.yaml", "--out", tmp_path,
                                      "--rerun", "off", "--duration", "100000",
                                      "--set", "logging.flush_interval=0.05"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    runs = tmp_path / "aircraft_nmpc"
    assert wait_for(lambda: runs.exists() and any(runs.iterdir()))
    run_dir = next(runs.iterdir())
    assert wait_for(lambda: (run_dir / "log.mcap").exists() and (run_dir / "log.mcap").stat().st_size > 20_000)
    return proc, run_dir


def check_interrupted(proc, run_dir, out, first: str) -> dict:
    assert proc.returncode == 130
    assert Path(out.strip().splitlines()[-1]) == run_dir
    m = json.loads((run_dir / "manifest.json").read_text())
    assert m["status"] == m["ending"] == "interrupted" and m["interrupted_by"] == first
    with open(run_dir / "log.mcap", "rb") as f:  # finished: the strict reader opens it
        make_reader(f).get_summary()
    metrics = json.loads((run_dir / "metrics.json").read_text())
    t_run = last_segment_end(run_dir)
    assert 0 < t_run < 100000 and metrics["duration"] == round(t_run, 9) == m["t_end"]
    return m


def test_an_interrupted_run_reports_the_time_it_ran_not_the_planned_duration(tmp_path):
    """(SIGINT and SIGTERM both interrupt: tests/runner/test_run.py; here the time it ran.)"""
    proc, run_dir = start_long_run(tmp_path)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=60)
    m = check_interrupted(proc, run_dir, out, "SIGTERM")
    assert "signals_during_shutdown" not in m


def test_signals_during_shutdown_cannot_leave_the_manifest_running(tmp_path):
    """Ctrl-C, then SIGINT/SIGTERM every few ms while the run shuts down (closing the
    backend and the record, computing metrics): the manifest ends ``interrupted``."""
    proc, run_dir = start_long_run(tmp_path)
    proc.send_signal(signal.SIGINT)
    manifest = run_dir / "manifest.json"

    def final():
        try:
            return json.loads(manifest.read_text()).get("ended") is not None
        except (OSError, ValueError):
            return False

    sent, end = 0, time.monotonic() + 60
    while proc.poll() is None and not final() and time.monotonic() < end:
        proc.send_signal((signal.SIGTERM, signal.SIGINT)[sent % 2])
        sent += 1
        time.sleep(0.003)
    out, err = proc.communicate(timeout=60)
    assert sent > 0 and "Traceback" not in err, err
    m = check_interrupted(proc, run_dir, out, "SIGINT")
    later = m["signals_during_shutdown"]  # they arrived, and were recorded, not obeyed
    assert later and set(later) <= {"SIGINT", "SIGTERM"}


# --------------------------------------------------------------------------- update logged after u


class _OrderSink:
    def __init__(self):
        self.messages = []

    def write(self, topic, t, step, data):
        self.messages.append((topic, step, dict(data)))


def _aircraft_loop(fail_at=None):
    """aircraft_nmpc's real controller and simulation; ``advance`` is noted in the record,
    and raises at step ``fail_at``."""
    scn = load_scenario(str(SCENARIOS / "aircraft_nmpc.yaml"))
    comp = build(scn)
    sink, advance, k = _OrderSink(), comp.backend.advance, [0]

    def noted(u, until):
        sink.messages.append(("advance", k[0], {"u": np.array(u)}))
        if k[0] == fail_at:
            raise RuntimeError("the backend failed (test)")
        k[0] += 1
        return advance(u, until)

    comp.backend.advance = noted
    try:
        closed_loop(scn, comp, sink, StopFlag())
    except RuntimeError:
        pass
    return sink.messages, comp.plant


def test_the_update_is_logged_after_its_input_is_applied():
    """issue 13: cost and prediction are computed off the actuation path — every step's
    /controller/* messages follow its advance, and they are the ones of the applied input."""
    msgs, plant = _aircraft_loop()
    first = {}
    for i, (topic, step, _) in enumerate(msgs):
        first.setdefault((topic, step), i)
    steps = sorted(s for tp, s, _ in msgs if tp == "advance")
    assert len(steps) == 100
    for s in steps:
        for topic in ("/controller/cost", "/controller/status", "/controller/prediction"):
            assert first[("advance", s)] < first[(topic, s)], (topic, s)
    for (tp, s, d) in msgs:
        if tp == "/controller/prediction":
            u_applied = next(m["u"] for t2, s2, m in msgs if t2 == "advance" and s2 == s)
            assert np.array_equal(plant.U.clip(d["u"][0]), u_applied)


def test_an_update_whose_advance_fails_is_still_logged():
    msgs, _ = _aircraft_loop(fail_at=3)
    assert [tp for tp, s, _ in msgs if s == 3 and tp.startswith("/controller/")] == [
        "/controller/cost", "/controller/solve_time", "/controller/status", "/controller/prediction"]
    assert not any(tp == "/plant/u" and s == 3 for tp, s, _ in msgs)


class _WallClockBackend:
    """The aircraft simulation made to look like a wall-clock backend: it calls the
    runner's ``set_idle`` work inside ``advance`` and notes what the sink held then."""

    def __init__(self, inner, sink, fail_at=None):
        self.inner, self.sink, self.fail_at, self.idle, self.k = inner, sink, fail_at, None, 0
        self.seen = []  # per advance: the (topic, step) pairs in the sink after the idle work

    def set_idle(self, work):
        self.idle = work

    def reset(self, seed=None):
        return self.inner.reset(seed)

    def advance(self, u, until):
        self.idle()
        self.seen.append({(tp, s) for tp, s, _ in self.sink.messages})
        if self.k == self.fail_at:
            raise RuntimeError("the backend failed (test)")
        self.k += 1
        return self.inner.advance(u, until)

    def close(self):
        return self.inner.close()


def test_a_wall_clock_backend_gets_the_loops_logging_done_while_it_waits():
    """With ``set_idle``, everything the loop logged up to and including the update being
    applied is in the sink during that update's wait; nothing is lost or written twice,
    also when the backend fails."""
    scn = load_scenario(str(SCENARIOS / "aircraft_nmpc.yaml"))
    for fail_at in (None, 3):
        comp = build(scn)
        sink = _OrderSink()
        comp.backend = _WallClockBackend(comp.backend, sink, fail_at)
        try:
            closed_loop(scn, comp, sink, StopFlag())
        except RuntimeError:
            assert fail_at == 3
        seen = comp.backend.seen
        for k, present in enumerate(seen):
            assert {("/plant/y", k), ("/controller/status", k), ("/controller/cost", k)} <= present
            assert k == 0 or ("/plant/u", k - 1) in present
            assert ("/plant/u", k) not in present
        pairs = [(tp, s) for tp, s, _ in sink.messages if tp != "/controller/event"]
        assert len(pairs) == len(set(pairs))  # once each
        last = len(seen) - 1
        assert ("/controller/prediction", last) in set(pairs)
        assert len(seen) == (4 if fail_at == 3 else 100)
