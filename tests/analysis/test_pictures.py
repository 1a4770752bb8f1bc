"""The figures read well, checked on matplotlib's own objects (not pixels): `compare --plot`
with 8 real runs (short unique labels, the legend table outside the data, the title inside
the image), `--label`, `figure states` titled by its run, `figure partition`'s default slice
on a block's own parameters with the fixed values stated, `figure arm` (Figs 5.7–5.8) against
the PincherX log read with the `mcap` library, and units on every axis."""

import json
import re
from pathlib import Path

import matplotlib.figure
import numpy as np
import pytest

from conftest import SCENARIOS, rampc_in_process

pytestmark = pytest.mark.usefixtures("fresh_partition_cache")

# the 8 runs of the compare tests: what each one overrides, and the label that says it
EIGHT = [
    ((), "aircraft_nmpc"),
    (("--seed", "1"), "seed=1"),
    (("--set", "noise.type=uniform_ball", "--set", "noise.radius=0.05"), "noise.type=uniform_ball"),
    (("--set", "noise.type=uniform_ball", "--set", "noise.radius=0.05", "--seed", "1"),
     "seed=1, noise.type=uniform_ball"),
    (("--set", "controller.horizon=0.5"), "horizon=0.5"),
    (("--set", "controller.horizon=1.0"), "horizon=1.0"),
    (("--set", "controller.cost.R=[1.0]"), "R=[1.0]"),
    (("--set", "noise.type=gaussian", "--set", "noise.std=0.02"), "noise.type=gaussian"),
]


