"""Warm workers (issue 26): points run in long-lived worker processes; a point that
segfaults, exits or hangs is recorded failed and its worker replaced while the others go
on; ``--log summary`` gives the metrics of ``rampc run`` without the MCAP; the Parquet
table; the same path on a real Dask cluster (``dask scheduler`` + ``dask worker``)."""

import json
import os
import socket
import subprocess
import sys

import pytest

from conftest import SCENARIOS, rampc_cmd, rampc_in_process

SCN = SCENARIOS / "aircraft_nmpc.yaml"
NOISE = ["--set", "noise.type=uniform_ball", "--set", "noise.radius=0.05"]
FAULTS = {"p0001": "segv", "p0003": "hang", "p0004": "exit"}
# the hang is endless, so the limit only has to exceed what a good point takes: a cold one
# (its worker builds the NMPC) takes ~1 s here, 0.02 s warm; the limit is the margin a
# loaded machine needs, and is all the hung point costs the test
POINT_LIMIT_S = 8


def state(path):
    return json.loads((path / "sweep.json").read_text())


def deterministic(metrics):
    return {k: v for k, v in metrics.items() if not k.startswith("solve_time")}


def single_run(tmp_path, point, duration):
    """The point as a `rampc run` (in this process: its metrics are under test, not a process)."""
    run = rampc_in_process("run", SCN, "--out", tmp_path / "single", "--rerun", "off", "-q",
                           "--duration", duration, *NOISE, "--seed", point["seed"])
    assert run.returncode == 0, run.stderr
    run_dir = run.stdout.strip().splitlines()[-1]
    return json.loads(open(f"{run_dir}/metrics.json").read())


def gone(pid):
    import psutil

    try:
        return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


