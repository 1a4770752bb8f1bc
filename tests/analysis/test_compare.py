"""`rampc compare` knows what it compares: labels from the differences, plants kept apart,
constraint bounds on the plots, sweeps accepted by show and compare."""

import json

import numpy as np
import pytest

from conftest import SCENARIOS, rampc_in_process
from rampc_cli.analysis.compare import _bounds, differences, labels, load_runs, plot
from rampc_cli.scenario import load_scenario


def resolved(name, *sets):
    return load_scenario(str(SCENARIOS / f"{name}.yaml"), sets).resolved()


def run(tmp_path, name, *args):
    proc = rampc_in_process("run", SCENARIOS / f"{name}.yaml", "--out", tmp_path, "-q",
                            "--rerun", "off", "--duration", "1", *args)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip().splitlines()[-1]


def test_labels_name_what_differs():
    ampc, nmpc = resolved("aircraft_ampc"), resolved("aircraft_nmpc")
    # the ampc-only fields (uncertainty, T_s, …) come with the type: not listed
    assert differences([ampc, nmpc]) == ["controller.type"]
    assert labels([ampc, nmpc]) == ["ampc", "nmpc"]
    a, b = resolved("aircraft_nmpc"), resolved("aircraft_nmpc", "seed=3", "controller.horizon=0.5")
    # keys by their shortest unambiguous suffix, every value in full
    assert labels([a, b]) == ["seed=0, horizon=1.5", "seed=3, horizon=0.5"]
    r = resolved("aircraft_nmpc", "controller.cost.R=[1.0]")
    assert labels([a, r]) == ["R=[0.01]", "R=[1.0]"]
    # many runs, many keys: each names what it departs from the common value in
    n = resolved("aircraft_nmpc", "noise.type=uniform_ball", "noise.radius=0.05")
    assert labels([a, b, r, n]) == ["aircraft_nmpc", "seed=3, horizon=0.5", "R=[1.0]",
                                    "noise.type=uniform_ball"]
    assert labels([a, a]) == ["aircraft_nmpc #1", "aircraft_nmpc #2"]  # nothing differs
    # an aircraft and a crane differ in nearly everything: their names say it
    assert labels([a, resolved("crane_nmpc")]) == ["aircraft_nmpc", "crane_nmpc"]


def test_compare_refuses_to_overlay_different_plants_and_labels_by_controller(tmp_path):
    air_ampc, air_nmpc = run(tmp_path, "aircraft_ampc"), run(tmp_path, "aircraft_nmpc")
    crane = run(tmp_path, "crane_nmpc")
    png = tmp_path / "mixed.png"
    proc = rampc_in_process("compare", air_nmpc, crane, "--plot", png)
    assert proc.returncode == 2 and not png.exists()
    assert "cannot overlay runs of different plants" in proc.stderr
    assert "aircraft (n=2, m=1)" in proc.stderr and "crane (n=4, m=1)" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert "total_cost" in proc.stdout and "rms.x1" not in proc.stdout  # shared metrics only
    table = rampc_in_process("compare", air_nmpc, crane)
    assert table.returncode == 0 and "different plants" in table.stderr
    ok = rampc_in_process("compare", air_ampc, air_nmpc, "--format", "json", "--plot",
                          tmp_path / "ok.png")
    assert ok.returncode == 0, ok.stderr
    data = json.loads(ok.stdout)
    assert [r["label"] for r in data["runs"]] == ["ampc", "nmpc"]
    assert data["differences"] == ["controller.type"]
    assert (tmp_path / "ok.png").stat().st_size > 10_000


def test_overlay_draws_each_constraint_bound(tmp_path, monkeypatch):
    import matplotlib.figure

    runs = load_runs([run(tmp_path, "crane_nmpc"), run(tmp_path, "crane_nmpc", "--seed", "2")])
    assert [r.label for r in runs] == ["seed=0", "seed=2"]
    (xl, xu), (ul, uu) = _bounds(runs[0].log.scenario)
    assert np.array_equal(xu, [2.0, 1.0, 0.6, 2.0]) and np.array_equal(uu, [0.5])
    saved = []
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, *a, **k: saved.append(fig))
    plot(runs, tmp_path / "c.png")
    axes = saved[0].axes
    for ax, lo, hi in zip(axes, [*xl, *ul], [*xu, *uu]):
        flat = [line.get_ydata()[0] for line in ax.get_lines() if line.get_linestyle() == ":"]
        assert sorted(flat) == [lo, hi]  # the box of the state / input, drawn once


def test_show_and_compare_accept_a_sweep_directory(tmp_path):
    proc = rampc_in_process("sweep", SCENARIOS / "aircraft_nmpc.yaml", "--seeds", "0..1",
                            "--duration", "1", "--set", "noise.type=uniform_ball",
                            "--set", "noise.radius=0.05", "--out", tmp_path, "--name", "mc",
                            "-q", "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    for cmd in ("show", "compare"):
        out = rampc_in_process(cmd, tmp_path / "mc")
        assert out.returncode == 0, out.stderr
        assert out.stdout.startswith(f"sweep {tmp_path / 'mc'} — completed, 2 points")
        assert "total_cost" in out.stdout


@pytest.mark.parametrize("bad", ["nope"])
def test_compare_of_a_non_run_is_a_clear_error(tmp_path, bad):
    (tmp_path / bad).mkdir()
    proc = rampc_in_process("compare", tmp_path / bad)
    assert proc.returncode == 2 and "not a run directory" in proc.stderr


def test_figure_lampc_out_is_a_file_stem_or_a_directory(tmp_path):
    lampc = run(tmp_path, "crane_lampc")
    stem = rampc_in_process("figure", "lampc", lampc, "--out", tmp_path / "fig3.png", cwd=tmp_path)
    assert stem.returncode == 0, stem.stderr
    assert not (tmp_path / "fig3.png").exists()  # neither a file nor a directory of that name
    for part in ("states", "value", "intervals"):
        assert (tmp_path / f"fig3_{part}.png").stat().st_size > 10_000
    d = rampc_in_process("figure", "lampc", lampc, "--out", tmp_path / "figs")
    assert d.returncode == 0 and sorted(p.name for p in (tmp_path / "figs").iterdir()) == [
        "fig3_3_states.png", "fig3_4_value.png", "fig3_5_intervals.png"]
    sigma = rampc_in_process("figure", "states", lampc)
    assert sigma.returncode == 0 and (tmp_path / lampc / "fig_states.png").exists()
