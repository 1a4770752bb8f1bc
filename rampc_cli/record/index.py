"""The run index: every run under a folder, found, named and queried (``rampc runs``).

The run directories stay the truth; the index is a cache of what their ``manifest.json`` and
``metrics.json`` say, kept in ``<folder>/.rampc-index.sqlite`` (SQLite in WAL mode, so sweep
workers and readers may use it at once). Every query first brings the index up to date: a
manifest whose size or modification time changed is read again, a vanished run is dropped,
so a missing, stale or deleted index is simply rebuilt. A sweep's points are also read from
its Parquet table (``points/part-*.parquet``): a point that left no manifest there still has
a row; a sweep indexes its points itself, one transaction per batch (:meth:`RunIndex.add`).
One row per run:

``run`` (the directory), ``name``, ``tags``, ``note`` (``rampc run --name/--tag/--note``),
``scenario``, ``plant``, ``controller``, ``backend``, ``seed``, ``status``, ``ending``,
``verdict`` (``guaranteed`` / ``heuristic`` from the check recorded at the start, ``broken``
when a run-time monitor fired, whatever the check said), ``broken`` (the manifest's first
broken bound as ``<monitor> at t=<t> s (ratio <r>)``, else null), ``created``, ``sweep`` (the sweep
folder a point belongs to) and every metric of ``metrics.json`` by its own name.

A run reference (:func:`resolve`) is a run directory (or its ``log.mcap``/``manifest.json``),
``latest`` (the newest run in the folder), ``@NAME`` (the newest run of that name), a
scenario folder (all its runs, oldest first) or a glob. Layer 0: imports nothing of rampc_cli.
"""

from __future__ import annotations

import difflib
import glob
import json
import operator
import os
import sqlite3
from pathlib import Path

import orjson

INDEX_FILE = ".rampc-index.sqlite"
SCHEMA = 2  # bump when the row layout changes: the index is then rebuilt
COLUMNS = ("run", "name", "scenario", "plant", "controller", "backend", "seed", "status", "ending",
           "verdict", "broken", "created", "tags", "note", "sweep")
DEFAULT_SHOW = ("name", "scenario", "controller", "ending", "verdict", "broken", "total_cost", "created",
                "tags")
MAX_MANIFEST_BYTES = 1 << 20  # a manifest is a few kB; anything larger is not one of ours
OPS = {"<=": operator.le, ">=": operator.ge, "!=": operator.ne, "==": operator.eq,
       "=": operator.eq, "<": operator.lt, ">": operator.gt, "~": lambda a, b: str(b) in str(a)}


class RunRefError(ValueError):
    """A run reference that names no run (one line, with the closest names)."""


def _read_json(path: Path) -> dict:
    try:
        if not path.is_file() or path.stat().st_size > MAX_MANIFEST_BYTES:
            return {}
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def verdict_of(manifest: dict, metrics: dict) -> str:
    """``broken`` (a monitored bound broke: the manifest's ``broken``, or for a run recorded
    before it existed a fired monitor of a claimed guarantee), ``guaranteed``, ``heuristic``
    or ``—``."""
    check = manifest.get("check") if isinstance(manifest.get("check"), dict) else {}
    if "broken" in manifest:
        if manifest["broken"]:
            return "broken"
        return ("guaranteed" if check.get("guaranteed") and manifest.get("monitors") else
                "heuristic" if check else "—")
    fired = any(k.startswith("monitors.") and k.endswith(".violations") and v
                for k, v in metrics.items() if isinstance(v, (int, float)))
    if check.get("guaranteed"):
        return "broken" if fired else "guaranteed"
    return "heuristic" if check else "—"


def broken_of(manifest: dict) -> str | None:
    """The ``broken`` column: ``<monitor> at t=<t> s (ratio <r>)`` or None."""
    b = manifest.get("broken")
    if not isinstance(b, dict):
        return None
    try:
        return f"{b['monitor']} at t={float(b['t']):.4g} s (ratio {float(b['ratio']):.3g})"
    except (KeyError, TypeError, ValueError):
        return "unreadable"