@pytest.mark.slow
def test_a_crashing_or_hanging_point_fails_alone_and_its_worker_is_replaced(tmp_path):
    env = {**os.environ, "RAMPC_SWEEP_TEST_FAULT": json.dumps(FAULTS)}
    proc = subprocess.Popen(rampc_cmd("sweep", SCN, "--out", tmp_path, "--seeds", "0..9", "--duration",
                                      "0.5", "--workers", "2", "--point-timeout", POINT_LIMIT_S,
                                      "--log", "summary", *NOISE),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:  # while the hung point waits out its limit: single `rampc run`s of seeds 0 and 9
        singles = {seed: single_run(tmp_path, {"seed": seed}, "0.5") for seed in (0, 9)}
        _, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err  # completed with failures
    s = state(tmp_path / "aircraft_nmpc-sweep")
    by_name = {p["name"]: p for p in s["points"]}
    assert "SIGSEGV" in by_name["p0001"]["error"]
    assert f"time limit of {POINT_LIMIT_S} s" in by_name["p0003"]["error"]
    assert "exited (code 3)" in by_name["p0004"]["error"]
    done = [p for p in s["points"] if p["name"] not in FAULTS]
    assert [p["status"] for p in done] == ["completed"] * 7
    # warm: 7 points on at most 2 + 3 worker processes, so some worker ran several
    pids = [p["worker_pid"] for p in done]
    assert len(set(pids)) < len(pids)
    assert all(gone(pid) for pid in pids), "a worker outlived the sweep"
    # each point's metrics are those of a single `rampc run` of it
    for p in (done[0], done[-1]):
        assert deterministic(p["metrics"]) == deterministic(singles[p["seed"]])
    # --log summary: manifest and metrics, no MCAP
    point_dir = tmp_path / "aircraft_nmpc-sweep" / done[0]["name"]
    assert not (point_dir / "log.mcap").exists()
    assert json.loads((point_dir / "manifest.json").read_text())["log"] == "summary"


@pytest.mark.slow
def test_the_parquet_table_is_what_open_sweep_reads(tmp_path):
    pytest.importorskip("pyarrow")
    from rampc_cli.api import open_sweep
    from rampc_cli.sweep.table import read_points

    proc = subprocess.run(rampc_cmd("sweep", SCN, "--out", tmp_path, "--seeds", "0..3", "--grid",
                                    "controller.horizon=0.5,1.5", "--duration", "0.5", "--workers",
                                    "2", "--log", "summary", *NOISE),
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    sweep_dir = tmp_path / "aircraft_nmpc-sweep"
    s = state(sweep_dir)
    table = read_points(sweep_dir)
    assert sorted(table) == sorted(p["name"] for p in s["points"])
    for p in s["points"]:
        row = table[p["name"]]
        assert (row["seed"], row["grid"], row["status"]) == (p["seed"], p["grid"], "completed")
        assert row["metrics"] == p["metrics"]
    sw = open_sweep(sweep_dir)  # no MCAP to recompute from: the table is the source
    assert [r["metrics"] for r in sw.rows] == [p["metrics"] for p in s["points"]]
    assert sw.records()[5]["controller.horizon"] == 1.5  # typed as the schema types it


def free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.mark.slow
def test_a_sweep_on_a_real_dask_cluster_runs_in_warm_workers(tmp_path):
    """`dask scheduler` and `dask worker --nworkers 2` processes on 127.0.0.1 (ports of the
    test's own); a segfaulting point costs one warm worker, not a Dask worker."""
    pytest.importorskip("dask.distributed")
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "RAMPC_SWEEP_TEST_FAULT": json.dumps({"p0002": "segv"})}
    log = open(tmp_path / "dask.log", "w")
    started = [subprocess.Popen([*dask, "--host", "127.0.0.1", "--port", str(port),
                                 "--dashboard-address", "127.0.0.1:0"], stdout=log, stderr=log,
                                start_new_session=True)]
    try:
        started.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "2",
             "--nthreads", "1", "--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0"],
            stdout=log, stderr=log, env=env, start_new_session=True))
        args = ["--seeds", "0..7", "--duration", "0.5", *NOISE]
        proc = subprocess.run(rampc_cmd("sweep", SCN, "--out", tmp_path, "--name", "dask",
                                        "--executor", "dask", "--address", address, *args),
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 1, proc.stderr + (tmp_path / "dask.log").read_text()[-3000:]
    finally:
        for p in reversed(started):
            os.killpg(p.pid, 15)
        for p in started:
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, 9)
                p.wait(timeout=30)
        log.close()
    s = state(tmp_path / "dask")
    by_name = {p["name"]: p for p in s["points"]}
    assert "SIGSEGV" in by_name["p0002"]["error"]
    done = [p for p in s["points"] if p["name"] != "p0002"]
    assert [p["status"] for p in done] == ["completed"] * 7
    pids = [p["worker_pid"] for p in done]
    assert len(set(pids)) <= 3  # two Dask workers' warm workers, one of them replaced once
    ref = subprocess.run(rampc_cmd("sweep", SCN, "--out", tmp_path, "--name", "local", *args),
                         capture_output=True, text=True, timeout=600)
    assert ref.returncode == 0, ref.stderr
    for a, b in zip(done, [p for p in state(tmp_path / "local")["points"] if p["name"] != "p0002"]):
        assert deterministic(a["metrics"]) == deterministic(b["metrics"])
    assert all(gone(p.pid) for p in started)
    assert all(gone(pid) for pid in pids), "a warm worker outlived its Dask worker"


@pytest.mark.slow
def test_points_sharing_a_memoised_solver_give_the_metrics_of_single_runs(tmp_path, monkeypatch):
    """crane_lampc (IPOPT and an L-BFGS SQP, built once in the one worker and reused by the
    next points) against fresh `rampc run`s, which build their own."""
    scn = SCENARIOS / "crane_lampc.yaml"
    args = ["--duration", "0.5", "--set", "noise.type=uniform_ball", "--set", "noise.radius=0.01"]
    proc = subprocess.run(rampc_cmd("sweep", scn, "--out", tmp_path, "--seeds", "0..2", "--workers",
                                    "1", "--log", "summary", *args),
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    points = state(tmp_path / "crane_lampc-sweep")["points"]
    assert len({p["worker_pid"] for p in points}) == 1
    monkeypatch.setenv("RAMPC_NO_SOLVER_MEMO", "1")  # each single run builds its own solvers
    for p in points[1:]:
        run = rampc_in_process("run", scn, "--out", tmp_path / "single", "--rerun", "off", "-q",
                               *args, "--seed", p["seed"])
        assert run.returncode == 0, run.stderr
        single = json.loads(open(f"{run.stdout.strip().splitlines()[-1]}/metrics.json").read())
        assert deterministic(p["metrics"]) == deterministic(single)
