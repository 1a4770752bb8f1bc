"""Sweeps: local pool vs a real Dask LocalCluster, failures, kill + resume, aggregation."""

import json
import os
import signal
import subprocess
import time

import pytest

from conftest import SCENARIOS, rampc_cmd, rampc_in_process
from rampc_cli.sweep.summary import point_done

SCN = SCENARIOS / "aircraft_nmpc.yaml"
NOISE = ["--set", "noise.type=uniform_ball", "--set", "noise.radius=0.05"]
TIMING = ("solve_time",)
FAULT = "RAMPC_SWEEP_TEST_FAULT"  # rampc_cli.sweep.warm: {"p0003": "hang"} keeps a sweep alive


def with_hang(point):
    """The environment of a sweep that stays alive at ``point`` (it hangs) until it is killed."""
    return {**os.environ, FAULT: json.dumps({point: "hang"})}


def sweep(tmp_path, *args, timeout=300):
    proc = subprocess.run(rampc_cmd("sweep", SCN, "--out", tmp_path, *args), capture_output=True,
                          text=True, timeout=timeout)
    return proc


def state(path):
    return json.loads((path / "sweep.json").read_text())


def deterministic(metrics):
    return {k: v for k, v in metrics.items() if not k.startswith(TIMING)}


@pytest.mark.slow
def test_local_and_dask_give_identical_metrics(tmp_path):
    pytest.importorskip("dask.distributed")
    common = ["--seeds", "0..3", "--grid", "controller.horizon=0.5,1.5", "--duration", "1.0", *NOISE]
    a = sweep(tmp_path, *common, "--name", "local", "--executor", "local", "--workers", "2")
    assert a.returncode == 0, a.stderr
    b = sweep(tmp_path, *common, "--name", "dask", "--executor", "dask", "--workers", "2")
    assert b.returncode == 0, b.stderr
    sa, sb = state(tmp_path / "local"), state(tmp_path / "dask")
    assert [p["status"] for p in sa["points"]] == ["completed"] * 8
    assert len(sa["points"]) == len(sb["points"]) == 8
    for pa, pb in zip(sa["points"], sb["points"]):
        assert (pa["grid"], pa["seed"]) == (pb["grid"], pb["seed"])
        assert deterministic(pa["metrics"]) == deterministic(pb["metrics"])
    # different seeds did give different noise, so the comparison above is not vacuous
    costs = {p["metrics"]["total_cost"] for p in sa["points"]}
    assert len(costs) == 8
    # a point is reproduced exactly by `rampc run --seed S --set …`
    p = sa["points"][5]
    run = rampc_in_process("run", SCN, "--out", tmp_path / "single", "--rerun", "off", "-q",
                           "--duration", "1.0", *NOISE, "--seed", p["seed"],
                           *sum((["--set", f"{k}={v}"] for k, v in p["grid"].items()), []))
    assert run.returncode == 0, run.stderr
    run_dir = run.stdout.strip().splitlines()[-1]
    single = json.loads(open(f"{run_dir}/metrics.json").read())
    assert deterministic(single) == deterministic(p["metrics"])


def test_a_failing_point_is_reported_and_the_others_finish(tmp_path):
    proc = sweep(tmp_path, "--seeds", "0,1", "--grid", "disturbance.amplitude=[1,1],[1e308,1e308]",
                 "--duration", "0.5", "--workers", "2")
    assert proc.returncode == 1, proc.stderr
    s = state(tmp_path / "aircraft_nmpc-sweep")
    by_amp = {}
    for p in s["points"]:
        by_amp.setdefault(p["grid"]["disturbance.amplitude"], []).append(p)
    assert [p["status"] for p in by_amp["[1,1]"]] == ["completed", "completed"]
    assert [p["status"] for p in by_amp["[1e308,1e308]"]] == ["failed", "failed"]
    assert all("simulation" in p["error"] for p in by_amp["[1e308,1e308]"])
    assert s["status"] == "completed_with_failures"
    assert "failed points:" in proc.stdout


