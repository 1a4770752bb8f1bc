"""RerunSink writes what it is given to an .rrd that rrd_read can read back."""

from __future__ import annotations

import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from rampc_cli.record import rerun_sink
from rampc_cli.record.rerun_read import read_scalar_series, read_text_log
from rampc_cli.record.rerun_sink import RerunSink
from rampc_cli.record.sink import RunMeta, SignalInfo

N_STEPS = 200
DT = 0.01


def make_meta(tmp_path, run_id="test-run"):
    return RunMeta(
        run_id=run_id,
        scenario_name="unit",
        run_dir=tmp_path,
        scenario={},
        signals={
            "/plant/y": {"y": SignalInfo(names=["x1", "x2"])},
            "/plant/u": {"u": SignalInfo(names=["u1"])},
        },
    )


def drive(sink, n=N_STEPS):
    """Publish a synthetic run; return what was sent on /plant/y and /plant/u."""
    ts, ys, us = [], [], []

    def send(topic, t, k, **fields):
        sink.write(topic, t, k, {"t": t, "step": k, **fields})

    for k in range(n):
        t = k * DT  # deliberately not ns-exact (e.g. 3 * 0.01 = 0.030000000000000002)
        y = [np.sin(t), np.cos(t) + 1e-13 * k]
        u = [0.5 - k * 1e-3]
        ts.append(t)
        ys.append(y)
        us.append(u)
        send("/plant/y", t, k, y=y)
        send("/plant/u", t, k, u=np.array(u))
        send("/controller/cost", t, k, cost=float(k))
        ok = k < 150
        status = "Solve_Succeeded" if ok else "Infeasible"
        send("/controller/status", t, k, status=status, success=ok, iterations=5 + k % 3, path="qp")
        grid = list(t + DT * np.arange(6))
        x_plan = [[1.0 * i, -1.0 * i] for i in range(6)]
        sink.write("/controller/prediction", t, k, {"t": grid, "x": x_plan, "u": [[0.1]] * 5})
        sink.write("/truth/segment", t, k, {"t": grid, "x": [[0.0, 0.0]] * 6})
        if k % 50 == 0:
            send("/controller/event", t, k, level="info", message=f"ev {k}")
    send("/controller/event", ts[-1], n - 1, level="error", message="boom")
    return np.array(ts), np.array(ys), np.array(us)


def ns_seconds(t):
    """Times as stored by Rerun: integer nanoseconds."""
    return np.round(np.asarray(t) * 1e9) / 1e9


def test_save_mode_round_trip(tmp_path):
    rrd = tmp_path / "recording.rrd"
    sink = RerunSink("save", rrd)
    sink.open(make_meta(tmp_path))
    assert sink.destination == f"saved {rrd}"
    ts, ys, us = drive(sink)
    sink.close()
    assert rrd.is_file()

    t, y = read_scalar_series(rrd, "/plant/y")
    assert y.shape == (N_STEPS, 2)
    np.testing.assert_array_equal(t, ns_seconds(ts))
    np.testing.assert_array_equal(y, ys)

    t, u = read_scalar_series(rrd, "/plant/u")
    np.testing.assert_array_equal(t, ns_seconds(ts))
    np.testing.assert_array_equal(u, us)

    steps, cost = read_scalar_series(rrd, "/controller/cost", timeline="step")
    np.testing.assert_array_equal(steps, np.arange(N_STEPS))
    np.testing.assert_array_equal(cost[:, 0], np.arange(N_STEPS, dtype=float))

    _, iters = read_scalar_series(rrd, "/controller/status/iterations")
    np.testing.assert_array_equal(iters[:, 0], [5 + k % 3 for k in range(N_STEPS)])

    assert read_text_log(rrd, "/controller/event") == ["ev 0", "ev 50", "ev 100", "ev 150", "boom"]
    # status is logged only when it changes
    assert read_text_log(rrd, "/controller/status") == [
        "Solve_Succeeded (path=qp)",
        "Infeasible (path=qp)",
    ]
    t, _ = read_scalar_series(rrd, "/truth/segment")
    assert len(t) == 0
    assert static_names(rrd, "/plant/y") == ["x1", "x2"]


