"""Hostile input (issue 16): every input listed there ends in one clear line and exit 1 or 2,
never a traceback or a hang; damaged runs are recovered or clearly refused; failures are
detected, not recorded as success."""

import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import SCENARIOS, rampc_cmd, rampc_in_process
from rampc_cli.cli import cli

SCN = SCENARIOS / "aircraft_nmpc.yaml"


def rampc(*args, cwd=None):
    """The CLI in this process (fast); the boundary is the same as in a subprocess."""
    res = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=True)
    out = res.output  # stdout and stderr, interleaved
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in out, out
    return res.exit_code, out


def peak_allocated(fn):
    """``(fn(), peak MB allocated by Python while it ran)``: the work a refusal did, as a
    count of bytes (tracemalloc), whatever the machine's load."""
    import tracemalloc

    tracemalloc.start()
    try:
        result = fn()
        return result, tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()


def run_cmd(tmp_path, *args):
    return rampc("run", SCN, "--rerun", "off", "--out", tmp_path / "runs", *args)


# ------------------------------------------------------------------ odd inputs: exit 2


@pytest.mark.parametrize("value", [".inf", "1e400", "-.inf", ".nan"])
def test_non_finite_horizon_is_refused(tmp_path, value):
    code, out = run_cmd(tmp_path, "--set", f"controller.horizon={value}")
    assert code == 2 and "controller.horizon" in out, out
    assert not (tmp_path / "runs").exists()


def test_horizon_step_count_is_capped(tmp_path):
    code, out = run_cmd(tmp_path, "--set", "controller.horizon=1000", "--set", "controller.period=0.1")
    assert code == 2 and "N = T/δ = 10000 steps is more than 1000" in out, out


@pytest.mark.parametrize("value", ["inf", "1e400", "nan"])
def test_infinite_duration_is_refused(tmp_path, value):
    code, out = run_cmd(tmp_path, "--duration", value)
    assert code == 2 and "duration" in out and "finite" in out, out


def test_duration_with_too_many_periods_is_refused(tmp_path):
    code, out = run_cmd(tmp_path, "--duration", "9e6")
    assert code == 2 and "controller periods" in out, out


def test_deeply_nested_set_value_is_refused(tmp_path):
    code, out = run_cmd(tmp_path, "--set", "plant.x0=" + "[" * 5000 + "]" * 5000)
    assert code == 2 and "nested more than 64 levels" in out, out