def row_of(run: Path) -> dict:
    """The index row of one run directory (from its manifest and metrics alone)."""
    m = _read_json(run / "manifest.json")
    metrics = {k: v for k, v in _read_json(run / "metrics.json").items()
               if isinstance(v, (int, float, str, bool)) or v is None}
    tags = m.get("tags") if isinstance(m.get("tags"), list) else []
    sweep = run.parent.name if (run.parent / "sweep.json").is_file() else None
    row = {"run": str(run), "name": m.get("name"), "scenario": m.get("scenario"),
           "plant": m.get("plant"), "controller": m.get("controller"), "backend": m.get("backend"),
           "seed": m.get("seed"), "status": m.get("status"), "ending": m.get("ending", m.get("status")),
           "verdict": verdict_of(m, metrics), "broken": broken_of(m), "created": m.get("created"),
           "tags": [str(t) for t in tags], "note": m.get("note"), "sweep": sweep}
    return {**metrics, **row}


class RunIndex:
    """The index of the runs under ``root`` (``runs/`` by default)."""

    def __init__(self, root: str | Path = "runs"):
        self.root = Path(root)
        self.path = self.root / INDEX_FILE

    def _connect(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.path, timeout=30)
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
        got = db.execute("SELECT value FROM meta WHERE key='schema'").fetchone()
        if got is None or int(got[0]) != SCHEMA:
            db.execute("DROP TABLE IF EXISTS runs")
            db.execute("INSERT OR REPLACE INTO meta VALUES ('schema', ?)", (str(SCHEMA),))
        db.execute("CREATE TABLE IF NOT EXISTS runs (run TEXT PRIMARY KEY, stamp TEXT, row TEXT)")
        return db

    def _manifests(self, db: sqlite3.Connection | None = None) -> dict[str, str]:
        """``{run dir: "size:mtime_ns"}`` of every run two levels below the root; a sweep's
        point with no manifest but a row in the sweep's Parquet table: ``"sweep:<parts>"``
        (the table is read only when its parts changed since the index last saw them)."""
        seen_parts = dict(db.execute("SELECT key, value FROM meta WHERE key LIKE 'parts:%'")) if db else {}
        out = {}
        top = str(self.root)
        for group in _subdirs(top):
            for run in _subdirs(group):
                try:
                    st = os.stat(run + "/manifest.json")
                except OSError:
                    continue
                out[run] = f"{st.st_size}:{st.st_mtime_ns}"
            stamp = _parts_stamp(group)
            if not stamp:
                continue
            before, _, listed = seen_parts.get("parts:" + group, "").partition("\n")
            if before == stamp:  # the table is unchanged: the point names it held
                names = json.loads(listed)
            else:
                names = list(_sweep_points(group))
                if db is not None:
                    self._parts_seen.append(("parts:" + group, stamp + "\n" + json.dumps(names)))
            for name in names:
                out.setdefault(os.path.join(group, name), stamp)
        return out

    def _row(self, run: str, stamp: str) -> dict:
        if stamp.startswith("sweep:"):
            group, name = os.path.split(run)
            return sweep_row(Path(group), _sweep_points(group)[name])
        return row_of(Path(run))

    def add(self, runs) -> int:
        """Index (or re-index) the run directories ``runs`` in ONE transaction: a sweep calls
        it once per batch of finished points. Returns the rows written."""
        rows = []
        for run in map(str, runs):
            try:
                st = os.stat(run + "/manifest.json")
            except OSError:
                continue
            rows.append((run, f"{st.st_size}:{st.st_mtime_ns}", orjson.dumps(row_of(Path(run)))))
        if not rows or not self.root.is_dir():
            return 0
        db = self._connect()
        try:
            with db:
                db.executemany("INSERT OR REPLACE INTO runs VALUES (?, ?, ?)", rows)
        finally:
            db.close()
        return len(rows)

    def refresh(self, db: sqlite3.Connection | None = None) -> int:
        """Bring the index up to date with the run directories; returns the rows re-read."""
        own = db is None
        db = db or self._connect()
        try:
            self._parts_seen: list[tuple[str, str]] = []
            seen = self._manifests(db)
            known = dict(db.execute("SELECT run, stamp FROM runs"))
            stale = [r for r, s in seen.items() if known.get(r) != s]
            gone = [r for r in known if r not in seen]
            with db:
                db.executemany("DELETE FROM runs WHERE run = ?", [(r,) for r in gone])
                db.executemany("INSERT OR REPLACE INTO runs VALUES (?, ?, ?)",
                               [(r, seen[r], orjson.dumps(self._row(r, seen[r]))) for r in stale])
                db.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)", self._parts_seen)
            return len(stale)
        finally:
            if own:
                db.close()

    def rows(self) -> list[dict]:
        """Every run's row (index refreshed first), oldest first."""
        if not self.root.is_dir():
            return []
        try:
            db = self._connect()
        except sqlite3.Error:  # a read-only or damaged index: read the manifests directly
            return sorted((row_of(Path(r)) for r in self._manifests()), key=_created)
        try:
            try:
                self.refresh(db)
            except sqlite3.Error:
                pass  # another process holds it, or the file is damaged: what it holds is read
            rows = [orjson.loads(r) for (r,) in db.execute("SELECT row FROM runs")]
        except sqlite3.DatabaseError:
            db.close()
            self.path.unlink(missing_ok=True)  # damaged: rebuilt from the manifests
            return self.rows()
        db.close()
        return sorted(rows, key=_created)

    def query(self, where: list[str] = (), sort: str | None = None) -> list[dict]:
        """The rows matching every ``KEY OP VALUE`` in ``where``, sorted by ``sort``
        (``-KEY`` descending; default: creation time)."""
        tests = [parse_where(w) for w in where]
        rows = [r for r in self.rows() if all(t(r) for t in tests)]
        if sort:
            key, rev = (sort[1:], True) if sort.startswith("-") else (sort, False)
            have = [r for r in rows if r.get(key) is not None]
            rows = sorted(have, key=lambda r: _sortable(r[key]), reverse=rev) + \
                [r for r in rows if r.get(key) is None]
        return rows

    def names(self) -> list[str]:
        return sorted({r["name"] for r in self.rows() if r.get("name")})