def static_names(rrd, entity):
    from rerun.chunk import RrdReader

    for c in RrdReader(rrd).stream().filter(content=entity, is_static=True).to_chunks():
        return c.to_record_batch().column("SeriesLines:names").to_pylist()[0]


def test_prediction_strips(tmp_path):
    from rerun.chunk import RrdReader

    rrd = tmp_path / "recording.rrd"
    meta = make_meta(tmp_path)
    meta.signals["/truth/x"] = {"x": SignalInfo(names=["pos", "vel"])}
    sink = RerunSink("save", rrd)
    sink.open(meta)
    plan = {"t": [1.0, 1.1, 1.2], "x": [[0, 10], [1, 11], [2, 12]], "u": [[5], [6]], "step": 100}
    sink.write("/controller/prediction", 1.0, 100, plan)
    sink.close()
    strips, labels = {}, {}
    for c in RrdReader(rrd).stream().filter(content="/controller/prediction/**").to_chunks():
        rb = c.to_record_batch()
        if c.is_static:  # style, logged once
            labels[c.entity_path] = rb.column("LineStrips2D:labels").to_pylist()[0]
        else:
            strips[c.entity_path] = np.array(rb.column("LineStrips2D:strips").to_pylist()[0])
    # Rerun stores 2D positions as float32.
    np.testing.assert_array_equal(
        strips["/controller/prediction/x"],
        np.float32([[[1.0, 0], [1.1, 1], [1.2, 2]], [[1.0, 10], [1.1, 11], [1.2, 12]]]),
    )
    # inputs are drawn as a zero-order-hold staircase
    np.testing.assert_array_equal(
        strips["/controller/prediction/u"], np.float32([[[1.0, 5], [1.1, 5], [1.1, 6], [1.2, 6]]])
    )
    # names fall back to those of the true state and the applied input
    assert labels == {
        "/controller/prediction/x": ["pos", "vel"],
        "/controller/prediction/u": ["u1"],
    }


def test_periodic_flush_during_run(tmp_path, monkeypatch):
    """Rows are sent in several batches during the run, not only at close()."""
    monkeypatch.setattr(rerun_sink, "FLUSH_PERIOD", 0.0)
    rrd = tmp_path / "recording.rrd"
    sink = RerunSink("save", rrd)
    sink.open(make_meta(tmp_path))
    ts, ys, _ = drive(sink, n=20)
    sink.close()
    t, y = read_scalar_series(rrd, "/plant/y")
    np.testing.assert_array_equal(t, ns_seconds(ts))
    np.testing.assert_array_equal(y, ys)


def test_auto_without_viewer_saves_quickly(tmp_path):
    # Nothing listens on this port (no viewer on the test machine), so auto must fall
    # back to the file without paying GrpcSink's 5 s connect wait.
    url = "rerun+http://127.0.0.1:9876/proxy"
    if rerun_sink.viewer_listening(url):
        pytest.skip("a Rerun viewer is running on 9876")
    warnings = []
    rrd = tmp_path / "recording.rrd"
    sink = RerunSink("auto", rrd, url=url, warn=warnings.append)
    sink.open(make_meta(tmp_path))  # how quickly: benchmarks/bench_rerun_sink.py
    drive(sink, n=10)
    sink.close()
    assert sink.destination == f"saved {rrd}"
    assert warnings == []  # auto falls back silently
    assert len(read_scalar_series(rrd, "/plant/y")[0]) == 10


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _series_or_none(path: Path) -> list:
    """The /plant/y times in a recording another process is still writing ([] until readable)."""
    try:
        return list(read_scalar_series(path, "/plant/y")[0])
    except Exception:  # noqa: BLE001 - not written yet, or written half-way
        return []


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the receiver is killed
def test_auto_with_viewer_tees_to_viewer_and_file(tmp_path):
    """`rerun --save` is a headless gRPC receiver: it stands in for the viewer."""
    # The binary itself: the `rerun` script on PATH is a Python wrapper, and terminating
    # the wrapper would leave the binary running.
    rerun_cli = pytest.importorskip("rerun_cli")
    exe = Path(rerun_cli.__file__).with_name("rerun")
    if not exe.exists():
        pytest.skip("no rerun binary")
    port = free_port()
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    received = tmp_path / "received.rrd"
    cmd = [str(exe), "--save", str(received), "--bind", "127.0.0.1", "--port", str(port)]
    server = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60  # returns as soon as it listens (a loaded machine: seconds)
        while not rerun_sink.viewer_listening(url):
            assert time.monotonic() < deadline, "rerun receiver did not start"
            time.sleep(0.05)
        rrd = tmp_path / "recording.rrd"
        sink = RerunSink("auto", rrd, url=url)
        sink.open(make_meta(tmp_path))
        assert sink.destination == f"streaming to {url} and saved {rrd}"
        ts, ys, _ = drive(sink, n=50)
        sink.close()
        deadline = time.monotonic() + 60  # let the receiver write what it got (not a fixed sleep)
        while len(_series_or_none(received)) < len(ys) and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        server.terminate()
        server.wait(timeout=60)
    for path in (rrd, received):
        t, y = read_scalar_series(path, "/plant/y")
        np.testing.assert_array_equal(t, ns_seconds(ts))
        np.testing.assert_array_equal(y, ys)