def test_billion_laughs_is_refused_before_expansion(tmp_path):
    lines = ["a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 9)]
    text = SCN.read_text().replace("description:", "x_bomb_anchors:\n  " + "\n  ".join(lines)
                                   + "\ndescription: *a8\nold_description:", 1)
    path = tmp_path / "bomb.yaml"
    path.write_text(text)
    (code, out), peak = peak_allocated(lambda: rampc("validate", path))
    assert code == 2 and "expand to more than 100000 values" in out, out
    assert peak < 100, peak  # MB; 3 GB (and 50 s) before the fix


def test_long_name_is_refused_at_validation(tmp_path):
    code, out = run_cmd(tmp_path, "--set", "name=" + "a" * 300)
    assert code == 2 and "name" in out and "at most 100" in out, out


@pytest.mark.parametrize("name", ["../../x", "/tmp/abs", "a/b", "..", ".hidden"])
def test_sweep_name_is_a_name_not_a_path(tmp_path, name):
    code, out = rampc("sweep", SCN, "--out", tmp_path / "out", "--name", name, "--duration", "0.2")
    assert code == 2 and "a sweep name is a folder name" in out, out
    assert not any(tmp_path.rglob("sweep.json")) and not Path("/tmp/abs").exists()


@pytest.mark.parametrize("name", ["../x", "/abs", "a/b"])
def test_scenario_name_is_a_name_not_a_path(tmp_path, name):
    code, out = run_cmd(tmp_path, "--set", f"name={name}")
    assert code == 2 and "name" in out, out


def test_seed_of_2_to_the_64_is_refused_and_2_to_the_64_minus_1_runs(tmp_path):
    code, out = run_cmd(tmp_path, "--seed", str(2**64))
    assert code == 2 and "seed" in out, out
    code, out = run_cmd(tmp_path, "--seed", str(2**64 - 1), "--duration", "0.3", "-q")
    assert code == 0, out


def test_fifo_scenario_does_not_hang(tmp_path):
    fifo = tmp_path / "scn.yaml"
    os.mkfifo(fifo)
    proc = subprocess.run(rampc_cmd("validate", fifo), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "not a regular file (a FIFO)" in proc.stderr, proc.stderr


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_device_as_scenario_is_refused(device):
    code, out = rampc("validate", device)
    assert code == 2 and "not a regular file (a device)" in out, out


def test_huge_and_binary_scenario_files_are_refused(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * 2_000_000)
    code, out = rampc("validate", big)
    assert code == 2 and "larger than 1000 kB" in out, out
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"name: \xff\xfe\n")
    code, out = rampc("validate", binary)
    assert code == 2 and "not UTF-8" in out, out


def test_path_with_nul_byte_is_refused():
    code, out = rampc("validate", "scn\x00.yaml")
    assert code == 2 and "NUL byte" in out, out
    code, out = rampc("show", "run\x00dir")
    assert code == 2 and "NUL byte" in out, out


@pytest.mark.parametrize("value", ["nan", ".inf", "1e400", "[.nan, 0]"])
def test_non_finite_grid_values_are_refused(tmp_path, value):
    field = "plant.x0" if value.startswith("[") else "controller.horizon"
    sep = "," if not value.startswith("[") else ""
    code, out = rampc("sweep", SCN, "--out", tmp_path, "--grid", f"{field}={value}{sep}")
    assert code == 2, out


@pytest.mark.parametrize("seeds", ["0..1000000000", "0..99999,100000..100001", str(2**64),
                                   f"0..{2**64}"])
def test_seed_ranges_that_do_not_fit_are_refused(tmp_path, seeds):
    (code, out), peak = peak_allocated(lambda: rampc("sweep", SCN, "--out", tmp_path, "--seeds", seeds))
    assert code == 2 and ("at most 100000 points" in out or "not below 2^64" in out), out
    assert peak < 100, peak  # MB: refused before any list of points is made


def test_grid_product_that_does_not_fit_is_refused(tmp_path):
    values = ",".join(f"{1 + i / 1000:.3f}" for i in range(400))
    code, out = rampc("sweep", SCN, "--out", tmp_path, "--seeds", "0..299", "--grid",
                      f"plant.x0.0={values}")
    assert code == 2 and "120000 points" in out and "at most 100000" in out, out


def test_unreachable_dask_scheduler_fails_with_a_message(monkeypatch):
    pytest.importorskip("dask.distributed")
    import rampc_cli.sweep.executors as sweep

    monkeypatch.setattr(sweep, "DASK_TIMEOUT_S", 2)
    with pytest.raises(RuntimeError, match=r"cannot reach the Dask scheduler at tcp://127.0.0.1:9 "
                                           r"within 2 s"):
        sweep.Executor("dask", 1, "tcp://127.0.0.1:9")


def test_unexpected_error_is_one_line_and_debug_shows_the_traceback(tmp_path, monkeypatch):
    import rampc_cli.scenario as scenario

    def boom(*a, **k):
        raise KeyError("kaboom")

    monkeypatch.setattr(scenario, "read_scenario_text", boom)
    code, out = rampc("validate", SCN)
    assert code == 1 and "error: KeyError: 'kaboom'" in out and "--debug" in out, out
    res = CliRunner().invoke(cli, ["--debug", "validate", str(SCN)])
    assert res.exit_code == 1 and "Traceback" in res.stderr and "kaboom" in res.stderr


# ------------------------------------------------------------------ damaged runs


@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("good")
    code, text = rampc("run", SCN, "--rerun", "off", "--out", out, "-q", "--duration", "3",
                       "--set", "logging.compression=lz4", "--set", "logging.flush_interval=0.01")
    assert code == 0, text
    return Path(text.strip().splitlines()[-1])


def copy_run(src: Path, tmp_path: Path, name="r") -> Path:
    dst = tmp_path / "aircraft_nmpc" / name
    shutil.copytree(src, dst)
    return dst


@pytest.mark.parametrize("cut", [0, 7, 8, 30, 500, 1000, 2000, -200, -30, -1])
def test_truncated_log_is_recovered_or_refused(good_run, tmp_path, cut):
    d = copy_run(good_run, tmp_path)
    data = (d / "log.mcap").read_bytes()
    (d / "log.mcap").write_bytes(data[:cut % len(data)])
    code, out = rampc("show", d)
    assert code == 0 and ("log:       recovered:" in out or "log:       log unreadable:" in out), out
    code, out = rampc("compare", good_run, d)
    assert code == 0 and ("recovered" in out or "unreadable" in out), out


def test_flipped_bytes_in_the_log_are_recovered_or_refused(good_run, tmp_path):
    data = (good_run / "log.mcap").read_bytes()
    rng = np.random.default_rng(0)
    for i in range(20):
        d = copy_run(good_run, tmp_path, f"r{i}")
        b = bytearray(data)
        for pos in rng.integers(0, len(b), size=3):
            b[pos] ^= 1 << int(rng.integers(8))
        (d / "log.mcap").write_bytes(bytes(b))
        for args in (("show", d), ("compare", good_run, d)):
            code, out = rampc(*args)
            assert code in (0, 2), out


def test_a_sound_log_has_no_note_and_a_torn_tail_keeps_the_chunks_before_it(good_run, tmp_path):
    from rampc_cli.record.mcap_read import read_mcap
    from rampc_cli.record.salvage import read_log

    assert read_log(good_run / "log.mcap").note is None
    code, out = rampc("show", good_run)
    assert code == 0 and "\nlog:" not in out, out
    # the fixture's run has several chunks (flush_interval 0.01 s): cutting into the middle
    # of the last chunk (found from the summary's chunk index) keeps every earlier one, and
    # what is kept is exactly the sound log's prefix
    from mcap.reader import make_reader

    d = copy_run(good_run, tmp_path)
    data = (d / "log.mcap").read_bytes()
    sound = read_mcap(good_run / "log.mcap")
    with open(good_run / "log.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    y_channel = next(i for i, c in summary.channels.items() if c.topic == "/plant/y")
    # the last chunk holding /plant/y (on a loaded machine the time-based flushes may leave
    # the final chunk with other topics only)
    chunks = sorted((c for c in summary.chunk_indexes if y_channel in c.message_index_offsets),
                    key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 2, "the fixture's log needs several chunks holding /plant/y"
    last = chunks[-1]
    (d / "log.mcap").write_bytes(data[: last.chunk_start_offset + last.chunk_length // 2])
    log = read_log(d / "log.mcap")
    assert log.note.startswith("recovered: ")
    kept = log.messages["/plant/y"]
    assert 0 < len(kept) < len(sound.messages["/plant/y"])
    assert kept == sound.messages["/plant/y"][: len(kept)]


@pytest.mark.parametrize("content", [b"\xff\xfe garbage", b"[1, 2, 3]", b'"text"', b"{", b"",
                                     b"null", b'{"status": 5, "pid": [1]}'])
def test_damaged_manifest_is_reported_by_name_and_repaired(good_run, tmp_path, content):
    d = copy_run(good_run, tmp_path)
    (d / "manifest.json").write_bytes(content)
    code, out = rampc("show", d)
    assert code == 0, out
    if content != b'{"status": 5, "pid": [1]}':
        assert "manifest.json is damaged" in out and "--repair" in out, out
    code, out = rampc("compare", d, good_run)
    assert code == 0, out
    code, out = rampc("show", d, "--repair")
    assert code == 0, out
    if content != b'{"status": 5, "pid": [1]}':
        assert "manifest.json rebuilt (status unknown)" in out, out
        assert json.loads((d / "manifest.json").read_text())["status"] == "unknown"
        assert (d / "manifest.json.damaged").read_bytes() == content


def test_damaged_metrics_are_rebuilt_from_the_log(good_run, tmp_path):
    d = copy_run(good_run, tmp_path)
    truth = json.loads((good_run / "metrics.json").read_text())
    (d / "metrics.json").write_bytes(b"\x00\x01 not json")
    code, out = rampc("show", d)
    assert code == 0 and "metrics.json is damaged" in out, out
    code, out = rampc("show", d, "--repair")
    assert code == 0 and "metrics.json rebuilt from the log" in out, out
    rebuilt = json.loads((d / "metrics.json").read_text())
    assert rebuilt.keys() == truth.keys()
    assert rebuilt["total_cost"] == truth["total_cost"] and rebuilt["updates"] == truth["updates"]


def test_log_without_scenario_metadata_falls_back_to_scenario_yaml(good_run, tmp_path):
    from rampc_cli.record.salvage import read_log

    d = copy_run(good_run, tmp_path)
    data = (d / "log.mcap").read_bytes()
    (d / "log.mcap").write_bytes(data[: len(data) // 2])  # the metadata records are at the end
    log = read_log(d / "log.mcap")
    assert log.scenario["name"] == "aircraft_nmpc" and log.scenario["plant"]["type"] == "aircraft"


@pytest.mark.parametrize("content", [b"\xff garbage", b"[]", b'{"points": {"a": 1}}',
                                     b'{"points": [1, 2]}', b'{"points": [{"grid": [], "status": 1}]}'])
def test_damaged_sweep_json_is_refused_by_name(tmp_path, content):
    d = tmp_path / "s"
    d.mkdir()
    (d / "sweep.json").write_bytes(content)
    code, out = rampc("compare", d)
    assert code == 2 and "sweep.json" in out and "damaged" in out, out


# ------------------------------------------------------------------ failures detected


def manifest_of(out: str) -> dict:
    return json.loads((Path(out.strip().splitlines()[-1]) / "manifest.json").read_text())


def test_diverging_state_ends_the_run_failed(tmp_path):
    code, out = run_cmd(tmp_path, "--set", "disturbance={type: affine_state, matrix: [[80,0],[0,80]]}")
    m = manifest_of(out)
    assert code == 1 and m["status"] == "failed" and "diverged" in m["error"], out
    assert "backend.divergence_limit" in m["error"]


def test_a_controller_that_only_falls_back_ends_the_run_failed(tmp_path):
    # a constant push out of X: bounded, but no feasible plan from t = 0.2 s on (hard
    # constraints: the default softened nominal MPC would relax instead of falling back)
    code, out = run_cmd(tmp_path, "--set",
                        "disturbance={type: sinusoid, amplitude: [0, 0], frequency: 0.1, offset: [5, 5]}",
                        "--set", "controller.soft_constraints=null")
    m = manifest_of(out)
    assert code == 1 and m["status"] == "failed" and "no plan for 50 updates in a row" in m["error"], out


def test_a_baseline_that_falls_back_for_a_while_and_recovers_still_completes(tmp_path):
    code, out = rampc("run", SCENARIOS / "aircraft_nmpc_tracking.yaml", "--rerun", "off", "--out", tmp_path,
                      "--set", "controller.soft_constraints=null")  # hard: stretches of up to 26 fallbacks
    m = manifest_of(out)
    assert code == 0 and m["status"] == "completed", out
    assert json.loads((Path(out.strip().splitlines()[-1]) / "metrics.json").read_text())["fallbacks"] == 51


def test_infinite_noise_is_refused_and_a_non_finite_measurement_fails_the_run(tmp_path):
    code, out = run_cmd(tmp_path, "--set", "noise={type: uniform_ball, radius: .inf}")
    assert code == 2 and "noise.radius: Input should be a finite number" in out, out
    from rampc_cli.backends.noisy import NoisyBackend

    noisy = NoisyBackend(sim_backend(), lambda rng: (lambda: np.array([np.nan, 0.0])))
    with pytest.raises(RuntimeError, match=r"measurement y = x \+ ω is not finite \(the noise ω is"):
        noisy.reset(0)


def sim_backend(delta=None, **cfg):
    from rampc_cli.backends.sim import SimConfig
    from rampc_cli.plants.aircraft import AircraftConfig

    plant = AircraftConfig(x0=[1.0, 1.0]).build()
    return SimConfig(**cfg).build(plant, delta or (lambda t, x: np.zeros(2)), [1.0, 1.0])


def test_nan_input_is_refused_by_the_simulator():
    b = sim_backend()
    b.reset(0)
    with pytest.raises(RuntimeError, match="non-finite input"):
        b.advance(np.array([np.nan]), 0.1)


def test_stop_request_is_honoured_inside_an_integration():
    """Counted, not timed: the integration ends at the first poll of the stop request (every
    256 right-hand sides; Δ is evaluated once per right-hand side, the 256th raises before
    it; the stopped step's info adds Δ and the true ẋ at the interval's start: 2 more)."""
    evaluations = [0]

    def delta(t, x):
        evaluations[0] += 1
        return np.zeros(2)

    b = sim_backend(delta, rtol=1e-13, atol=1e-13)
    b.reset(0)
    b.set_stop(lambda: True)
    evaluations[0] = 0
    x, info = b.advance(np.array([0.5]), 1000.0)  # would take minutes at this tolerance
    assert evaluations[0] <= 257 and b.t == 0.0 and np.allclose(x, [1, 1])
    assert any("stopped by a signal" in m for _, m in info["events"])


def test_integration_budget_ends_a_run_that_would_not_finish():
    b = sim_backend(rtol=1e-13, atol=1e-13, max_rhs_evaluations=1000)
    b.reset(0)
    with pytest.raises(RuntimeError, match="did not finish within 1000 right-hand-side"):
        b.advance(np.array([0.5]), 1000.0)


def test_fifo_or_directory_in_place_of_run_files_does_not_hang(good_run, tmp_path):
    d = copy_run(good_run, tmp_path)
    (d / "log.mcap").unlink()
    os.mkfifo(d / "log.mcap")
    (d / "manifest.json").unlink()
    os.mkfifo(d / "manifest.json")
    (d / "metrics.json").unlink()
    (d / "metrics.json").mkdir()
    proc = subprocess.run(rampc_cmd("show", d), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    assert "log unreadable: log.mcap is not a regular file" in proc.stdout
    assert "manifest.json is not a regular file" in proc.stdout
    proc = subprocess.run(rampc_cmd("compare", d, good_run), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr


def test_an_unusable_out_folder_is_one_line_and_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, out = run_cmd(tmp_path, "--out", blocker / "runs", "--duration", "0.2")
    assert code == 2 and "error:" in out and "check the path" in out, out


def test_ctrl_c_outside_a_run_is_exit_130_without_traceback(monkeypatch):
    import rampc_cli.scenario as scenario

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(scenario, "read_scenario_text", interrupted)
    code, out = rampc("validate", SCN)
    assert code == 130 and out.strip() == "interrupted", out


# =================================================================== issue 27: second round
# ------------------------------------------------------------------ signals during start-up


def wait_for(predicate, proc):
    """Poll until ``predicate()`` is true (or the process has ended): no time limit of its own."""
    while not predicate():
        if proc.poll() is not None:
            return False
        time.sleep(0.002)
    return True


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
@pytest.mark.parametrize("phase", ["run dir", "manifest.json", "log.mcap"])
def test_a_signal_during_start_up_ends_the_run_interrupted(tmp_path, sig, phase):
    """From the moment the run directory exists, SIGINT and SIGTERM end in an ``interrupted``
    manifest and exit 130 (SIGTERM just after the directory appeared killed the run with 143
    and left the manifest ``running``)."""
    import signal

    out = tmp_path / "runs"
    proc = subprocess.Popen(rampc_cmd("run", SCENARIOS / "crane_lampc.yaml", "--duration", "600",
                                      "--rerun", "off", "-q", "--out", out),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    runs = lambda: list(out.glob("crane_lampc/*"))  # noqa: E731
    ready = (lambda: runs()) if phase == "run dir" else (lambda: any((r / phase).exists() for r in runs()))
    try:
        assert wait_for(ready, proc), proc.communicate()
        proc.send_signal(getattr(signal, sig))
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "Traceback" not in stderr, stderr
    assert proc.returncode == 130, (proc.returncode, stderr)
    (run,) = runs()
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["status"] == "interrupted" and manifest["interrupted_by"] == sig, manifest


# ------------------------------------------------------------------ every reader salvages


@pytest.fixture(scope="module")
def plain_run(tmp_path_factory):
    """A 2 s aircraft run with the default logging (zstd chunks)."""
    out = tmp_path_factory.mktemp("plain")
    code, text = rampc("run", SCN, "--rerun", "off", "--out", out, "-q", "--duration", "2")
    assert code == 0, text
    return Path(text.strip().splitlines()[-1])


def flipped_copies(src: Path, tmp_path: Path, n: int):
    """Copies of ``src`` with one bit flipped in the middle half of the log (the chunks)."""
    data = (src / "log.mcap").read_bytes()
    rng = np.random.default_rng(27)
    for i in range(n):
        d = copy_run(src, tmp_path, f"f{i}")
        b = bytearray(data)
        b[int(rng.integers(len(b) // 4, 3 * len(b) // 4))] ^= 1 << int(rng.integers(8))
        (d / "log.mcap").write_bytes(bytes(b))
        yield d


@pytest.mark.parametrize("which", ["plain_run", "good_run"])
def test_export_of_a_damaged_log_says_recovered_or_unreadable(request, which, tmp_path):
    """One flipped bit: export-data exported 2 of 12 topics with one row each and exited 0
    without a word, or raised ZstdError. Now it reads through the salvaging reader: a partial
    export says ``recovered`` (stderr, also with -q, and in columns.json), an unreadable log
    is exit 1 with ``unreadable``."""
    from rampc_cli.record.salvage import read_log

    for d in flipped_copies(request.getfixturevalue(which), tmp_path, 8):
        note = read_log(d / "log.mcap").note
        code, out = rampc("export-data", d, "--format", "csv", "-q", "--out", d / "data")
        if note is None:  # the flip hit something no reader needs
            assert code == 0 and "recovered" not in out, out
        elif note.startswith("recovered"):
            assert code == 0 and f"{d / 'log.mcap'}: {note}" in out, out
            assert json.loads((d / "data" / "columns.json").read_text())["log"] == note
        else:
            assert code == 1 and "log unreadable" in out and len(out.strip().splitlines()) == 1, out


def test_open_run_of_a_damaged_log_says_recovered_or_unreadable(good_run, tmp_path):
    """``open_run`` reported ``completed``, total cost 0.0 and 0 updates for a flipped bit, or
    raised ZstdError. Now ``Run.note`` is show's note and a recovered log warns; an
    unreadable one is a ValueError naming it."""
    from rampc_cli.api import DamagedLog, open_run
    from rampc_cli.record.salvage import read_log

    seen = set()
    for d in flipped_copies(good_run, tmp_path, 8):  # several chunks: some survive
        note = read_log(d / "log.mcap").note
        if note is not None and note.startswith("log unreadable"):
            with pytest.raises(ValueError, match="log unreadable"):
                open_run(d)
            seen.add("unreadable")
            continue
        if note is None:
            run = open_run(d)
            assert run.note is None
            continue
        with pytest.warns(DamagedLog, match="recovered"):
            run = open_run(d)
        assert run.note == note and run.metrics["updates"] > 0
        seen.add("recovered")
    assert "recovered" in seen, seen


def test_export_refuses_two_topics_with_one_file_name(plain_run, tmp_path):
    """``/plant/y`` and ``/plant.y`` are both ``plant.y.csv``: one overwrote the other and
    the export exited 0. Now it refuses (exit 2) naming both, before writing anything."""
    from rampc_cli.record.mcap_sink import McapSink
    from rampc_cli.record.sink import RunMeta

    d = copy_run(plain_run, tmp_path)
    sink = McapSink(str(d / "log.mcap"))
    sink.open(RunMeta("x/y", "aircraft_nmpc", d, {"name": "aircraft_nmpc"}))
    for topic in ("/plant/y", "/plant.y"):
        sink.write(topic, 0.0, 0, {"y": [1.0, 2.0]})
    sink.close()
    code, out = rampc("export-data", d, "--format", "csv", "--out", tmp_path / "data")
    assert code == 2 and "/plant/y" in out and "/plant.y" in out and "plant.y.csv" in out, out
    assert len(out.strip().splitlines()) == 1 and not (tmp_path / "data").exists(), out


@pytest.mark.parametrize("content", [b"[]", b"null", b"[1, 2]", b'"x"', b"\xff"])
def test_open_run_with_a_manifest_of_the_wrong_type_is_one_value_error(plain_run, tmp_path, content):
    from rampc_cli.api import open_run

    d = copy_run(plain_run, tmp_path)
    (d / "manifest.json").write_bytes(content)
    run = open_run(d)
    with pytest.raises(ValueError, match="manifest.json is damaged"):
        run.status  # noqa: B018
    assert run.metrics["updates"] > 0  # the log is still read


@pytest.mark.parametrize("content", [b"[]", b"null", b'{"points": 5}', b'{"points": [{"name": 1}]}', b"{"])
def test_open_sweep_of_a_damaged_sweep_json_is_one_value_error(tmp_path, content):
    from rampc_cli.api import open_sweep

    (tmp_path / "sweep.json").write_bytes(content)
    with pytest.raises(ValueError, match="sweep.json"):
        open_sweep(tmp_path)


# ------------------------------------------------------------------ files that are not what they seem


def cli_in(cwd: Path, *args, timeout=120):
    """The CLI in a subprocess in ``cwd`` (a device or FIFO must not hang it)."""
    proc = subprocess.run(rampc_cmd(*args), cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc.returncode, proc.stdout + proc.stderr


def cli_here(cwd: Path, *args):
    """The CLI in this process in ``cwd``, where nothing can hang it (paths, not devices)."""
    proc = rampc_in_process(*args, cwd=cwd)
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc.returncode, proc.stdout + proc.stderr


@pytest.mark.parametrize("force", [False, True])
def test_init_never_writes_through_a_symlink(tmp_path, force):
    """``rampc init x`` wrote through a (dangling) symlink ``x.yaml``, and with ``--force``
    over the file it points to."""
    work, elsewhere = tmp_path / "work", tmp_path / "elsewhere"
    work.mkdir()
    elsewhere.mkdir()
    target = elsewhere / "precious.txt"
    if force:
        target.write_text("keep me\n")
    (work / "x.yaml").symlink_to(target)
    code, out = cli_here(work, "init", "x", "--from", "poly2_nmpc", *(["--force"] if force else []))
    assert code == 2 and "symbolic link" in out and len(out.strip().splitlines()) == 1, out
    assert (target.read_text() == "keep me\n") if force else not target.exists()


@pytest.mark.parametrize("name", ["../x", "a/../../x", "/tmp/rampc_hostile_abs_x"])
def test_init_stays_in_the_working_folder(tmp_path, name):
    work = tmp_path / "work"
    work.mkdir()
    code, out = cli_here(work, "init", name, "--from", "poly2_nmpc")
    assert code == 2 and "outside" in out, out
    assert not (tmp_path / "x.yaml").exists() and not Path("/tmp/rampc_hostile_abs_x.yaml").exists()


def test_init_from_a_device_or_a_large_file_is_refused(tmp_path):
    """``init --from /dev/zero`` read until memory ran out; a 3 MB file was taken though the
    limit of a scenario is 1 MB."""
    big = tmp_path / "big.yaml"
    big.write_bytes(b"name: big\n" + b"# padding\n" * 300_000)
    for source, why in (("/dev/zero", "not a regular file"), (big, "larger than 1 MB")):
        code, out = cli_in(tmp_path, "init", "y", "--from", source)
        assert code == 2 and why in out and len(out.strip().splitlines()) == 1, out
        assert not (tmp_path / "y.yaml").exists()


def test_sweep_lock_is_never_followed_through_a_symlink(tmp_path):
    """``sweep.lock`` was opened through a symlink and its target overwritten."""
    from rampc_cli.config.errors import ScenarioError
    from rampc_cli.sweep.lock import SweepLock, lock_owner

    target = tmp_path / "precious.txt"
    target.write_text("keep me\n")
    d = tmp_path / "sweep"
    d.mkdir()
    (d / "sweep.lock").symlink_to(target)
    with pytest.raises(ScenarioError, match="symbolic link"):
        SweepLock(d).acquire()
    assert target.read_text() == "keep me\n"
    (d / "sweep.lock").unlink()
    os.mkfifo(d / "sweep.lock")  # neither acquire nor the status check waits on a FIFO
    with pytest.raises(ScenarioError, match="FIFO"):
        SweepLock(d).acquire()
    assert lock_owner(d) is None


def test_export_of_a_log_linked_to_dev_zero_is_refused(plain_run, tmp_path):
    d = copy_run(plain_run, tmp_path)
    (d / "log.mcap").unlink()
    (d / "log.mcap").symlink_to("/dev/zero")
    code, out = cli_in(tmp_path, "export-data", d, "--out", tmp_path / "data")
    assert code == 1 and "log unreadable" in out and "not a regular file" in out, out


def test_export_never_writes_through_a_symlink_in_the_output_folder(plain_run, tmp_path):
    target = tmp_path / "precious.txt"
    target.write_text("keep me\n")
    out_dir = tmp_path / "data"
    out_dir.mkdir()
    (out_dir / "plant.y.csv").symlink_to(target)
    code, out = rampc("export-data", plain_run, "--format", "csv", "--out", out_dir)
    assert code == 2 and "symbolic link" in out, out
    assert target.read_text() == "keep me\n"


# ------------------------------------------------------------------ caches under one set of trust rules

OTHER_UID = 54321  # a user that is not this one (the tests that chown need root)
needs_root = pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                                reason="giving a file to another user needs root")


@pytest.fixture
def qp_cache(tmp_path, monkeypatch):
    from rampc_cli.controllers.nmpc import NmpcConfig
    from rampc_cli.plants.aircraft import AircraftConfig

    monkeypatch.setenv("RAMPC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("RAMPC_NO_QP_CACHE", raising=False)
    plant = AircraftConfig(x0=[1.0, 1.0]).build()
    spec = NmpcConfig(horizon=1.5, period=0.1, cost=dict(Q=[1, 1], R=[0.01], P=[1, 1])).ocp_spec(plant)
    return tmp_path / "cache" / "qp", spec


def forge_qp_entry(entry: Path, **changes) -> None:
    """Edit a QP cache entry and recompute its hash, as a forger would."""
    from rampc_cli.solvers import qp as qpmod

    with np.load(entry) as z:
        arrays = {k: z[k] for k in z.files if k != "sha256"}
    for name, fn in changes.items():
        arrays[name] = fn(arrays[name].copy())
    with open(entry, "wb") as fh:
        np.savez(fh, **arrays, sha256=qpmod._digest(arrays))


@pytest.mark.parametrize("how", ["folder of another user", "entry of another user", "folder open to all"])
def test_a_forged_qp_entry_is_never_trusted(qp_cache, how, capsys):
    """A QP entry whose hash was recomputed after forging was trusted (u changed by up to 2.0)
    in a folder owned by another user; now the folder's and the entry's trust rules (those of
    the kernel folder) are checked before it is opened."""
    from rampc_cli.solvers import qp as qpmod

    folder, spec = qp_cache
    good = qpmod._matrices(spec)
    (entry,) = folder.glob("*.npz")
    forge_qp_entry(entry, Bd=lambda a: a * 3.0)
    if how == "folder open to all":
        os.chmod(folder, 0o777)
    else:
        if os.geteuid() != 0:
            pytest.skip("giving a file to another user needs root")
        os.chown(entry if how == "entry of another user" else folder, OTHER_UID, -1)
    capsys.readouterr()
    again = qpmod._matrices(spec)
    assert all(np.array_equal(again[k], good[k]) for k in good), "the forged entry was used"
    err = capsys.readouterr().err
    assert err.startswith("warning: QP cache") and len(err.strip().splitlines()) == 1, err
    assert ("owned by uid" in err) if "another user" in how else ("open to other users" in err), err


def test_a_nan_qp_entry_is_rebuilt_with_a_warning(qp_cache, capsys):
    """A NaN entry (hash recomputed) made every later run fail until it was deleted."""
    from rampc_cli.solvers import qp as qpmod

    folder, spec = qp_cache
    good = qpmod._matrices(spec)
    (entry,) = folder.glob("*.npz")

    def poison(a):
        a[0, 0] = np.nan
        return a
    forge_qp_entry(entry, K=poison)
    capsys.readouterr()
    again = qpmod._matrices(spec)
    assert np.array_equal(again["K"], good["K"])
    assert "rejected (non-finite values); rebuilt" in capsys.readouterr().err
    qpmod._matrices(spec)  # the rebuilt entry is trusted again, silently
    assert capsys.readouterr().err == ""


def test_a_fifo_at_a_qp_entry_neither_hangs_a_run_nor_is_waited_on(tmp_path):
    """A FIFO at ``qp/<key>.npz`` hung ``rampc run`` (and it then ignored SIGINT/SIGTERM)."""
    env = {**os.environ, "RAMPC_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("RAMPC_NO_QP_CACHE", None)
    args = rampc_cmd("run", SCN, "--duration", "0.2", "--rerun", "off", "-q", "--out", tmp_path / "runs")
    first = subprocess.run(args, capture_output=True, text=True, timeout=300, env=env)
    assert first.returncode == 0, first.stderr
    (entry,) = (tmp_path / "cache" / "qp").glob("*.npz")
    entry.unlink()
    os.mkfifo(entry)
    again = subprocess.run(args, capture_output=True, text=True, timeout=300, env=env)
    assert again.returncode == 0 and "a FIFO" in again.stderr and "rebuilt" in again.stderr, again.stderr
    assert entry.is_file() and not entry.is_symlink()  # replaced by a good entry


@pytest.fixture(scope="module")
def eampc_qps():
    """Two explicit problems of different sizes (the horizon sets the number of moves)."""
    from rampc_cli.scenario import load_scenario

    out = []
    for N in ("", "controller.horizon=0.15"):
        scn = load_scenario(str(SCENARIOS / "poly2_eampc.yaml"), ["controller.solver=online", *([N] if N else [])])
        out.append(scn.controller.build(scn.plant.build()).qp)
    assert out[0].nu != out[1].nu, "the two problems must differ in size"
    return out


def test_a_partition_entry_of_another_problem_is_not_loaded(eampc_qps, tmp_path):
    from rampc_cli.solvers.explicit.build import BuildSettings, build_partition, cache_path

    settings = BuildSettings(samples=500)
    small, big = eampc_qps
    first = build_partition(small, settings, cache_dir=tmp_path)
    target, _ = cache_path(big, settings, tmp_path)
    shutil.copy(first.info["cache_path"], target)  # hash intact: it is a sound entry, of another problem
    part = build_partition(big, settings, cache_dir=tmp_path)
    assert part.info["source"] == "computed" and part.nu == big.nu
    assert "another problem" in part.info["cache_warning"], part.info


@needs_root
def test_a_partition_folder_of_another_user_is_not_used(eampc_qps, tmp_path):
    from rampc_cli.solvers.explicit.build import BuildSettings, build_partition

    settings = BuildSettings(samples=500)
    small, _ = eampc_qps
    first = build_partition(small, settings, cache_dir=tmp_path)
    os.chown(Path(first.info["cache_path"]).parent, OTHER_UID, -1)
    part = build_partition(small, settings, cache_dir=tmp_path)
    assert part.info["source"] == "computed" and "owned by uid" in part.info["cache_warning"], part.info


def test_a_fifo_at_a_partition_entry_is_rejected_not_waited_on(eampc_qps, tmp_path):
    from rampc_cli.solvers.explicit.build import BuildSettings, build_partition, cache_path

    settings = BuildSettings(samples=500)
    small, _ = eampc_qps
    path, _ = cache_path(small, settings, tmp_path)
    path.parent.mkdir(parents=True, mode=0o700)
    os.mkfifo(path)
    part = build_partition(small, settings, cache_dir=tmp_path)
    assert part.info["source"] == "computed" and "FIFO" in part.info["cache_warning"], part.info
    assert path.is_file()


# ------------------------------------------------------------------ hardware: status packets, fault specs

try:
    import dynamixel_sdk as dxl_sdk
except ImportError:  # the 'hardware' extra
    dxl_sdk = None
needs_sdk = pytest.mark.skipif(dxl_sdk is None, reason="dynamixel-sdk (the 'hardware' extra) is not installed")


def position_reader(port, ph):
    """The backend's sync read of present positions on ``port`` (the real SDK), and the
    warnings it gives; works on the bus object and on the mixin it replaces."""
    from rampc_cli.backends.dynamixel import bus as busmod
    from rampc_cli.backends.dynamixel.arming import HardwareError

    warnings, ids = [], [1, 2, 3, 4, 5]

    def fail(why):
        raise HardwareError(why)

    if hasattr(busmod, "Bus"):
        b = busmod.Bus(dxl_sdk, port, ph, ids, 3, fail, warnings.append)
        return (lambda: b.read_positions(recheck_torque=False)), warnings

    class Probe(busmod.BusIO):
        def __init__(self):
            self.sdk, self.port, self.ph, self.all_ids = dxl_sdk, port, ph, ids
            self.cfg = type("Cfg", (), {"retries": 3})()
            self.retry_count, self._last_read, self.t, self._touched = 0, (0.0, 0.0), 0.0, False
            self._pending_events = []
            self._sync_read = self._make_group_read()

        def _fail(self, why):
            fail(why)

    probe = Probe()

    def read():
        out = probe._read_positions()
        warnings.extend(m for _, m in probe._pending_events)
        probe._pending_events.clear()
        return out
    return read, warnings


@needs_sdk
def test_a_late_status_of_another_instruction_is_never_taken_as_positions():
    """A late status packet (``late:delay_ms=150``) ended one hardware run in 3 as ``failed:
    IndexError: list index out of range``: the late status of a write (no data) with the right
    ID was taken as servo 1's reply to the sync read, and its missing 4 bytes indexed. The
    status path now checks every reply's length: the stray one is refused and the read
    retried. Made deterministic here: the write's status is late by less than the sync
    read's timeout, so it arrives first, in the sync read's place."""
    from rampc_cli.dxl.emulator import ServoBusEmulator

    with ServoBusEmulator(faults="late:id=1,delay_ms=15") as emu:
        port = dxl_sdk.PortHandler(emu.port)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = dxl_sdk.PacketHandler(2.0)
        read, warnings = position_reader(port, ph)
        for _ in range(3):
            assert ph.write1ByteTxOnly(port, 1, 65, 1) == dxl_sdk.COMM_SUCCESS  # LED on: status late
            positions = read()
            assert sorted(positions) == [1, 2, 3, 4, 5]
        assert any("succeeded on retry" in w for w in warnings), warnings
        port.closePort()


@pytest.mark.parametrize("spec, why", [
    ("late:delay_ms=-5", "delay_ms"), ("late:delay_ms=nan", "delay_ms"), ("drop:after=-1", "after"),
    ("drop:count=-2", "count"), ("drop:id=0", "id"), ("drop:id=300", "id"), ("drop:id=", "id"),
    ("vanish:back_after=-3", "back_after"), ("drop:p=nan", "p"), ("late:delay_ms=1e9", "delay_ms"),
    ("drop:id=3,id=4", "twice"), ("drop:delay_ms=5", "delay_ms"), ("crc:back_after=3", "back_after"),
    ("drop:", None), ("drop:id=1;", None),
])
def test_malformed_fault_specs_are_one_line_and_exit_2(spec, why):
    """``rampc emulate --faults`` took malformed specs without a word (negative delays and
    counts, IDs no servo has, keys that mean nothing for the kind)."""
    from rampc_cli.dxl.faults import parse_faults

    if why is None:  # well-formed, if bare
        assert parse_faults(spec)
        return
    with pytest.raises(ValueError, match=why):
        parse_faults(spec, known_ids=range(1, 6))  # the emulated PincherX: IDs 1-5
    code, out = rampc("emulate", "pincherx", "--faults", spec, "-q")
    assert code == 2 and why in out and out.startswith("error: --faults:") and len(out.strip().splitlines()) == 1, out


# ------------------------------------------------------------------ bounded work


def test_a_huge_lampc_horizon_is_refused_with_its_size(tmp_path):
    """``controller.N: 1000000`` on crane_lampc validated and then nothing happened for 300 s."""
    path = tmp_path / "crane_big.yaml"
    text = (SCENARIOS / "crane_lampc.yaml").read_text()
    assert "\n  N: 15" in text
    path.write_text(text.replace("\n  N: 15", "\n  N: 1000000", 1))
    code, out = rampc("validate", path)
    assert code == 2 and "controller.N" in out and "5000004 variables" in out and "limit 1e+06" in out, out
    assert len(out.strip().splitlines()) == 1, out


def test_the_largest_horizon_the_cap_allowed_is_refused_by_its_size(tmp_path):
    """N = 1000 (the step cap) on aircraft_nmpc gave no result in 420 s."""
    code, out = run_cmd(tmp_path, "--set", "controller.horizon=100")
    assert code == 2 and "3005 variables × 3002 constraints" in out, out
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("style", ["block", "flow"])
def test_a_file_with_too_many_keys_is_refused_before_it_is_parsed(tmp_path, style):
    """20 000 unknown keys kept ``validate`` busy past 400 s (a scan of the keys per error)."""
    text = SCN.read_text()
    if style == "block":
        text += "".join(f"junk_{i}: {i}\n" for i in range(20_000))
    else:  # no space after the colon: counted on the parsed tree
        text += "junk: {" + ",".join(f'"k{i}":{i}' for i in range(6_000)) + "}\n"
    path = tmp_path / "keys.yaml"
    path.write_text(text)
    code, out = rampc("validate", path)
    assert code == 2 and "more than 5000 keys" in out and len(out.strip().splitlines()) == 1, out
