"""The Python API (rampc_cli.api) and `rampc export-data`, against the MCAP read independently."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader

from conftest import SCENARIOS, rampc_in_process
from rampc_cli.api import PandasMissing, open_run, open_sweep, run_scenario
from rampc_cli.config.errors import ScenarioError

# The README's "Use from Python" example (tests/test_readme.py runs the README's own copy).
EXAMPLE = '''
from rampc_cli.api import open_run, run_scenario, run_sweep

run = run_scenario("aircraft_nmpc", overrides={"controller.horizon": 0.5}, seed=3, duration=2.0)
print(run.path, run.status)                  # runs/aircraft_nmpc/<time>-<id> completed
print(run.metrics["total_cost"])             # the number `rampc show` prints
t, y = run.series("/plant/y", "y")           # numpy: t (20,), y (20, 2), the measurements
t, x = run.series("/truth/segment", "x")     # the dense true trajectory
df = run.frame()                             # pandas, a row per step: t, step, x1, x2, u, x1 measured, …
print(df.attrs["units"]["x2"], df.attrs["fields"]["x2"])       # rad/s /truth/x x[1]
states = run.frame("/truth/x")               # one topic: columns t, step, x1, x2

same = open_run(run.path)                    # any run directory, latest, @NAME
assert same.metrics == run.metrics

sweep = run_sweep("aircraft_nmpc", grid={"controller.horizon": [0.5, 1.0]}, seeds="0..1", duration=1.0)
costs = sweep.frame().groupby("controller.horizon")["total_cost"].mean()   # horizon as float
'''


def raw_messages(mcap_path: Path) -> dict[str, list[tuple[int, dict]]]:
    """Every message by topic, with the plain mcap reader (no rampc code)."""
    out: dict[str, list] = {}
    with open(mcap_path, "rb") as f:
        for _s, ch, msg in make_reader(f).iter_messages(log_time_order=False):
            out.setdefault(ch.topic, []).append((msg.log_time, json.loads(msg.data)))
    return out


def show_metrics(run_dir: Path) -> dict[str, str]:
    """The metric lines `rampc show` prints, as text."""
    proc = rampc_in_process("show", run_dir)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.split("metrics:\n", 1)[1].split("channels:", 1)[0].splitlines()
    return dict(line.split(None, 1) for line in lines if line.strip())


def run_example(tmp_path) -> tuple[dict, str]:
    import contextlib
    import io
    import os

    here = os.getcwd()
    os.chdir(tmp_path)
    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf):
            ns: dict = {}
            exec(compile(EXAMPLE, "<README example>", "exec"), ns)
    finally:
        os.chdir(here)
    return ns, buf.getvalue()


def test_the_readme_example_gives_the_numbers_of_rampc_show(tmp_path):
    from rampc_cli.analysis.compare import fmt

    ns, printed = run_example(tmp_path)
    run = ns["run"]
    assert run.status == "completed" and run.path.is_relative_to("runs")
    shown = show_metrics(tmp_path / run.path)
    assert set(shown) == set(run.metrics)
    for k, v in run.metrics.items():
        assert shown[k].strip() == fmt(v), k
    assert ns["y"].shape == (20, 2) and ns["t"].shape == ns["x"].shape[:1]
    assert "rad/s /truth/x x[1]" in printed
    assert list(ns["df"].columns[:5]) == ["t", "step", "x1", "x2", "u"] and len(ns["df"]) == 20
    assert list(ns["states"].columns) == ["t", "step", "x1", "x2"]
    costs = ns["costs"]
    assert list(costs.index) == [0.5, 1.0] and costs.index.dtype == float
    scn = run.scenario
    assert scn["seed"] == 3 and scn["controller"]["horizon"] == 0.5 and scn["duration"] == 2.0


def test_series_and_frames_are_the_logged_values(tmp_path):
    run = run_scenario(SCENARIOS / "crane_nmpc.yaml", duration=1.0, out=tmp_path)
    raw = raw_messages(run.path / "log.mcap")
    assert run.topics == sorted(raw)
    for topic, key in [("/plant/y", "y"), ("/plant/u", "u"), ("/truth/x", "x")]:
        t, v = run.series(topic, key)
        assert np.array_equal(t, [lt / 1e9 for lt, _ in raw[topic]])
        assert np.array_equal(v, [m[key] for _, m in raw[topic]])  # exact, not close
        df = run.frame(topic)
        names = run.signals[topic][key]["names"]  # the plant's signal names, from the MCAP metadata
        assert list(df.columns) == ["t", "step", *names]
        assert np.array_equal(df[names].to_numpy(), v)
        assert df.attrs["fields"][names[-1]] == f"{key}[{v.shape[1] - 1}]"
    assert run.frame("/truth/x").attrs["units"]["p"] == "m"  # crane position p
    seg = run.frame("/truth/segment")
    t_dense, x_dense = run.series("/truth/segment", "x")
    assert np.array_equal(seg["t"].to_numpy(), t_dense)
    assert np.array_equal(seg[run.frame("/truth/x").columns[2:]].to_numpy(), x_dense)
    pred = run.frame("/controller/prediction")
    first = raw["/controller/prediction"][0][1]
    rows = pred[pred["step"] == 0]
    u0 = run.signals["/plant/u"]["u"]["names"][0]
    assert np.array_equal(rows[u0].to_numpy()[:-1], np.asarray(first["u"])[:, 0])
    assert np.isnan(rows[u0].to_numpy()[-1])  # N inputs on N+1 nodes
    # the wide frame: one row per step, every state, input, measurement and Δ, equal to the series
    wide = run.frame()
    assert len(wide) == len(raw["/plant/y"]) and list(wide["step"]) == list(range(len(wide)))
    for topic, key in [("/truth/x", "x"), ("/plant/u", "u"), ("/plant/y", "y"), ("/truth/delta", "delta")]:
        cols = [c for c, f in wide.attrs["fields"].items() if f.startswith(topic + " ")]
        assert np.array_equal(wide[cols].to_numpy(), run.series(topic, key)[1]), topic
    assert np.array_equal(wide["t"].to_numpy(), run.frame("/truth/x")["t"].to_numpy())
    assert repr(run.table("/plant/y")).startswith(f"Table('/plant/y': {len(wide)} rows × 6 columns")
    with pytest.raises(KeyError, match="topics: "):
        run.series("/nope", "y")
    with pytest.raises(KeyError, match="fields: "):
        run.series("/plant/y", "z")


def test_frame_without_pandas_says_how_to_get_it(tmp_path):
    run = run_scenario("aircraft_nmpc", duration=0.5, out=tmp_path)
    code = ("import sys; sys.modules['pandas'] = None\n"
            "from rampc_cli.api import open_run\n"
            f"r = open_run({str(run.path)!r}); print(r.table('/plant/y')['y[0]'][:2])\n"
            "r.frame('/plant/y')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert 'pip install "rampc[pandas]"' in proc.stderr and "PandasMissing" in proc.stderr
    assert PandasMissing.__mro__[1] is ImportError


def test_run_scenario_from_a_mapping_validates_like_a_file(tmp_path, aircraft_nmpc):
    run = run_scenario(aircraft_nmpc, overrides={"controller.cost.R": [1.0]}, duration=1.0,
                       out=tmp_path)
    assert run.scenario["controller"]["cost"]["R"] == [1.0] and len(run.series("/plant/u", "u")[0]) == 10
    with pytest.raises(ScenarioError, match="controller.horizon"):
        run_scenario(aircraft_nmpc, overrides={"controller.horizon": "long"}, out=tmp_path)


def test_open_sweep_is_points_by_metrics(tmp_path):
    proc = rampc_in_process("sweep", SCENARIOS / "aircraft_nmpc.yaml", "--seeds", "0..1",
                            "--grid", "controller.horizon=0.5,1.0", "--duration", "1",
                            "--out", tmp_path, "--name", "h", "-q", "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    sw = open_sweep(tmp_path / "h")
    assert sw.parameters == ["controller.horizon"] and len(sw.rows) == 4
    df = sw.frame()
    assert list(df.index) == ["p0000", "p0001", "p0002", "p0003"]
    assert {"seed", "controller.horizon", "status", "total_cost"} <= set(df.columns)
    for name in df.index:
        assert df.loc[name, "total_cost"] == open_run(tmp_path / "h" / name).metrics["total_cost"]
    assert sw.run("p0002").scenario["controller"]["horizon"] == 1.0
    assert df["controller.horizon"].dtype == float and sorted(df["controller.horizon"]) == [0.5, 0.5, 1.0, 1.0]
    assert "4 points, 4 completed" in repr(sw)


def test_export_data_parquet_reads_back_to_the_mcap_values(tmp_path):
    run = run_scenario("crane_nmpc", duration=1.0, out=tmp_path)
    out = tmp_path / "data"
    proc = rampc_in_process("export-data", run.path, "--format", "parquet", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == str(out)
    raw = raw_messages(run.path / "log.mcap")
    for topic, msgs in raw.items():
        tab = pq.read_table(out / f"{topic.strip('/').replace('/', '.')}.parquet")
        assert tab.schema.metadata[b"topic"].decode() == topic
        if isinstance(msgs[0][1]["t"], list):
            continue  # grid topics: checked through the API test above
        assert tab.column("t").to_pylist() == [m["t"] for _, m in msgs]
        for key, first in msgs[0][1].items():
            if isinstance(first, list):
                for i in range(len(first)):
                    assert tab.column(f"{key}[{i}]").to_pylist() == [m[key][i] for _, m in msgs]
            elif key != "t":
                assert tab.column(key).to_pylist() == [m[key] for _, m in msgs]
    x = pq.read_table(out / "truth.x.parquet")
    meta = x.schema.field("x[2]").metadata
    assert meta[b"signal"].decode() == "phi" and meta[b"unit"].decode() == "rad"
    seg = pq.read_table(out / "truth.segment.parquet")
    assert seg.num_rows == sum(len(m["t"]) for _, m in raw["/truth/segment"])


def test_export_data_csv_is_exact_and_selects_topics(tmp_path):
    import csv

    run = run_scenario("aircraft_nmpc", duration=1.0, out=tmp_path)
    out = tmp_path / "csv"
    proc = rampc_in_process("export-data", run.path, "--format", "csv", "--topics",
                            "/plant/y,controller/status", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["columns.json", "controller.status.csv", "plant.y.csv"]
    with open(out / "plant.y.csv") as f:
        rows = list(csv.DictReader(f))
    raw = raw_messages(run.path / "log.mcap")["/plant/y"]
    assert [float(r["y[1]"]) for r in rows] == [m["y"][1] for _, m in raw]
    cols = json.loads((out / "columns.json").read_text())
    assert cols["/plant/y"]["columns"]["y[1]"]["unit"] == "rad/s"
    bad = rampc_in_process("export-data", run.path, "--topics", "/nope", "--out", out)
    assert bad.returncode == 2 and "no topic /nope" in bad.stderr and "Traceback" not in bad.stderr


def test_the_readme_section_is_this_example():
    """Once README.md has its "Use from Python" section, its code is the example tested here."""
    from conftest import ROOT

    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    if "## Use from Python" not in readme:
        pytest.skip("README.md has no 'Use from Python' section yet")
    section = readme.split("## Use from Python", 1)[1]
    assert EXAMPLE.strip() in section, "README's Python example differs from tests/test_api.py EXAMPLE"