def test_connect_without_viewer_warns_and_saves(tmp_path):
    url = "rerun+http://127.0.0.1:9/proxy"  # discard port: nobody listens
    warnings = []
    rrd = tmp_path / "recording.rrd"
    sink = RerunSink("connect", rrd, url=url, warn=warnings.append)
    sink.open(make_meta(tmp_path))
    drive(sink, n=5)
    sink.close()
    assert len(warnings) == 1 and url in warnings[0]
    assert sink.destination == f"saved {rrd}"
    assert len(read_scalar_series(rrd, "/plant/y")[0]) == 5


def test_spawn_without_display_warns_and_saves(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    warnings = []
    rrd = tmp_path / "recording.rrd"
    sink = RerunSink("spawn", rrd, warn=warnings.append)
    sink.open(make_meta(tmp_path))  # without rr.spawn's ~11 s: benchmarks/bench_rerun_sink.py
    sink.close()
    assert len(warnings) == 1 and "DISPLAY" in warnings[0]
    assert rrd.is_file()


def test_close_is_idempotent(tmp_path):
    rrd = tmp_path / "recording.rrd"
    sink = RerunSink("save", rrd)
    sink.open(make_meta(tmp_path))
    drive(sink, n=3)
    sink.close()
    sink.close()
    sink.write("/plant/y", 1.0, 1, {"y": [1.0, 2.0]})  # after close: ignored, no error
    assert len(read_scalar_series(rrd, "/plant/y")[0]) == 3


def test_close_without_open_and_off_mode(tmp_path):
    RerunSink("save", tmp_path / "never.rrd").close()
    off = RerunSink("off", tmp_path / "off.rrd")
    off.open(make_meta(tmp_path))
    off.write("/plant/y", 0.0, 0, {"y": [1.0, 2.0]})
    off.close()
    off.close()
    assert off.destination == "off"
    assert not (tmp_path / "off.rrd").exists()


def test_close_after_failed_open(tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("sink setup failed")

    monkeypatch.setattr(rerun_sink.rr.RecordingStream, "set_sinks", boom)
    sink = RerunSink("save", tmp_path / "recording.rrd")
    with pytest.raises(RuntimeError):
        sink.open(make_meta(tmp_path))
    sink.close()
    sink.close()


def test_bad_mode():
    with pytest.raises(ValueError):
        RerunSink("live", "x.rrd")


def test_read_footerless_file(tmp_path):
    """A file without footer (as left by a killed run) still reads back."""
    import rerun as rr

    rrd = tmp_path / "killed.rrd"
    rec = rr.RecordingStream("rampc", recording_id="killed")
    rec.save(rrd, write_footer=False)
    rec.send_columns(
        "/plant/u",
        indexes=[rr.TimeColumn("sim_time", duration=np.array([0, 10**9], dtype="timedelta64[ns]"))],
        columns=rr.Scalars.columns(scalars=np.array([[1.0], [2.0]])),
    )
    rec.disconnect()
    with pytest.warns(Warning):  # rerun warns that the footer is missing
        t, u = read_scalar_series(rrd, "/plant/u")
    np.testing.assert_array_equal(t, [0.0, 1.0])
    np.testing.assert_array_equal(u, [[1.0], [2.0]])
