"""The sweep's Parquet table: its columns built from their buffers are the columns
``pyarrow.array`` makes, and writing a part does not import pandas (the sweep parent's
biggest fixed cost otherwise)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pa = pytest.importorskip("pyarrow")

ROWS = [
    {"index": 0, "name": "p0000", "seed": 2**64 - 1, "status": "completed", "error": None,
     "wall_time_s": 0.1234, "grid.controller.horizon": "1.5", "metric.total_cost": 3.25,
     "metric.updates": 100, "metric.fallbacks": 0, "metric.mixed": 1, "metric.flag": True,
     "metric.name": "Δ-säge"},
    {"index": 1, "name": "p0001", "seed": 0, "status": "failed", "error": "RuntimeError: ü",
     "wall_time_s": None, "grid.controller.horizon": "0.5", "metric.total_cost": None,
     "metric.updates": None, "metric.mixed": 2.5, "metric.flag": None, "metric.name": None},
    {"index": 2, "name": "p0002", "seed": 7, "status": "completed", "error": None, "wall_time_s": 1.0,
     "metric.updates": 3, "metric.fallbacks": 1, "metric.mixed": None, "metric.flag": False,
     "metric.name": ""},
]


def by_pyarrow_array(rows):
    """The table as ``pyarrow.array`` types every column (what the parts held before)."""
    names = list(dict.fromkeys(k for r in rows for k in r))
    columns = {}
    for k in names:
        vals = [r.get(k) for r in rows]
        if k == "seed":
            columns[k] = pa.array(vals, pa.uint64())
        elif k.startswith("metric.") and any(isinstance(v, float) for v in vals):
            columns[k] = pa.array([None if v is None else float(v) for v in vals], pa.float64())
        else:
            columns[k] = pa.array(vals)
    return pa.table(columns)


def test_the_columns_built_from_buffers_are_pyarrows_own():
    from rampc_cli.sweep.table import column, rows_table

    for rows in (ROWS[:3], ROWS[:1], ROWS[1:2]):
        ours, theirs = rows_table(pa, rows), by_pyarrow_array(rows)
        assert ours.schema == theirs.schema
        assert ours.equals(theirs)
        assert ours.to_pylist() == theirs.to_pylist()
    # what it leaves to pyarrow (mixed bool and int, an int past int64) is pyarrow's
    for vals in ([True, 3], [2**70], [1, "a"]):
        try:
            want = pa.array(vals)
        except (pa.ArrowException, OverflowError) as exc:
            with pytest.raises(type(exc)):
                column(pa, vals)
        else:
            assert column(pa, vals).equals(want)
    assert column(pa, [None, None]).type == pa.null()
    nan = column(pa, [1.5, float("nan")], pa.float64())
    assert nan.null_count == 0 and nan.to_pylist()[1] != nan.to_pylist()[1]  # NaN, not null


def test_writing_a_part_imports_no_pandas(tmp_path):
    code = f"""
import sys
from pathlib import Path
from rampc_cli.sweep.table import PointTable, read_points
rows = {json.dumps(ROWS[:3])!s}
d = Path({str(tmp_path)!r}) / "sw"
d.mkdir()
t = PointTable(d)
for i, r in enumerate(rows):
    t.add({{"index": r["index"], "name": r["name"], "seed": r["seed"], "status": r["status"],
           "error": r["error"], "wall_time_s": r["wall_time_s"], "grid": {{}},
           "metrics": {{k[7:]: v for k, v in r.items() if k.startswith("metric.")}}}})
t.close()
print("pandas" in sys.modules)
"""
    code = code.replace("null", "None").replace("true", "True").replace("false", "False")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=Path(__file__).parents[2])
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
    from rampc_cli.sweep.table import read_points

    got = read_points(tmp_path / "sw")
    assert got["p0000"]["seed"] == 2**64 - 1
    assert got["p0000"]["metrics"]["name"] == "Δ-säge"
    assert got["p0001"]["error"] == "RuntimeError: ü"
    assert got["p0001"]["metrics"] == {"mixed": 2.5}
    assert got["p0002"]["metrics"]["updates"] == 3
