"""The sweep's table of points, written incrementally as Parquet: ``points/part-NNNNN.parquet``
under the sweep folder, one file per batch of finished points, each written whole under a
temporary name and renamed (a killed sweep leaves only complete parts). A point that ran
again (``--resume``) has its latest row in a later part; :func:`read_points` keeps that one.

Columns: ``index``, ``name``, ``seed``, ``status``, ``error``, ``wall_time_s``,
``grid.<path>`` (the value text), ``metric.<name>`` (numbers, null where absent).
``api.open_sweep`` reads it instead of recomputing every point's metrics from its MCAP, and
``rampc runs`` the points that left no manifest. Each batch also goes into the run index
(:meth:`rampc_cli.record.index.RunIndex.add`: one transaction per batch, not per point)."""

from __future__ import annotations

import functools
import os
import time
from pathlib import Path

TABLE_DIR = "points"
BATCH_POINTS = 256  # rows per part at most
BATCH_SECONDS = 5.0  # a part at least this often while points finish


def _pyarrow():
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        return None
    return pyarrow


class PointTable:
    """Rows of finished points, flushed as a new part every :data:`BATCH_POINTS` rows or
    :data:`BATCH_SECONDS`, and at :meth:`close`. Without pyarrow it writes nothing (the
    readers then fall back on the points' own files)."""

    def __init__(self, sweep_dir: Path):
        self.dir = Path(sweep_dir) / TABLE_DIR
        self.rows: list[dict] = []
        self.last = time.monotonic()
        existing = sorted(self.dir.glob("part-*.parquet")) if self.dir.exists() else []
        self.next = int(existing[-1].stem.split("-")[1]) + 1 if existing else 0

    @functools.cached_property
    def pa(self):
        """pyarrow, or None: imported with the first row (:meth:`add`), not before the sweep
        starts: its 0.1 s then overlaps the workers' points instead of delaying them."""
        return _pyarrow()

    def add(self, rec: dict) -> None:
        row = {"index": rec["index"], "name": rec["name"], "seed": rec["seed"],
               "status": rec["status"], "error": rec.get("error"),
               "wall_time_s": rec.get("wall_time_s")}
        row.update({f"grid.{k}": v for k, v in rec["grid"].items()})
        row.update({f"metric.{k}": v for k, v in (rec.get("metrics") or {}).items()})
        self.rows.append(row)
        self.pa  # noqa: B018 - imported now, while the workers run points
        if len(self.rows) >= BATCH_POINTS or time.monotonic() - self.last >= BATCH_SECONDS:
            self.flush()

    def flush(self) -> None:
        self.last = time.monotonic()
        self._index()
        if not self.rows or self.pa is None:
            self.rows = []
            return
        pa, pq = self.pa, self.pa.parquet
        self.dir.mkdir(exist_ok=True)
        path = self.dir / f"part-{self.next:05d}.parquet"
        tmp = path.with_name(f".{path.name}.tmp")
        pq.write_table(rows_table(pa, self.rows), tmp)
        os.replace(tmp, path)
        self.next += 1
        self.rows = []

    def _index(self) -> None:
        """The batch's points into the run index of the folder above the sweep (``rampc
        runs``): one transaction for the batch; a busy or read-only index is left to be
        refreshed by its next query."""
        import sqlite3

        from rampc_cli.record.index import RunIndex

        sweep_dir = self.dir.parent
        try:
            RunIndex(sweep_dir.parent).add(sweep_dir / r["name"] for r in self.rows)
        except (sqlite3.Error, OSError):
            pass

    close = flush


def rows_table(pa, rows: list[dict]):
    """The part's table: ``seed`` uint64 (seeds go up to 2⁶⁴ − 1), a ``metric.*`` column with
    a float in it float64, every other column typed as ``pyarrow.array`` infers it."""
    names = list(dict.fromkeys(k for r in rows for k in r))
    columns = {}
    for k in names:
        vals = [r.get(k) for r in rows]
        if k == "seed":
            columns[k] = column(pa, vals, pa.uint64())
        elif k.startswith("metric.") and any(isinstance(v, float) for v in vals):
            columns[k] = column(pa, [None if v is None else float(v) for v in vals], pa.float64())
        else:
            columns[k] = column(pa, vals)
    return pa.table(columns)


_NUMPY = {"bool": "bool", "int64": "int64", "uint64": "uint64", "double": "float64"}


def column(pa, vals: list, type_=None):
    """``pyarrow.array(vals, type_)`` for the column types of the table (null, bool, int64,
    uint64, float64, UTF-8 strings), built from its buffers: ``pyarrow.array`` imports pandas
    at its first call (0.3 s of CPU, more than the sweep parent's whole per-point work for a
    64-point sweep). Anything else goes to ``pyarrow.array`` itself."""
    import numpy as np

    given = [v for v in vals if v is not None]
    if type_ is None:
        kinds = {type(v) for v in given}
        if not given:
            return pa.nulls(len(vals))
        type_ = {frozenset({bool}): pa.bool_(), frozenset({int}): pa.int64(),
                 frozenset({float}): pa.float64(), frozenset({int, float}): pa.float64(),
                 frozenset({str}): pa.string()}.get(frozenset(kinds))
        if type_ is None or (type_ == pa.int64() and not all(-2**63 <= v < 2**63 for v in given)):
            return pa.array(vals)  # a type of its own (or an int past int64): pyarrow decides
    valid = np.fromiter((v is not None for v in vals), bool, len(vals))
    nulls = len(vals) - len(given)
    mask = None if not nulls else pa.py_buffer(np.packbits(valid, bitorder="little"))
    if type_ == pa.string():
        data = [v.encode("utf-8") if v is not None else b"" for v in vals]
        offsets = np.zeros(len(vals) + 1, np.int64)
        np.cumsum([len(b) for b in data], out=offsets[1:])
        if offsets[-1] >= 2**31:
            return pa.array(vals, type_)
        return pa.Array.from_buffers(type_, len(vals), [mask, pa.py_buffer(offsets.astype(np.int32)),
                                                       pa.py_buffer(b"".join(data))], nulls)
    dtype = _NUMPY.get(str(type_))
    if dtype is None:
        return pa.array(vals, type_)
    fill = False if dtype == "bool" else 0
    values = np.array([fill if v is None else v for v in vals], dtype)
    if dtype == "bool":
        values = np.packbits(values, bitorder="little")
    return pa.Array.from_buffers(type_, len(vals), [mask, pa.py_buffer(values)], nulls)


def read_points(sweep_dir: Path) -> dict[str, dict] | None:
    """``{point name: {index, name, seed, status, error, wall_time_s, grid, metrics}}`` from
    the parts (the latest row of each point), or None when there is no table (or no pyarrow)."""
    pa = _pyarrow()
    folder = Path(sweep_dir) / TABLE_DIR
    parts = sorted(folder.glob("part-*.parquet")) if folder.exists() else []
    if pa is None or not parts:
        return None
    out: dict[str, dict] = {}
    for part in parts:
        try:
            rows = pa.parquet.read_table(part).to_pylist()
        except Exception:  # noqa: BLE001 - a damaged part: its points fall back on their files
            continue
        for row in rows:
            rec = {"grid": {}, "metrics": {}}
            for k, v in row.items():
                if k.startswith("grid."):
                    if v is not None:
                        rec["grid"][k[5:]] = v
                elif k.startswith("metric."):
                    if v is not None:
                        rec["metrics"][k[7:]] = v
                else:
                    rec[k] = v
            if isinstance(rec.get("name"), str) and isinstance(rec.get("metrics"), dict):
                out[rec["name"]] = rec
    return out
