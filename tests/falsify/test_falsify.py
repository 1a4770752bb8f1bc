"""``rampc falsify``: the candidates lie in the class the scenario declares (checked on the
signals themselves, densely), bad input is one line and exit 2, a guaranteed scenario gives
nothing within a small budget, and what is found is reproduced by ``rampc run`` on the file.

The CLI runs in this process (``rampc_in_process``: no signal or process boundary is under
test here); its candidates still run in worker processes (the sweep's warm pool). The Dask
search runs in a subprocess of its own: its cluster lives and dies with that process."""

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import SCENARIOS, rampc_cmd, rampc_in_process
from rampc_cli.backends.disturbances import build_disturbance
from rampc_cli.backends.noise import MultisineNoiseConfig
from rampc_cli.falsify.objective import margin
from rampc_cli.falsify.space import assumption_class, decode
from rampc_cli.record.mcap_read import read_mcap
from rampc_cli.scenario import load_scenario

TUBE, CRANE, POLY2 = (SCENARIOS / f"{n}.yaml" for n in ("aircraft_tube", "crane_lampc", "poly2_eampc"))


def falsify(tmp_path, *args):
    proc = rampc_in_process("falsify", *args, "--out", tmp_path)
    return proc, (sorted(tmp_path.glob("*-falsify*")) or [None])[-1]


def reproduce(folder, out):
    """``rampc run`` on the counterexample file the search wrote; its run directory."""
    run = rampc_in_process("run", folder / "counterexample.yaml", "--out", out, "--rerun", "off", "-q")
    assert run.returncode == 0, run.stderr
    return Path(run.stdout.strip().splitlines()[-1])


def test_disturbance_candidates_stay_in_the_tube_class_on_the_dense_signal():
    scn = load_scenario(str(TUBE))
    plant = scn.plant.build()
    cls = assumption_class(scn, plant)
    unc = scn.controller.uncertainty
    assert cls.delta_sup == unc.b_delta and cls.delta_rate == min(unc.l_t, unc.b_delta_t)
    assert cls.dims["noise"] == 0 and cls.dims["x0"] == 2
    rng = np.random.default_rng(1)
    ts = np.linspace(0.0, 20.0, 20_001)
    for _ in range(8):
        z = rng.random(cls.dimension)
        z[0] = 1.0  # full gain: on the boundary of the class
        cand = decode(z, cls)
        from rampc_cli.backends.disturbances import MultisineConfig

        delta = build_disturbance(MultisineConfig.model_validate(cand.disturbance), 2)
        d = np.array([delta(t, None) for t in ts])
        assert np.linalg.norm(d, axis=1).max() <= unc.b_delta
        rate = np.linalg.norm(np.diff(d, axis=0), axis=1).max() / (ts[1] - ts[0])
        assert rate <= cls.delta_rate * (1 + 1e-6)
        assert all(lo <= v <= hi for v, lo, hi in zip(cand.x0, cls.x0_lower, cls.x0_upper))
    # the scaling is tight: one bound is active at full gain
    from rampc_cli.backends.disturbances import MultisineConfig

    b = MultisineConfig.model_validate(cand.disturbance).delta_bounds(plant.X.lower, plant.X.upper)
    assert max(b.sup / cls.delta_sup, b.dt[1] / cls.delta_rate) == pytest.approx(1.0, rel=1e-6)


def test_noise_candidates_stay_in_the_lampc_noise_bound():
    scn = load_scenario(str(CRANE))
    cls = assumption_class(scn, scn.plant.build())
    assert cls.noise_radius == scn.controller.noise_bound == 0.05 and cls.dims["disturbance"] == 0
    rng = np.random.default_rng(2)
    for _ in range(10):
        cand = decode(rng.random(cls.dimension), cls)
        draw = MultisineNoiseConfig.model_validate(cand.noise).build(4, None)
        w = np.array([draw() for _ in range(3000)])
        assert np.linalg.norm(w, axis=1).max() <= 0.05


def test_margin_is_negative_exactly_outside_the_box():
    assert margin([[0.5, 0.0]], [-1, -1], [1, 1]) == pytest.approx(0.5)
    assert margin([[1.2, 0.0]], [-1, -1], [1, 1]) == pytest.approx(-0.2)


@pytest.mark.parametrize("spec, says", [("always (abs(x1) <= ", "Syntax"),
                                        ("always (abs(q) <= 2)", "unknown signal 'q'")])
def test_a_bad_spec_is_one_line_and_exit_2(tmp_path, spec, says):
    proc, folder = falsify(tmp_path, TUBE, "--spec", spec, "--budget", "4")
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0] and "Traceback" not in proc.stderr
    assert folder is None  # refused before anything ran


