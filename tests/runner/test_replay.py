"""`rampc replay`: a run's recorded measurements through another controller, open-loop."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from rampc_cli.api import open_run
from rampc_cli.cli import cli
from rampc_cli.scenario import load_scenario


def invoke(*args):
    return CliRunner().invoke(cli, list(map(str, args)))


def test_replay_gives_what_the_other_controller_computes_on_the_recorded_measurements(tmp_path):
    res = invoke("run", "aircraft_nmpc", "--duration", "2", "--rerun", "off", "-q", "--out", tmp_path)
    src = Path(res.stdout.strip().splitlines()[-1])
    # the same controller reproduces the applied inputs exactly (the loop is deterministic)
    same = invoke("replay", src, "--out", tmp_path, "-q")
    assert same.exit_code == 0, same.output
    m = json.loads((Path(same.stdout.strip()) / "metrics.json").read_text())
    assert m["steps_compared"] == 20 and m["u_difference.max"] == 0.0
    # another horizon: /replay/u is what that controller, stepped on the recorded y, computes
    other = invoke("replay", src, "--set", "controller.horizon=0.5", "--out", tmp_path, "-q")
    assert other.exit_code == 0, other.output
    rep = open_run(other.stdout.strip())
    _, u_rep = rep.series("/replay/u", "u")
    t_y, y = open_run(src).series("/plant/y", "y")
    scn = load_scenario(str(src / "scenario.yaml"), ["controller.horizon=0.5"])
    ctrl = scn.controller.build(scn.plant.build())
    ctrl.reset(scn.seed)
    expected = np.array([ctrl.step(t, yk).u for t, yk in zip(t_y, y)])
    assert np.array_equal(u_rep, expected)
    _, u_rec = rep.series("/plant/u", "u")
    assert np.array_equal(u_rec, open_run(src).series("/plant/u", "u")[1])
    assert np.max(np.abs(u_rep - u_rec)) > 0.1
    assert json.loads((rep.path / "manifest.json").read_text())["replay_of"] == str(src)


def test_a_controller_that_cannot_run_on_the_record_fails_honestly(tmp_path):
    res = invoke("run", "aircraft_nmpc", "--duration", "1", "--rerun", "off", "-q", "--out", tmp_path)
    src = Path(res.stdout.strip().splitlines()[-1])
    bad = invoke("replay", src, "--set", "controller=ampc", "--out", tmp_path)  # T_s = 0.01 ≠ δ = 0.1
    assert bad.exit_code == 1 and "estimator sampled after 0.1 s" in bad.output
    d = Path(bad.stdout.strip().splitlines()[-1])
    assert json.loads((d / "manifest.json").read_text())["status"] == "failed" and (d / "error.txt").exists()
    res = invoke("replay", tmp_path / "nope")
    assert res.exit_code == 2 and res.output.count("\n") == 1