def run(out, name, *args, duration="0.5"):
    proc = rampc_in_process("run", SCENARIOS / f"{name}.yaml", "--out", out, "-q", "--rerun", "off",
                            *(("--duration", duration) if duration else ()), *args)
    assert proc.returncode == 0, proc.stderr
    return Path(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def eight(tmp_path_factory):
    out = tmp_path_factory.mktemp("eight")
    return [run(out, "aircraft_nmpc", *args) for args, _ in EIGHT]


@pytest.fixture
def figures(monkeypatch):
    """Every figure saved while the test runs (still written to its file)."""
    saved = []
    real = matplotlib.figure.Figure.savefig

    def keep(fig, *a, **k):
        saved.append(fig)
        return real(fig, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    return saved


def renderer(fig):
    """A renderer of the saved figure (closed figures lose theirs; the layout is in inches)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    return FigureCanvasAgg(fig).get_renderer()


def assert_units_on_every_axis(fig):
    """Each data axis has a y label with a unit in brackets, and the bottom one an x label."""
    data_axes = [ax for ax in fig.axes if ax.get_visible() and ax.axison]
    assert data_axes
    for ax in data_axes:
        assert re.search(r"\[[^\]]+\]$", ax.get_ylabel()), ax.get_ylabel()
    assert any(re.search(r"\[[^\]]+\]$", ax.get_xlabel()) for ax in data_axes)


def assert_title_fits(fig):
    r = renderer(fig)
    title = fig.get_suptitle() and fig._suptitle
    box = title.get_window_extent(r)
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width and box.y1 <= fig.bbox.height + 1
    for ax in fig.axes:
        assert not box.overlaps(ax.get_tightbbox(r)), "the title covers an axis"
    return title.get_text()


def test_compare_plot_of_eight_runs_reads_well(eight, tmp_path, figures):
    proc = rampc_in_process("compare", *eight, "--plot", tmp_path / "eight.png")
    assert proc.returncode == 0, proc.stderr
    labels = [label for _, label in EIGHT]
    # short, unique, uncut, and each names exactly what its run changed
    header = proc.stdout.splitlines()[0]
    for label in labels:
        assert label in header
    assert "…" not in proc.stdout and len(set(labels)) == 8
    fig = figures[-1]
    r = renderer(fig)
    (legend,) = fig.legends
    texts = [t.get_text() for t in legend.get_texts()]
    assert texts[0].split() == ["label", "run", "scenario", "differs"]
    for label, d, text in zip(labels, eight, texts[1:]):  # label → run, scenario, differing keys
        assert text.startswith(label + "  ") and d.name in text and "aircraft_nmpc" in text
        assert "noise.type=" in text and "controller.horizon=" in text and "seed=" in text
    lb = legend.get_window_extent(r)
    assert lb.x0 >= 0 and lb.y0 >= 0 and lb.x1 <= fig.bbox.width  # inside the image …
    for ax in fig.axes:
        assert not lb.overlaps(ax.get_tightbbox(r)), "the legend covers the data"  # … not on the data
    title = assert_title_fits(fig)
    assert "\n" in title and "noise.type" in title  # long: wrapped, not run off the image
    assert_units_on_every_axis(fig)
    assert [ax.get_ylabel() for ax in fig.axes] == ["x1 [rad]", "x2 [rad/s]", "u [rad]"]


def test_compare_label_names_each_run(eight, tmp_path):
    a, b = eight[0], eight[7]
    proc = rampc_in_process("compare", a, b, "--label", "baseline", "--label", "gaussian noise",
                            "--format", "json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert [r["label"] for r in data["runs"]] == ["baseline", "gaussian noise"]
    assert [r["scenario"] for r in data["runs"]] == ["aircraft_nmpc"] * 2
    table = rampc_in_process("compare", a, b, "--label", "baseline", "--label", "gaussian noise")
    assert re.split(r"\s{2,}", table.stdout.splitlines()[0])[1:4] == ["baseline", "gaussian noise", "Δ vs first"]
    runs = table.stdout.split("runs:\n")[1].splitlines()
    assert runs[1].split()[:2] == ["baseline", str(a)]
    for bad in (["--label", "one"], ["--label", "x", "--label", "x"]):
        proc = rampc_in_process("compare", a, b, *bad)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
        assert "one distinct --label per run" in proc.stderr and "Traceback" not in proc.stderr


def test_figure_states_has_its_own_title(eight, tmp_path, figures):
    proc = rampc_in_process("figure", "states", eight[2], "--out", tmp_path / "s.png")
    assert proc.returncode == 0, proc.stderr
    fig = figures[-1]
    title = assert_title_fits(fig)
    assert "rampc compare" not in title
    assert "aircraft_nmpc" in title and eight[2].name in title and "states and inputs" in title
    assert_units_on_every_axis(fig)


def test_figure_partition_defaults_to_a_block_slice_and_states_the_fixed_values(tmp_path, figures):
    from rampc_cli.scenario import load_scenario

    proc = rampc_in_process("figure", "partition", "poly2_eampc", "--out", tmp_path / "p.png",
                            "--grid", "200")
    assert proc.returncode == 0, proc.stderr
    fig = figures[-1]
    (ax,) = fig.axes
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x2 [-]", "σ2 [1/s]")  # block 1's own θ = (x2, σ2)
    title = assert_title_fits(fig)
    assert "fixed: x1 = 0, σ1 = 0 [1/s]" in title
    # independent count: block 1's own partition located on the same grid
    scn = load_scenario(str(SCENARIOS / "poly2_eampc.yaml"))
    part = scn.controller.model_copy(update={"solver": "explicit"}).build(scn.plant.build()).partition
    (blk1, p1) = [(b, p) for b, p in zip(part.blocks, part.parts) if list(b.p) == [1, 3]][0]
    g = np.meshgrid(np.linspace(-5, 5, 200), np.linspace(-15, 15, 200))
    theta = np.column_stack([g[0].ravel(), g[1].ravel()])
    count = len(set(p1.locate_batch(theta).tolist()) - {-1})
    assert count > 3 and f"{count} regions in this slice" in title.replace("\n", " ")
    assert_units_on_every_axis(fig)


def mcap_messages(path: Path, topic: str) -> list[dict]:
    """One topic's messages through the `mcap` library's reader (not rampc's)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[topic])]


def test_figure_arm_draws_figs_5_7_and_5_8_from_the_pincherx_log(tmp_path, figures):
    d = run(tmp_path, "pincherx_reach", duration=None)
    proc = rampc_in_process("figure", "arm", d, "--out", tmp_path / "arm.png")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "arm_path.png").stat().st_size > 20_000
    assert (tmp_path / "arm_joints.png").stat().st_size > 20_000
    path_fig, joints_fig = figures[-2:]
    log = d / "log.mcap"
    target = np.array(mcap_messages(log, "/arm/target")[0]["points3d"][0])
    dense = np.vstack([np.array(s["x"]) for s in mcap_messages(log, "/truth/segment")]) + target

    # Fig 5.7: the dense 3-D path p = x + p_ref, starting at the start pose, with the target
    (ax3,) = path_fig.axes
    lines = {line.get_label(): np.array(line.get_data_3d()).T for line in ax3.get_lines()}
    assert np.allclose(lines["gripper path (true, dense)"], dense)
    star = next(v for k, v in lines.items() if k.startswith("target"))
    assert np.allclose(star[0], [35.0, 0.0, 269.45])
    assert np.linalg.norm(dense[-1] - target) < 1.0  # the reach ended at the target (mm)
    assert np.allclose(lines["gripper at the updates (encoders)"],
                       [m["p"] for m in mcap_messages(log, "/arm/position")])
    assert [ax3.get_xlabel(), ax3.get_ylabel(), ax3.get_zlabel()] == ["x [mm]", "y [mm]", "z [mm]"]
    assert_title_fits(path_fig)

    # Fig 5.8: position against the target, joint angles against their target angles
    joints = mcap_messages(log, "/arm/joints")
    axes = joints_fig.axes
    assert [ax.get_ylabel() for ax in axes] == ["p_x [mm]", "p_y [mm]", "p_z [mm]", "q_waist [rad]",
                                               "q_shoulder [rad]", "q_elbow [rad]", "q_wrist [rad]"]
    for j, ax in enumerate(axes[3:]):
        drawn = {line.get_label(): line.get_ydata() for line in ax.get_lines()}
        assert np.allclose(drawn["joint angle (true)"], [m["q_true"][j] for m in joints])
        assert np.allclose(drawn["target angle"][:-1], [m["q_target"][j] for m in joints])
        assert abs(drawn["joint angle (true)"][-1] - joints[-1]["q_target"][j]) < 0.0012  # stop rule
    for i, ax in enumerate(axes[:3]):
        target_line = next(line for line in ax.get_lines() if line.get_label() == "target")
        assert np.allclose(target_line.get_ydata(), target[i])
    assert_units_on_every_axis(joints_fig)
    assert_title_fits(joints_fig)
    r = renderer(joints_fig)
    lb = joints_fig.legends[0].get_window_extent(r)
    assert all(not lb.overlaps(ax.get_tightbbox(r)) for ax in axes)
    assert "from the target" in proc.stdout and "largest joint error" in proc.stdout

    # Fig 5.9 (figure sigma) of the same run: units, the legend off the data, drawn to the stop
    sigma = rampc_in_process("figure", "sigma", d, "--out", tmp_path / "sigma.png")
    assert sigma.returncode == 0, sigma.stderr
    fig = figures[-1]
    assert [ax.get_ylabel() for ax in fig.axes] == ["f, σ (e_x) [mm/s]", "f, σ (e_y) [mm/s]",
                                                   "f, σ (e_z) [mm/s]"]
    t_stop = mcap_messages(log, "/truth/segment")[-1]["t"][-1]
    ends = {line.get_label(): line.get_xdata()[-1] for line in fig.axes[0].get_lines()}
    assert ends["f(x(t)) (truth)"] == pytest.approx(t_stop) == ends["σ_k (estimate)"]  # not 37.5 s
    r = renderer(fig)
    assert all(not fig.legends[0].get_window_extent(r).overlaps(ax.get_tightbbox(r)) for ax in fig.axes)


def test_figure_arm_of_another_plant_is_one_line_exit_2(eight):
    proc = rampc_in_process("figure", "arm", eight[0])
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "no /arm/joints (plant 'aircraft')" in proc.stderr and "pincherx_reach" in proc.stderr


@pytest.mark.parametrize("axes", ["0", "0,x", "0,9", "1,1"])
def test_figure_partition_bad_axes_is_one_line_exit_2(tmp_path, axes):
    proc = rampc_in_process("figure", "partition", "poly2_eampc", "--axes", axes,
                            "--out", tmp_path / "p.png")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert f"--axes {axes}:" in proc.stderr and not (tmp_path / "p.png").exists()