@pytest.mark.slow
@pytest.mark.parametrize("name", ["aircraft_tube", "poly2_eampc_certified", "ode_ampc_certified"])
def test_a_guaranteed_scenario_breaks_nothing_in_a_small_budget(tmp_path, name):
    path = SCENARIOS / f"{name}.yaml"
    check = rampc_in_process("check", path)
    assert "verdict: guaranteed" in check.stdout
    proc, folder = falsify(tmp_path, path, "--budget", "8", "--popsize", "4")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.startswith("nothing broke in 8 candidates")
    report = json.loads((folder / "falsify.json").read_text())
    assert not report["broken"] and len(report["candidates"]) == 8 and len(report["generations"]) == 2
    assert all(c["score"]["objective"] > 0 for c in report["candidates"])
    assert (folder / "falsify.png").stat().st_size > 1000 and (folder / "closest.yaml").is_file()
    assert "generation 1: 8/8 runs" in proc.stderr


@pytest.mark.slow
def test_poly2_eampc_with_the_example_tightening_is_broken_and_the_file_reproduces_it(tmp_path):
    proc, folder = falsify(tmp_path, POLY2, "--set", "controller.tightening=example", "--x0-radius",
                           "0.3", "--budget", "60")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert proc.stdout.startswith("broken: monitor ") and "counterexample.yaml" in proc.stdout
    report = json.loads((folder / "falsify.json").read_text())
    best = report["best"]
    name = best["score"]["worst"].split()[1]
    x0 = json.loads(best["sets"][0].partition("=")[2])
    assert np.abs(x0).max() <= 4.85  # inside Theorem 1's x(t0) ∈ X ⊖ B(Tφ(T))
    metrics = json.loads((reproduce(folder, tmp_path / "rep") / "metrics.json").read_text())
    assert metrics[f"monitors.{name}.violations"] > 0
    assert metrics[f"monitors.{name}.worst_ratio"] == pytest.approx(1.0 - best["score"]["objective"], rel=1e-9)


@pytest.mark.slow
def test_an_stl_spec_is_falsified_with_its_rtamt_robustness(tmp_path):
    # x2 starts in [−4.5, −2.5] (x0 ± 0.2·5; beyond about −3.8 the first problem is
    # infeasible: outside the class) and decays: the spec fails for x2(0) < −3.6
    spec = "always (abs(x2) <= 3.6)"
    proc, folder = falsify(tmp_path, POLY2, "--spec", spec, "--x0-radius", "0.2", "--budget", "30")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert f"spec '{spec}' violated" in proc.stdout
    report = json.loads((folder / "falsify.json").read_text())
    best = report["best"]
    _, x = read_mcap(reproduce(folder, tmp_path / "rep") / "log.mcap").trajectory()
    truth = 3.6 - np.abs(x[:, 1]).max()  # the robustness of `always (|x2| ≤ 3.6)`, by hand
    assert truth < 0 and best["score"]["terms"]["spec"] == pytest.approx(truth, abs=1e-9)


SEARCH = (POLY2, "--budget", "4", "--popsize", "2", "--seed", "3", "--workers", "2", "-q")  # two generations


def candidates(folder) -> list[dict]:
    return json.loads((folder / "falsify.json").read_text())["candidates"]


@pytest.fixture(scope="module")
def local_search(tmp_path_factory):
    """The candidates of the SEARCH on the local executor, made once: the determinism and the
    Dask tests compare against it."""
    proc, folder = falsify(tmp_path_factory.mktemp("local"), *SEARCH)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return candidates(folder)


@pytest.mark.slow
def test_the_search_is_deterministic_for_a_seed(tmp_path, local_search):
    # the two candidates of a generation run on two workers and may finish in either order
    again = candidates(falsify(tmp_path / "again", *SEARCH)[1])
    assert len(again) == len(local_search) == 4
    assert [c["sets"] for c in again] == [c["sets"] for c in local_search]
    assert [c["score"]["objective"] for c in again] == [c["score"]["objective"] for c in local_search]
    other = falsify(tmp_path / "other", POLY2, "--budget", "2", "--popsize", "2", "--seed", "8", "-q")[1]
    assert candidates(other)[0]["sets"] != local_search[0]["sets"]


@pytest.mark.slow
def test_dask_and_local_executors_give_the_same_search(tmp_path, local_search):
    pytest.importorskip("dask.distributed")
    # a subprocess: the local Dask cluster (scheduler and worker processes) dies with it
    proc = subprocess.run(rampc_cmd("falsify", *SEARCH, "--executor", "dask", "--out", tmp_path),
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    dask = candidates(sorted(tmp_path.glob("*-falsify*"))[-1])  # two generations: run() twice
    assert len(dask) == len(local_search) == 4
    assert [c["sets"] for c in dask] == [c["sets"] for c in local_search]
    assert [c["score"]["objective"] for c in dask] == [c["score"]["objective"] for c in local_search]


@pytest.mark.slow
def test_crane_lampc_loses_feasibility_from_an_x0_in_a_wider_box(tmp_path):
    # the heuristic back-off of crane_lampc (rampc check: heuristic) is not recursively feasible;
    # the third candidate of seed 0 (of a first generation of 14) loses it
    proc, folder = falsify(tmp_path, CRANE, "--x0-radius", "0.5", "--budget", "3", "--duration", "2")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "recursive feasibility lost" in proc.stdout
    metrics = json.loads((reproduce(folder, tmp_path / "rep") / "metrics.json").read_text())
    assert metrics["fallbacks"] >= 1
