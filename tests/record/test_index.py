"""The run index (rampc_cli.record.index, `rampc runs`): 30 real runs named, tagged and swept,
queried with --where and checked against their own manifests; run references (latest, @NAME,
a scenario folder, a glob); an index that is missing, stale or damaged is rebuilt."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from click.testing import CliRunner

from rampc_cli.api import find_runs, open_run, run_scenario
from rampc_cli.cli import cli
from rampc_cli.record.index import INDEX_FILE, RunIndex, RunRefError, resolve

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """27 runs of two scenarios (named, tagged, three seeds of each horizon) plus a sweep of 3."""
    root = tmp_path_factory.mktemp("study") / "runs"
    made = []
    for i in range(27):
        scn = "aircraft_nmpc" if i % 3 else "poly2_nmpc"
        tags = ["even" if i % 2 == 0 else "odd"] + (["baseline"] if i < 5 else [])
        run = run_scenario(scn, seed=i, duration=0.3, out=root, name=f"r{i:02d}", tags=tags,
                           note=f"run number {i}")
        made.append(run)
    from rampc_cli.sweep import run_sweep

    run_sweep(str(Path(__file__).resolve().parents[2] / "scenarios" / "aircraft_nmpc.yaml"),
              duration=0.3, seeds=[0, 1, 2], out=root, name="sw", workers=1)
    return root, made


def runs_cli(root, *args):
    res = CliRunner().invoke(cli, ["runs", str(root), *args], catch_exceptions=False)
    return res


def manifests(root):
    out = []
    for mf in sorted(root.glob("*/*/manifest.json")):
        m = json.loads(mf.read_text())
        metrics = json.loads((mf.parent / "metrics.json").read_text())
        out.append((mf.parent, m, metrics))
    return out


def test_thirty_runs_are_listed_and_queried_as_their_manifests_say(study):
    root, made = study
    truth = manifests(root)
    assert len(truth) == 30
    rows = RunIndex(root).rows()
    assert {Path(r["run"]) for r in rows} == {d for d, _, _ in truth}
    # --where on a field, a tag, a metric and two at once, against the manifests themselves
    cases = {
        ("controller=nmpc",): [d for d, m, _ in truth if m["controller"] == "nmpc"],
        ("plant=poly2",): [d for d, m, _ in truth if m["plant"] == "poly2"],
        ("tags=baseline",): [d for d, m, _ in truth if "baseline" in m.get("tags", [])],
        ("tags=odd", "scenario=aircraft_nmpc"): [d for d, m, _ in truth if "odd" in m.get("tags", [])
                                                 and m["scenario"] == "aircraft_nmpc"],
        ("total_cost<0.5",): [d for d, _, x in truth if x["total_cost"] < 0.5],
        ("sweep=sw",): [d for d, _, _ in truth if d.parent.name == "sw"],
        ("name~r1",): [d for d, m, _ in truth if "r1" in (m.get("name") or "")],
    }
    for where, expected in cases.items():
        args = [a for w in where for a in ("--where", w)]
        res = runs_cli(root, *args, "--format", "json")
        assert res.exit_code == 0, res.output
        got = {Path(r["run"]) for r in json.loads(res.stdout)}
        assert got == set(expected) and expected, where
    # sorted by a metric, descending
    res = runs_cli(root, "--sort", "-total_cost", "--format", "csv", "--columns", "total_cost")
    costs = [float(line.split(",")[1]) for line in res.stdout.splitlines()[1:]]
    assert costs == sorted(costs, reverse=True) and len(costs) == 30
    # the table names every run once, with its verdict
    table = runs_cli(root, "--where", "tags=baseline").stdout.splitlines()
    assert len(table) == 1 + 5 and all("heuristic" in line for line in table[1:])


def test_run_references_name_the_runs_they_say(study, monkeypatch):
    root, made = study
    assert resolve(f"@{'r07'}", root) == [made[7].path]
    assert resolve("latest", root)[0].parent.name == "sw"  # the sweep ran last
    folder = resolve(str(root / "poly2_nmpc"), root)
    assert len(folder) == 9 and all(d.parent.name == "poly2_nmpc" for d in folder)
    assert len(resolve(str(root / "aircraft_nmpc" / "*"), root)) == 18
    with pytest.raises(RunRefError, match="did you mean .*@r07"):
        resolve("@r7x", root)
    assert open_run("@r03", root=root).path == made[3].path
    assert {Path(r["run"]) for r in find_runs(["tags=baseline"], root=root)} == {r.path for r in made[:5]}
    # the CLI: show @NAME and compare a folder; a wrong name is one line, exit 2
    monkeypatch.setenv("RAMPC_RUNS", str(root))
    res = CliRunner().invoke(cli, ["show", "@r05"])
    assert res.exit_code == 0 and str(made[5].path) in res.output
    res = CliRunner().invoke(cli, ["show", "@nope"])
    assert res.exit_code == 2 and res.output.count("\n") == 1 and "no run named 'nope'" in res.output
    res = CliRunner().invoke(cli, ["show", str(root / "poly2_nmpc")])
    assert res.exit_code == 2 and "names 9 runs" in res.output
    res = CliRunner().invoke(cli, ["compare", str(root / "poly2_nmpc"), "--format", "json"])
    assert res.exit_code == 0 and len(json.loads(res.stdout)["runs"]) == 9


def test_the_index_is_rebuilt_when_missing_stale_or_damaged(study):
    root, made = study
    index = RunIndex(root)
    index.rows()
    assert (root / INDEX_FILE).exists()
    # stale: a manifest rewritten (a new tag) is read again; a deleted run disappears
    mf = made[10].path / "manifest.json"
    m = json.loads(mf.read_text())
    m["tags"] = [*m["tags"], "late"]
    mf.write_text(json.dumps(m))
    os.utime(mf, ns=(mf.stat().st_atime_ns, mf.stat().st_mtime_ns + 1_000_000))
    assert [Path(r["run"]) for r in index.query(["tags=late"])] == [made[10].path]
    # missing: deleted, rebuilt with the same rows
    before = index.rows()
    (root / INDEX_FILE).unlink()
    assert index.rows() == before
    # damaged: garbage in the file, rebuilt
    (root / INDEX_FILE).write_bytes(b"not a database" * 100)
    for extra in ("-wal", "-shm"):
        Path(str(root / INDEX_FILE) + extra).unlink(missing_ok=True)
    assert index.rows() == before


def test_a_bad_where_or_label_is_one_line(tmp_path):
    res = CliRunner().invoke(cli, ["runs", str(tmp_path), "--where", "total_cost"])
    assert res.exit_code == 2 and "expected KEY OP VALUE" in res.output
    res = CliRunner().invoke(cli, ["run", "aircraft_nmpc", "--name", "../x", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "--name '../x'" in res.output
    assert not any(tmp_path.iterdir())


@pytest.fixture(scope="module")
def summary_sweep(tmp_path_factory):
    """A --log summary sweep of 5 points, indexed by the sweep itself in batches of 2."""
    import sqlite3

    import rampc_cli.sweep.table as table
    from rampc_cli.sweep import run_sweep

    root = tmp_path_factory.mktemp("sw") / "runs"
    calls = []
    real_add, batch = RunIndex.add, table.BATCH_POINTS

    def counting_add(self, runs):
        runs = list(runs)
        calls.append(len(runs))
        return real_add(self, runs)

    RunIndex.add, table.BATCH_POINTS = counting_add, 2
    try:
        run_sweep(str(Path(__file__).resolve().parents[2] / "scenarios" / "aircraft_nmpc.yaml"),
                  duration=0.3, seeds=[0, 1, 2, 3, 4], out=root, name="big", workers=1, log="summary")
    finally:
        RunIndex.add, table.BATCH_POINTS = real_add, batch
    with sqlite3.connect(root / INDEX_FILE) as db:  # what the sweep wrote, before any query
        indexed = sorted(Path(r).name for (r,) in db.execute("SELECT run FROM runs"))
    return root, calls, indexed


def test_a_sweep_indexes_its_points_one_transaction_per_batch(summary_sweep):
    root, calls, indexed = summary_sweep
    assert indexed == [f"p{i:04d}" for i in range(5)]
    assert sum(calls) == 5 and len([c for c in calls if c]) <= 3 and max(calls) <= 2  # batches, not points


def test_points_known_only_from_the_sweeps_parquet_table_are_listed(summary_sweep):
    root, _, _ = summary_sweep
    point = root / "big" / "p0003"
    metrics = json.loads((point / "metrics.json").read_text())
    (point / "manifest.json").unlink()  # as a point that crashed its worker leaves it
    (point / "metrics.json").unlink()
    rows = {Path(r["run"]).name: r for r in RunIndex(root).query(["sweep=big"])}
    assert sorted(rows) == [f"p{i:04d}" for i in range(5)]
    r = rows["p0003"]
    assert r["seed"] == 3 and r["status"] == "completed" and r["scenario"] == "aircraft_nmpc"
    assert r["total_cost"] == metrics["total_cost"] and r["updates"] == metrics["updates"]
    res = runs_cli(root, "--where", "seed=3", "--where", "sweep=big", "--format", "json")
    assert [Path(x["run"]).name for x in json.loads(res.stdout)] == ["p0003"]
