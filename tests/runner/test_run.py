"""The closed loop end to end, through the real CLI, MCAP and Rerun files read back."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from conftest import SCENARIOS, rampc_cmd, rampc_in_process
from rampc_cli.record.mcap_read import read_mcap
from rampc_cli.record.rerun_read import read_scalar_series
from rampc_cli.runner import execute
from rampc_cli.scenario import Scenario

REQUIRED = ["/plant/y", "/plant/u", "/truth/x", "/truth/delta", "/controller/cost",
            "/controller/solve_time"]


def run_cli(tmp_path, *args, check=True):
    proc = rampc_in_process("run", SCENARIOS / "aircraft_nmpc.yaml", "--out", tmp_path, *args)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc, Path(proc.stdout.strip().splitlines()[-1])


def test_run_writes_a_complete_readable_run_directory(tmp_path):
    proc, run_dir = run_cli(tmp_path, "--rerun", "off")
    assert run_dir.parent == tmp_path / "aircraft_nmpc"
    assert json.loads((run_dir / "manifest.json").read_text())["status"] == "completed"
    with open(run_dir / "log.mcap", "rb") as f:  # the strict reader: summary and footer present
        reader = make_reader(f)
        summary = reader.get_summary()
        counts = {summary.channels[c].topic: k
                  for c, k in summary.statistics.channel_message_counts.items()}
        names = [m.name for m in reader.iter_metadata()]
    for topic in REQUIRED:
        assert counts[topic] == 100, topic  # 10 s / δ = 0.1 s: one message per update
    assert {"scenario", "versions", "signals"} <= set(names)
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["updates"] == 100 and metrics["fallbacks"] == 0
    resolved = (run_dir / "scenario.yaml").read_text()
    assert "seed: 0" in resolved and "rtol" in resolved  # defaults filled in


def test_overrides_reach_the_resolved_scenario(tmp_path):
    _, run_dir = run_cli(tmp_path, "--rerun", "off", "--quiet", "--seed", "7", "--duration", "1.0",
                         "--set", "controller.horizon=0.5")
    scn = read_mcap(run_dir / "log.mcap").scenario
    assert scn["seed"] == 7 and scn["duration"] == 1.0 and scn["controller"]["horizon"] == 0.5
    assert len(read_mcap(run_dir / "log.mcap").messages["/plant/u"]) == 10


def scenario(data, **changes):
    data = {**data, **changes}
    return Scenario.model_validate(data)


SIGNALS = ["/plant/y", "/plant/u", "/truth/x", "/truth/delta", "/truth/noise", "/controller/cost"]


def signals(run_dir):
    log = read_mcap(run_dir / "log.mcap")
    return {t: log.messages[t] for t in SIGNALS}


def test_same_seed_same_signals_other_seed_other_noise(tmp_path, aircraft_nmpc):
    noisy = {"type": "gaussian", "std": [0.02, 0.05], "clip": 0.1}
    a = execute(scenario(aircraft_nmpc, noise=noisy, seed=3), tmp_path, rerun="off")
    b = execute(scenario(aircraft_nmpc, noise=noisy, seed=3), tmp_path, rerun="off")
    c = execute(scenario(aircraft_nmpc, noise=noisy, seed=4), tmp_path, rerun="off")
    sa, sb, sc = signals(a.run_dir.path), signals(b.run_dir.path), signals(c.run_dir.path)
    assert sa == sb
    assert sa["/truth/noise"] != sc["/truth/noise"]
    omega = np.array([m["omega"] for m in sa["/truth/noise"]])
    assert np.all(np.linalg.norm(omega, axis=1) <= 0.1 + 1e-12) and np.any(omega != 0)


def test_uniform_ball_noise_stays_in_the_ball_and_fills_it(tmp_path, aircraft_nmpc):
    out = execute(scenario(aircraft_nmpc, noise={"type": "uniform_ball", "radius": 0.05}),
                  tmp_path, rerun="off")
    log = read_mcap(out.run_dir.path / "log.mcap")
    omega = np.array(log.field("/truth/noise", "omega"))
    norms = np.linalg.norm(omega, axis=1)
    assert norms.max() <= 0.05 and norms.max() > 0.04
    _, y = log.series("/plant/y", "y")
    _, x = log.series("/truth/x", "x")
    assert np.allclose(y - x, omega)  # the controller saw x + ω, nothing else


def test_undisturbed_loop_converges_inside_the_constraints(tmp_path, aircraft_nmpc):
    out = execute(scenario(aircraft_nmpc, disturbance={"type": "none"}), tmp_path, rerun="off")
    m = out.metrics
    assert out.status == "completed"
    assert m["final_state_norm"] < 1e-3
    assert m["max_violation.x1"] == 0 and m["max_violation.x2"] == 0 and m["max_violation.u"] == 0
    _, x = read_mcap(out.run_dir.path / "log.mcap").trajectory()
    assert np.abs(x).max() <= 2.0


def test_summed_and_state_dependent_disturbances_are_what_the_truth_logs(tmp_path, aircraft_nmpc):
    dist = [{"type": "affine_state", "matrix": [[0.3, 0.1], [0, -0.2]]},
            {"type": "sinusoid", "amplitude": [0.2, 0.2], "frequency": 0.2}]
    out = execute(scenario(aircraft_nmpc, disturbance=dist, duration=2.0), tmp_path, rerun="off")
    log = read_mcap(out.run_dir.path / "log.mcap")
    t, d = log.series("/truth/delta", "delta")
    _, x = log.series("/truth/x", "x")
    expect = x @ np.array([[0.3, 0.1], [0, -0.2]]).T + 0.2 * np.sin(0.4 * np.pi * t)[:, None]
    assert np.allclose(d, expect, atol=1e-12)


def wait_for(pred, timeout=60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def long_run(tmp_path, new_session=False):
    proc = subprocess.Popen(rampc_cmd("run", SCENARIOS / "aircraft_nmpc.yaml", "--out", tmp_path,
                                      "--rerun", "off", "--duration", "100000",
                                      "--set", "logging.flush_interval=0.05"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=new_session)
    runs = tmp_path / "aircraft_nmpc"
    assert wait_for(lambda: runs.exists() and any(runs.iterdir()))
    run_dir = next(runs.iterdir())
    assert wait_for(lambda: (run_dir / "log.mcap").exists()
                    and (run_dir / "log.mcap").stat().st_size > 50_000)
    return proc, run_dir


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_run_is_finalised_and_marked(tmp_path, sig):
    proc, run_dir = long_run(tmp_path)
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert Path(out.strip().splitlines()[-1]) == run_dir
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["status"] == "interrupted"
    assert manifest["interrupted_by"] == signal.Signals(sig).name
    with open(run_dir / "log.mcap", "rb") as f:  # finished properly: the strict reader opens it
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count > 100
    events = read_mcap(run_dir / "log.mcap").field("/controller/event", "message")
    assert any("interrupted" in e for e in events)


def strict_ok(path):
    try:
        with open(path, "rb") as f:
            make_reader(f).get_summary()
        return True
    except Exception:  # noqa: BLE001 - not finished (yet)
        return False


def test_sigkill_of_the_runner_still_leaves_a_complete_log(tmp_path):
    """The logger process finishes log.mcap when the runner dies; show reports the dead run."""
    proc, run_dir = long_run(tmp_path)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert wait_for(lambda: strict_ok(run_dir / "log.mcap"), timeout=60)
    log = read_mcap(run_dir / "log.mcap")
    assert not log.recovered and len(log.messages["/plant/u"]) > 10
    assert json.loads((run_dir / "manifest.json").read_text())["status"] == "running"
    show = rampc_in_process("show", run_dir)
    assert show.returncode == 0, show.stderr
    assert "stale" in show.stdout


@pytest.mark.slow
def test_sigkill_of_runner_and_logger_leaves_recoverable_data(tmp_path):
    proc, run_dir = long_run(tmp_path, new_session=True)
    time.sleep(0.3)
    os.killpg(proc.pid, signal.SIGKILL)  # the runner and its logger process together
    proc.wait(timeout=30)
    time.sleep(0.2)
    assert not strict_ok(run_dir / "log.mcap")  # no footer: the writer never finished
    log = read_mcap(run_dir / "log.mcap")
    assert log.recovered
    t, _ = log.series("/plant/u", "u")
    assert len(t) > 10
    assert np.allclose(np.diff(t), 0.1)  # what was recovered is contiguous
    show = rampc_in_process("show", run_dir)
    assert show.returncode == 0, show.stderr
    assert "stale" in show.stdout and "recovered" in show.stdout


def test_rerun_recording_reads_back_with_the_logged_scalars(tmp_path):
    _, run_dir = run_cli(tmp_path, "--rerun", "save")
    t, y = read_scalar_series(run_dir / "recording.rrd", "/plant/y")
    log = read_mcap(run_dir / "log.mcap")
    t_m, y_m = log.series("/plant/y", "y")
    assert y.shape == (100, 2)
    assert np.allclose(t, t_m) and np.allclose(y, y_m)
    _, st = read_scalar_series(run_dir / "recording.rrd", "/controller/solve_time")
    assert st.shape == (100, 1)


@pytest.mark.slow
def test_compare_reads_runs_from_mcap_and_plots(tmp_path):
    _, a = run_cli(tmp_path, "--rerun", "off")
    _, b = run_cli(tmp_path, "--rerun", "off", "--set", "controller.cost.R=[1.0]")
    (a / "metrics.json").unlink()  # compare must not need it
    proc = rampc_in_process("compare", a, b, "--format", "json", "--plot", tmp_path / "c.png")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    ma, mb = (r["metrics"] for r in data["runs"])
    assert ma["updates"] == mb["updates"] == 100
    assert mb["rms.u"] < ma["rms.u"]  # a heavier input weight gives smaller inputs
    assert (tmp_path / "c.png").stat().st_size > 10_000
    md = rampc_in_process("compare", a, b, "--format", "markdown")
    assert md.stdout.startswith("| metric |") and "total_cost" in md.stdout


@pytest.mark.slow
def test_shipped_scenarios_validate_and_catalogue_lists_components():
    files = sorted(SCENARIOS.glob("*.yaml"))
    proc = rampc_in_process("validate", *files)
    assert proc.returncode == 0, proc.stderr
    listing = rampc_in_process("list").stdout
    for name in ("aircraft", "nmpc", "sinusoid", "affine_state", "uniform_ball", "gaussian", "sim"):
        assert f"  {name} " in listing
    schema = json.loads(rampc_in_process("schema").stdout)
    assert "controller" in schema["properties"]


def installed_rampc() -> str:
    """The console script pip installed (next to the interpreter), as a user types it."""
    script = Path(sys.executable).parent / "rampc"
    assert script.exists(), f"no installed console script at {script} (pip install -e .)"
    return str(script)


def test_shipped_scenarios_travel_outside_the_repo(tmp_path):
    """From an empty directory: list, run by bare name, init a copy and run the copy (the
    installed console script lists and runs; init and the typo in this process, in that
    directory: where they run is under test, not how)."""
    rampc = installed_rampc()
    env = {**os.environ, "RAMPC_ARMED": "0"}
    listing = subprocess.run([rampc, "list", "scenarios"], cwd=tmp_path, capture_output=True,
                             text=True, timeout=60, env=env)
    assert listing.returncode == 0, listing.stderr
    shipped = sorted(p.stem for p in SCENARIOS.glob("*.yaml"))
    assert [line.split()[0] for line in listing.stdout.splitlines()[1:]] == shipped
    proc = subprocess.run([rampc, "run", "pincherx_reach", "--rerun", "off", "-q", "--duration", "1.5"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    run_dir = tmp_path / proc.stdout.strip().splitlines()[-1]
    assert run_dir.parent == tmp_path / "runs" / "pincherx_reach"
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert Path(manifest["scenario_file"]).read_text() == (SCENARIOS / "pincherx_reach.yaml").read_text()
    init = rampc_in_process("init", "my_reach", "--from", "pincherx_reach", cwd=tmp_path)
    assert init.returncode == 0, init.stderr
    copy = (tmp_path / "my_reach.yaml").read_text()
    assert "name: my_reach" in copy and copy.count("\n") == (SCENARIOS / "pincherx_reach.yaml").read_text().count("\n")
    again = rampc_in_process("init", "my_reach", cwd=tmp_path)
    assert again.returncode == 2 and "--force" in again.stderr  # never overwrites silently
    mine = subprocess.run([rampc, "run", "my_reach", "--rerun", "off", "-q", "--duration", "1.5"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert mine.returncode == 0, mine.stderr  # the local file wins over the shipped names
    assert (tmp_path / mine.stdout.strip().splitlines()[-1]).parent.name == "my_reach"
    ours = read_mcap(run_dir / "log.mcap").messages["/plant/y"]
    theirs = read_mcap(tmp_path / mine.stdout.strip().splitlines()[-1] / "log.mcap").messages["/plant/y"]
    assert ours == theirs  # the copy is the same experiment
    missing = rampc_in_process("run", "pincherx_rech", cwd=tmp_path)
    assert missing.returncode == 2 and "pincherx_reach" in missing.stderr
    assert "Traceback" not in missing.stderr


def test_list_prints_one_components_fields_defaults_and_units():
    proc = rampc_in_process("list", "crane")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("plant crane:")
    assert "x_max  [2.0, 1.0, 0.6, 2.0]" in proc.stdout and "[m, m/s, rad, rad/s]" in proc.stdout
    same = rampc_in_process("list", "plants", "crane")
    assert same.stdout == proc.stdout
    bad = rampc_in_process("list", "plants", "cran")
    assert bad.returncode == 2 and "known: aircraft" in bad.stderr


def test_run_output_planned_and_simulated_time_quiet_and_verbose(tmp_path):
    reach = rampc_in_process("run", SCENARIOS / "pincherx_reach.yaml", "--out", tmp_path,
                             "--rerun", "off")
    assert reach.returncode == 0, reach.stderr
    lines = reach.stdout.splitlines()
    assert "37.5 s simulated (planned)" in lines[0]
    # in the order they happened: start-up, the stop rule, then the summary of the run
    assert lines[1].startswith("info: explicit law: 3 blocks, 63 regions")
    assert lines[2].startswith("info: stop rule met") and "at t=8.250 s" in lines[2]
    assert lines[3].startswith("status: completed (stop_rule)")
    assert "at t = 8.25 s simulated of 37.5 s planned" in lines[3]  # the stop rule ended it
    plain, verbose, quiet = (rampc_in_process("run", SCENARIOS / "poly2_eampc.yaml", "--out", tmp_path,
                                              "--rerun", "off", "--duration", "0.5", *flag)
                             for flag in ([], ["-v"], ["-q"]))
    assert "(0.5 s simulated)" in plain.stdout
    assert "info: explicit law: 2 blocks, 24 regions (11 + 13), " in plain.stdout and "complete" in plain.stdout
    assert "Λ=" not in plain.stdout and "Λ=" in verbose.stdout  # theory constants: -v only
    assert len(quiet.stdout.splitlines()) == 1 and quiet.stderr == ""
    scn_yaml = (Path(quiet.stdout.strip()) / "scenario.yaml").read_text(encoding="utf-8")
    assert "\\u" not in scn_yaml and "θ = (x_k, σ_k)" in scn_yaml  # UTF-8, not escapes


def test_quiet_never_hides_an_error(tmp_path):
    proc = rampc_in_process("run", SCENARIOS / "pincherx_reach_hw.yaml", "--out", tmp_path,
                            "--rerun", "off", "-q", "--armed", "--set", f"backend.port={tmp_path}/no-such-port")
    assert proc.returncode == 1
    assert len(proc.stdout.splitlines()) == 1  # still only the run directory on stdout
    assert "error:" in proc.stderr and "no-such-port" in proc.stderr


def test_rerun_address_from_the_flag_or_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("RAMPC_RERUN_ADDR", "127.0.0.1:9")  # the discard port: nobody listens
    proc = rampc_in_process("run", SCENARIOS / "aircraft_nmpc.yaml", "--out", tmp_path,
                            "--rerun", "connect", "-q", "--duration", "0.3")
    assert proc.returncode == 0 and "no Rerun viewer at rerun+http://127.0.0.1:9/proxy" in proc.stderr
    flag = rampc_in_process("run", SCENARIOS / "aircraft_nmpc.yaml", "--out", tmp_path,
                            "--rerun", "connect", "-q", "--duration", "0.3",
                            "--rerun-addr", "127.0.0.1:7")
    assert "127.0.0.1:7/proxy" in flag.stderr  # the flag wins over the environment
    bad = rampc_in_process("run", SCENARIOS / "aircraft_nmpc.yaml", "--rerun-addr", "nohost")
    assert bad.returncode == 2 and "expected HOST:PORT" in bad.stderr


def test_mcap_schemas_declare_dialect_required_fields_and_units(tmp_path):
    _, run_dir = run_cli(tmp_path, "--rerun", "off", "-q", "--duration", "1")
    with open(run_dir / "log.mcap", "rb") as f:
        reader = make_reader(f)
        checked = set()
        for schema, channel, message in reader.iter_messages():
            s = json.loads(schema.data)
            msg = json.loads(message.data)
            assert s["$schema"] == "https://json-schema.org/draft/2020-12/schema"
            assert s["title"] == channel.topic
            assert set(s["required"]) <= set(msg) and set(msg) <= set(s["properties"])
            checked.add(channel.topic)
            if channel.topic == "/plant/y":
                assert s["properties"]["y"]["description"] == \
                    "measurement y = x + ω: x1 measured [rad], x2 measured [rad/s]"
            if channel.topic == "/truth/x":
                assert s["properties"]["x"]["description"] == "true state: x1 [rad], x2 [rad/s]"
    assert {"/plant/y", "/truth/x", "/controller/status", "/truth/segment"} <= checked


def all_commands():
    import click

    from rampc_cli.cli import cli

    def walk(cmd, path):
        yield path, cmd
        if isinstance(cmd, click.Group):
            for name, sub in cmd.commands.items():
                yield from walk(sub, [*path, name])

    return list(walk(cli, []))


@pytest.mark.parametrize("path", [" ".join(p) or "(rampc)" for p, _ in all_commands()])
def test_every_command_help_has_an_example(path):
    from click.testing import CliRunner

    from rampc_cli.cli import cli

    args = [] if path == "(rampc)" else path.split()
    res = CliRunner().invoke(cli, [*args, "--help"])
    assert res.exit_code == 0, res.output
    examples = [ln.strip() for ln in res.output.splitlines() if ln.strip().startswith("rampc ")]
    assert any(ln.startswith(f"rampc {' '.join(args)}".rstrip()) for ln in examples), \
        f"`rampc {path} --help` shows no example command line:\n{res.output}"


def test_shell_completion_as_documented():
    env = {**os.environ, "_RAMPC_COMPLETE": "bash_source"}
    src = subprocess.run([installed_rampc()], capture_output=True, text=True, timeout=60, env=env)
    assert src.returncode == 0 and "complete -o nosort -F _rampc_completion rampc" in src.stdout
    env = {**os.environ, "_RAMPC_COMPLETE": "bash_complete", "COMP_WORDS": "rampc run pincherx_r",
           "COMP_CWORD": "2"}
    comp = subprocess.run([installed_rampc()], capture_output=True, text=True, timeout=60, env=env,
                          cwd="/")
    assert "plain,pincherx_reach" in comp.stdout.splitlines()  # shipped names complete