def _parts_stamp(group: str) -> str:
    """``"sweep:<name>:<size>:<mtime_ns>;…"`` of a sweep's Parquet parts, ``""`` when the
    folder is no sweep or has no table."""
    if not os.path.isfile(os.path.join(group, "sweep.json")):
        return ""
    try:
        with os.scandir(os.path.join(group, "points")) as it:
            parts = sorted((e.name, e.stat()) for e in it
                           if e.name.startswith("part-") and e.name.endswith(".parquet"))
    except OSError:
        return ""
    return "sweep:" + ";".join(f"{n}:{st.st_size}:{st.st_mtime_ns}" for n, st in parts) if parts else ""


_POINTS: dict[str, tuple[str, dict]] = {}  # sweep folder -> (parts stamp, its points)


def _sweep_points(group: str) -> dict[str, dict]:
    """``{point name: row of the sweep's Parquet table}`` (the latest row of each point, as
    ``sweep.table.read_points`` keeps it); read once per state of the parts."""
    stamp = _parts_stamp(group)
    cached = _POINTS.get(group)
    if cached and cached[0] == stamp:
        return cached[1]
    out: dict[str, dict] = {}
    try:
        import pyarrow.parquet as pq
    except ImportError:
        return out
    for part in sorted(Path(group, "points").glob("part-*.parquet")):
        try:
            rows = pq.read_table(part).to_pylist()
        except Exception:  # noqa: BLE001 - a damaged part: its points have their own files
            continue
        out.update({r["name"]: r for r in rows if isinstance(r.get("name"), str)})
    _POINTS[group] = (stamp, out)
    return out


def sweep_row(sweep_dir: Path, point: dict) -> dict:
    """The index row of a sweep point known only from the sweep's Parquet table (``--log
    summary`` of a point that left no manifest, e.g. one that crashed its worker): status,
    error, seed, grid values by their paths and metrics, the scenario from ``sweep.json``."""
    sweep = _read_json(sweep_dir / "sweep.json")
    definition = sweep.get("definition") if isinstance(sweep.get("definition"), dict) else {}
    grid = {k[5:]: v for k, v in point.items() if k.startswith("grid.") and v is not None}
    metrics = {k[7:]: v for k, v in point.items() if k.startswith("metric.") and v is not None}
    row = {"run": str(sweep_dir / point["name"]), "name": None,
           "scenario": Path(str(definition.get("scenario") or "")).stem or None,
           "plant": None, "controller": None, "backend": None, "seed": point.get("seed"),
           "status": point.get("status"), "ending": point.get("status"), "verdict": "—",
           "broken": None, "created": sweep.get("created"), "tags": [], "note": point.get("error"),
           "sweep": sweep_dir.name}
    return {**metrics, **grid, **row}


def _subdirs(path: str) -> list[str]:
    """The sub-folders of ``path`` (not following links to folders elsewhere)."""
    try:
        with os.scandir(path) as it:
            return [e.path for e in it if e.is_dir(follow_symlinks=False) and not e.name.startswith(".")]
    except OSError:
        return []


def _created(row: dict) -> str:
    return str(row.get("created") or "")


def _sortable(v):
    return (0, v, "") if isinstance(v, (int, float)) and not isinstance(v, bool) else (1, 0, str(v))