def test_a_bad_grid_value_is_a_scenario_error_before_anything_runs(tmp_path):
    proc = rampc_in_process("sweep", SCN, "--out", tmp_path, "--grid", "controller.horizon=1.5,abc")
    assert proc.returncode == 2
    assert "--grid controller.horizon=abc: controller.horizon: Input should be a valid number" in proc.stderr
    assert not (tmp_path / "aircraft_nmpc-sweep").exists()
    proc = rampc_in_process("sweep", SCN, "--out", tmp_path, "--seeds", "3..1")
    assert proc.returncode == 2 and "range 3..1 is empty" in proc.stderr


@pytest.mark.slow
def test_killed_sweep_resumes_and_runs_only_the_missing_points(tmp_path):
    """SIGKILL of the sweep and its worker while p0002 runs (p0004 would hang: the sweep cannot
    finish before it is killed, however fast the machine); --resume runs only what is missing."""
    args = ["--seeds", "0..7", "--duration", "10", "--workers", "1", *NOISE]
    proc = subprocess.Popen(rampc_cmd("sweep", SCN, "--out", tmp_path, *args), env=with_hang("p0004"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    sweep_dir = tmp_path / "aircraft_nmpc-sweep"
    end = time.monotonic() + 120  # one point at a time: p0002 started, so p0000 and p0001 ended
    while not (sweep_dir / "p0002" / "manifest.json").exists() and time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()[1]
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker: nothing finishes cleanly
    proc.wait(timeout=30)
    # the points' own files are the truth (sweep.json is rewritten at most once a second)
    before = {d.name: done for d in sorted(sweep_dir.glob("p*")) if (done := point_done(d))}
    assert 2 <= len(before) < 8 and {"p0000", "p0001"} <= set(before), sorted(before)
    created = {n: json.loads((sweep_dir / n / "manifest.json").read_text())["created"] for n in before}
    again = sweep(tmp_path, *args, "--resume")
    assert again.returncode == 0, again.stderr
    after = state(sweep_dir)["points"]
    assert [p["status"] for p in after] == ["completed"] * 8
    for p in after:
        manifest = json.loads((sweep_dir / p["name"] / "manifest.json").read_text())
        if p["name"] in before:  # not re-run: same run directory, same metrics
            assert p.get("resumed") and manifest["created"] == created[p["name"]]
            assert p["metrics"] == before[p["name"]]["metrics"]
        else:
            assert not p.get("resumed")
    # without --resume an existing sweep is not overwritten
    refused = sweep(tmp_path, *args)
    assert refused.returncode == 2 and "--resume" in refused.stderr


@pytest.mark.slow
def test_compare_aggregates_a_sweep_and_plots_it(tmp_path):
    proc = sweep(tmp_path, "--seeds", "0..2", "--grid", "controller.cost.R=[0.01],[1.0]",
                 "--duration", "1.0", *NOISE)
    assert proc.returncode == 0, proc.stderr
    sweep_dir = tmp_path / "aircraft_nmpc-sweep"
    out = rampc_in_process("compare", sweep_dir, "--format", "json", "--metric", "rms.u",
                           "--plot", tmp_path / "s.png")
    assert out.returncode == 0, out.stderr
    groups = json.loads(out.stdout)["groups"]
    assert [g["completed"] for g in groups] == [3, 3]
    for g in groups:
        vals = [p["metrics"]["rms.u"] for p in state(sweep_dir)["points"]
                if p["grid"] == g["grid"]]
        s = g["metrics"]["rms.u"]
        assert s["min"] == min(vals) and s["max"] == max(vals)
        assert s["mean"] == pytest.approx(sum(vals) / 3)
    assert groups[1]["metrics"]["rms.u"]["mean"] < groups[0]["metrics"]["rms.u"]["mean"]
    assert (tmp_path / "s.png").stat().st_size > 10_000
    seeds_only = sweep(tmp_path, "--seeds", "0..2", "--duration", "1.0", "--name", "mc", *NOISE)
    assert seeds_only.returncode == 0, seeds_only.stderr
    plot = rampc_in_process("compare", tmp_path / "mc", "--plot", tmp_path / "mc.png")
    assert plot.returncode == 0, plot.stderr
    assert (tmp_path / "mc.png").stat().st_size > 10_000


def live_children(pid):
    import psutil

    try:
        return [c for c in psutil.Process(pid).children(recursive=True) if c.is_running()]
    except psutil.NoSuchProcess:
        return []


@pytest.mark.slow
def test_sweep_lock_refuses_a_second_process_and_a_killed_sweep_is_interrupted_then_resumed(tmp_path):
    """Issue 16 item 5: one live process per sweep folder; SIGKILL → `interrupted`, the
    workers die with the sweep, and --resume gives the metrics of an uninterrupted sweep."""
    import psutil

    args = ["--seeds", "0..3", "--duration", "5", "--workers", "1", *NOISE]
    proc = subprocess.Popen(rampc_cmd("sweep", SCN, "--out", tmp_path, *args), env=with_hang("p0001"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # alive until killed
    sweep_dir = tmp_path / "aircraft_nmpc-sweep"
    end = time.monotonic() + 120
    while not (sweep_dir / "p0000" / "manifest.json").exists() and time.monotonic() < end:
        time.sleep(0.1)
    try:
        workers = live_children(proc.pid)
        assert workers, "the sweep has a worker process"
        for extra in (["--resume"], []):  # refused while the owner lives, with or without --resume
            second = rampc_in_process("sweep", SCN, "--out", tmp_path, *args, *extra)
            assert second.returncode == 2, second.stderr
            assert f"this sweep is being run by process {proc.pid}" in second.stderr, second.stderr
        assert proc.poll() is None, "the sweep ended before it could be killed"
    finally:
        proc.kill()  # SIGKILL of the sweep process only, not of its group
        proc.wait(timeout=30)
    gone, alive = psutil.wait_procs(workers, timeout=60)  # returns as soon as they are gone
    assert not alive, f"workers outlived the sweep: {alive}"
    # the record is still "running"; show/compare say what is true
    assert state(sweep_dir)["status"] == "running"
    shown = rampc_in_process("compare", sweep_dir, "--format", "json")
    assert shown.returncode == 0 and json.loads(shown.stdout)["status"] == "interrupted", shown.stdout
    again = sweep(tmp_path, *args, "--resume")
    assert again.returncode == 0, again.stderr
    resumed = state(sweep_dir)
    assert resumed["status"] == "completed"
    whole = sweep(tmp_path, *args[:-len(NOISE) - 2], "--workers", "2", *NOISE, "--name", "whole")
    assert whole.returncode == 0, whole.stderr
    reference = state(tmp_path / "whole")
    for a, b in zip(resumed["points"], reference["points"]):
        assert a["status"] == b["status"] == "completed"
        assert deterministic(a["metrics"]) == deterministic(b["metrics"])
    assert json.loads((sweep_dir / "summary.json").read_text())["groups"][0]["completed"] == 4


def test_aggregation_counts_only_points_whose_own_files_say_completed(tmp_path):
    proc = sweep(tmp_path, "--seeds", "0..2", "--duration", "0.5", "--workers", "1", *NOISE)
    assert proc.returncode == 0, proc.stderr
    sweep_dir = tmp_path / "aircraft_nmpc-sweep"
    (sweep_dir / "p0001" / "metrics.json").write_text('{"updates": 0}')  # half-written / damaged
    manifest = json.loads((sweep_dir / "p0002" / "manifest.json").read_text())
    (sweep_dir / "p0002" / "manifest.json").write_text(json.dumps({**manifest, "status": "running"}))
    shown = rampc_in_process("compare", sweep_dir, "--format", "json")
    assert shown.returncode == 0, shown.stderr
    group = json.loads(shown.stdout)["groups"][0]
    assert group["completed"] == 1 and group["seeds"] == [0]
    assert group["metrics"]["updates"]["min"] == group["metrics"]["updates"]["max"] == 5