def _value(text: str):
    text = text.strip()
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"true": True, "false": False, "null": None}.get(text.lower(), text)


def parse_where(expr: str):
    """``"controller=ampc"``, ``"total_cost < 10"``, ``"tags~baseline"`` → a row test.
    Raises ValueError (one line) for an expression without an operator."""
    for sym in sorted(OPS, key=len, reverse=True):  # "<=" before "<"
        key, found, value = expr.partition(sym)
        if found and key.strip():
            key, want, op = key.strip(), _value(value), OPS[sym]

            def test(row, key=key, want=want, op=op, sym=sym):
                have = row.get(key)
                if key == "tags" and sym in ("=", "==", "~"):
                    return any(op(t, want) for t in have or [])
                if have is None:
                    return want is None and sym in ("=", "==")
                try:
                    return bool(op(have, want))
                except TypeError:
                    return bool(op(str(have), str(want)))
            return test
    raise ValueError(f"--where {expr!r}: expected KEY OP VALUE with OP one of "
                     f"{', '.join(sorted(OPS, key=len, reverse=True))} (e.g. 'total_cost<10', 'tags=baseline')")


def is_run(path: Path) -> bool:
    """A run directory: it has a manifest.json or a log.mcap (of any kind: the readers say
    when one is not a regular file)."""
    return os.path.lexists(path / "manifest.json") or os.path.lexists(path / "log.mcap")


def resolve(ref: str, root: str | Path = "runs") -> list[Path]:
    """The run directories a reference names (module docstring); raises RunRefError."""
    root = Path(root)
    if "\0" in str(ref):
        raise RunRefError("a path contains a NUL byte (\\0); remove it")
    p = Path(ref)
    if p.is_file() and p.suffix in (".mcap", ".json"):
        return [p.parent]
    if p.is_dir():
        if is_run(p):
            return [p]
        runs = sorted(d for d in p.iterdir() if d.is_dir() and is_run(d))
        if runs:
            return runs
        raise RunRefError(f"{ref}: not a run directory (no manifest.json or log.mcap in it), "
                          "nor a folder of runs")
    if ref == "latest":
        rows = RunIndex(root).rows()
        if not rows:
            raise RunRefError(f"latest: no runs under {root}/ (start one with `rampc run`)")
        return [Path(rows[-1]["run"])]
    if ref.startswith("@"):
        name = ref[1:]
        index = RunIndex(root)
        rows = [r for r in index.rows() if r.get("name") == name]
        if rows:
            return [Path(rows[-1]["run"])]
        close = difflib.get_close_matches(name, index.names(), n=3)
        hint = f"; did you mean {', '.join('@' + c for c in close)}?" if close else \
            " (name a run with `rampc run … --name NAME`; `rampc runs` lists them)"
        raise RunRefError(f"{ref}: no run named {name!r} under {root}/{hint}")
    if glob.has_magic(ref):
        runs = sorted(Path(g) for g in glob.glob(ref) if Path(g).is_dir() and is_run(Path(g)))
        if runs:
            return runs
        raise RunRefError(f"{ref}: the pattern matches no run directory")
    close = _near(ref, root)
    hint = f"; did you mean {' or '.join(close)}?" if close else \
        " (a run directory, latest, @NAME, a scenario folder or a glob; `rampc runs` lists them)"
    raise RunRefError(f"{ref}: no such run{hint}")


def _near(ref: str, root: Path) -> list[str]:
    """The folders closest to a reference that names none (difflib): its siblings, and the
    scenario folders and runs under ``root`` (``aircraft_nmpc`` → ``runs/aircraft_nmpc``)."""
    if ref not in ("", ".") and (root / ref).is_dir():
        return [str(root / ref)]
    p = Path(ref)
    pool = _subdirs(str(p.parent)) + _subdirs(str(root))
    pool += [run for group in _subdirs(str(root)) for run in _subdirs(group)]
    pool = [os.path.normpath(x) for x in dict.fromkeys(pool)]
    close = difflib.get_close_matches(os.path.normpath(ref), pool, n=2, cutoff=0.75)
    if not close:  # the same last part elsewhere: runs/x/<run> for a mistyped folder
        by_name = {Path(x).name: x for x in pool}
        close = [by_name[c] for c in difflib.get_close_matches(p.name, list(by_name), n=1, cutoff=0.8)]
    return close


def resolve_all(refs, root: str | Path = "runs") -> list[Path]:
    """Every run the references name, in order, each once."""
    out: list[Path] = []
    for ref in refs:
        for d in resolve(str(ref), root):
            if d not in out:
                out.append(d)
    return out
