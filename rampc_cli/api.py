"""rampc from Python: open a run or a sweep, run a scenario, get numpy arrays or DataFrames.

>>> from rampc_cli.api import open_run, run_scenario
>>> run = run_scenario("aircraft_nmpc", overrides={"controller.horizon": 0.5}, seed=3)
>>> run.metrics["total_cost"]                 # the number `rampc show` prints
>>> t, y = run.series("/plant/y", "y")        # t (k,), y (k, n): the measurements
>>> df = run.frame("/truth/x")                # pandas (pip install "rampc[pandas]")

Everything is read from the run's ``log.mcap`` (and ``manifest.json``), as ``rampc show``
and ``rampc compare`` do: the values are the logged numbers, unchanged. Tables follow
:mod:`rampc_cli.record.table` (vector fields as ``y[0]``, ``y[1]`` … with signal names and
units).
"""

from __future__ import annotations

import json
import sys
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from rampc_cli.record.mcap_read import RunLog
from rampc_cli.record.salvage import DamagedFile, load_json_object, read_log
from rampc_cli.record.table import Table, topic_table

__all__ = ["Run", "Sweep", "find_runs", "open_run", "open_sweep", "run_scenario", "run_sweep", "PandasMissing",
           "DamagedFile", "DamagedLog"]


class DamagedLog(UserWarning):
    """A run whose ``log.mcap`` was damaged and partly recovered (``Run.note`` says what
    was read, as ``rampc show`` does)."""


class PandasMissing(ImportError):
    """``Run.frame`` / ``Sweep.frame`` need pandas, an optional extra."""


def _pandas():
    try:
        import pandas
    except ImportError:
        raise PandasMissing('DataFrames need pandas: pip install "rampc[pandas]" (or pip install '
                            'pandas); Run.table(topic) and Run.series(topic, field) work '
                            'without it') from None
    return pandas


def _run_dir(path: str | Path, root: str | Path = "runs") -> Path:
    from rampc_cli.record.index import resolve

    p = Path(path)
    if p.is_file() and p.suffix in (".mcap", ".json"):
        p = p.parent
    elif str(path) == "latest" or str(path).startswith("@"):
        p = resolve(str(path), root)[0]
    if not (p / "log.mcap").exists():
        raise FileNotFoundError(f"{path}: not a run directory (no log.mcap in it)")
    return p


@dataclass
class Run:
    """One run directory ``path``, read from its ``log.mcap`` (``log``, the parsed
    :class:`~rampc_cli.record.mcap_read.RunLog`) and ``manifest.json``."""

    path: Path
    log: RunLog = field(repr=False)

    @property
    def scenario(self) -> dict:
        """The fully resolved scenario (every default, override and the seed)."""
        return self.log.scenario

    @property
    def note(self) -> str | None:
        """``None`` for a sound log, else ``rampc show``'s note (``"recovered: …"``)."""
        return self.log.note

    @cached_property
    def manifest(self) -> dict:
        """``manifest.json``: status, times, command line, versions ({} when absent);
        :class:`DamagedFile` (a ValueError) naming it when it is not a JSON object."""
        p = self.path / "manifest.json"
        return load_json_object(p) if p.exists() or p.is_symlink() else {}

    @property
    def status(self) -> str:
        return self.manifest.get("status", "unknown")

    @cached_property
    def metrics(self) -> dict:
        """The run's metrics, computed from the MCAP (the numbers of ``rampc show``)."""
        from rampc_cli.analysis.metrics import compute_metrics

        return compute_metrics(self.log)

    @property
    def topics(self) -> list[str]:
        """The MCAP topics (channels) of the run, sorted."""
        return self.log.topics()

    @property
    def signals(self) -> dict:
        """``{topic: {field: {"names", "unit", "description"}}}`` from the MCAP metadata."""
        return self.log.signals

    def series(self, topic: str, field: str) -> tuple[np.ndarray, np.ndarray]:
        """``(t, values)`` of one field: ``t`` (k,) in simulated seconds, values stacked on
        the first axis, e.g. ``series("/plant/y", "y")`` → ``(k,)``, ``(k, n)``.

        For a topic whose ``t`` is a time grid (``/truth/segment``), the grids are joined:
        ``series("/truth/segment", "x")`` is the dense true trajectory."""
        if topic not in self.log.messages:
            raise KeyError(f"no topic {topic!r} in {self.path}; topics: {', '.join(self.topics)}")
        msgs = self.log.messages[topic]
        if msgs and field not in msgs[0]:
            raise KeyError(f"{topic} has no field {field!r}; fields: {', '.join(msgs[0])}")
        if msgs and isinstance(msgs[0].get("t"), list) and field != "t":
            t = np.concatenate([np.asarray(m["t"], float) for m in msgs])
            parts = [np.asarray(m[field], float) for m in msgs]
            v = np.concatenate(parts)
            if len(v) != len(t):
                raise ValueError(f"{topic}.{field} is not sampled on the grid t (use "
                                 f"table/frame: one row per grid point, NaN where absent)")
            return t, v
        return self.log.series(topic, field)

    def table(self, topic: str) -> Table:
        """Returns one ``topic`` as flat columns (a numpy :class:`Table`), without pandas."""
        return topic_table(self.log, topic)

    def frame(self, topic: str | None = None):
        """A pandas DataFrame. ``frame()``: one row per step, the run at a glance — ``t``,
        ``step`` and every state (``/truth/x``), input (``/plant/u``), measurement
        (``/plant/y``) and disturbance (``/truth/delta``) by its signal name (``x1``, ``u``,
        ``x1 measured``, ``Δ1``; topics the run lacks, e.g. the truth on hardware, are left
        out). ``frame(topic)``: one topic, a row per message (per grid point for
        ``/truth/segment`` and ``/controller/prediction``), ``t`` and ``step`` kept, vector
        elements named by their signal name where it has one (else ``y[0]`` …). Either way
        ``df.attrs["units"]`` maps each column to its unit and ``df.attrs["fields"]`` to the
        logged element (``"x2"`` → ``"/truth/x x[1]"``)."""
        if topic is None:
            return self._wide_frame()
        pd = _pandas()
        tab = self.table(topic)
        names = _column_names(tab)
        df = pd.DataFrame({n: c.values for n, c in zip(names, tab.columns)})
        df.attrs.update(topic=topic, units={n: c.unit for n, c in zip(names, tab.columns)},
                        fields={n: c.name for n, c in zip(names, tab.columns)})
        return df

    def _wide_frame(self):
        pd = _pandas()
        wide, units, fields = None, {}, {}
        for topic in WIDE_TOPICS:
            if topic not in self.log.messages:
                continue
            df = self.frame(topic)
            keep = [c for c in df.columns if c not in ("t", "step")]
            taken = set(wide.columns) if wide is not None else set()
            rename = {c: f"{c} ({topic})" for c in keep if c in taken}
            part = df[["t", "step", *keep]].rename(columns=rename)
            units.update({rename.get(c, c): df.attrs["units"][c] for c in keep})
            fields.update({rename.get(c, c): f"{topic} {df.attrs['fields'][c]}" for c in keep})
            wide = part if wide is None else wide.merge(part.drop(columns="t"), on="step", how="outer")
        if wide is None:
            return pd.DataFrame({"t": [], "step": []})
        wide = wide.sort_values("step", kind="stable").reset_index(drop=True)
        wide.attrs.update(units={"t": "s", "step": "", **units}, fields=fields)
        return wide

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """Returns the dense true state trajectory ``(t (k,), x (k, n))``; takes no arguments."""
        return self.log.trajectory()


WIDE_TOPICS = ("/truth/x", "/plant/u", "/plant/y", "/truth/delta")  # Run.frame(), in column order


def _column_names(tab: Table) -> list[str]:
    """Each column's signal name where the plant gives one (unique, not ``t``/``step``),
    else the logged element name (``y[0]``)."""
    wanted = [c.signal or c.name for c in tab.columns]
    fixed = {"t", "step", "t0"}
    out = []
    for c, w in zip(tab.columns, wanted):
        clash = wanted.count(w) > 1 or (w in fixed and c.name != w)
        out.append(c.name if clash or c.name in fixed else w)
    return out


def open_run(path: str | Path, root: str | Path = "runs") -> Run:
    """Open the run ``path``: its directory (or ``log.mcap``), ``"latest"`` or ``"@NAME"``
    (looked up under ``root``); returns a :class:`Run`; raises FileNotFoundError, or
    :class:`rampc_cli.record.index.RunRefError` (a ValueError) for a name that names no run.
    The log is read as ``rampc show`` reads it: a damaged one that was partly recovered
    warns (:class:`DamagedLog`, ``Run.note``), an unreadable one raises :class:`DamagedFile`."""
    d = _run_dir(path, root)
    log = read_log(d / "log.mcap")
    if log.note and not log.messages:
        raise DamagedFile(f"{d / 'log.mcap'}: {log.note}")
    if log.note:
        warnings.warn(f"{d / 'log.mcap'}: {log.note}", DamagedLog, stacklevel=2)
    return Run(d, log)


def find_runs(where: list[str] | tuple = (), sort: str | None = None, root: str | Path = "runs") -> list[dict]:
    """The runs under ``root`` as rows of the run index (``rampc runs``): ``where`` holds
    ``"KEY OP VALUE"`` filters (``"controller=ampc"``, ``"total_cost<10"``, ``"tags=baseline"``),
    ``sort`` a key (``"-total_cost"`` descending). Returns a list of dicts (``run``, ``name``,
    ``scenario``, ``plant``, ``controller``, ``ending``, ``verdict``, ``tags``, every metric …);
    ``open_run(row["run"])`` opens one."""
    from rampc_cli.record.index import RunIndex

    return RunIndex(root).query(list(where), sort)


@dataclass
class Sweep:
    """A sweep directory ``path``: its ``definition`` (``sweep.json``), its ``status`` and
    ``rows``, one per point (grid values, seed, status, metrics: from the sweep's Parquet
    table, else recomputed from each point's MCAP, as ``rampc show`` does)."""

    path: Path
    definition: dict
    status: str
    rows: list[dict]

    @property
    def parameters(self) -> list[str]:
        """The gridded scenario paths, e.g. ``["controller.horizon"]``."""
        return [p for p, _ in self.definition.get("grid", [])]

    @property
    def metric_names(self) -> list[str]:
        return list(dict.fromkeys(k for r in self.rows for k in r["metrics"]))

    def run(self, point: str | int) -> Run:
        """Returns the :class:`Run` of one ``point``, by name (``"p0007"``) or index."""
        rec = self.rows[point] if isinstance(point, int) else next(
            (r for r in self.rows if r["point"] == point), None)
        if rec is None:
            raise KeyError(f"{self.path}: no point {point!r}")
        return open_run(rec["run_dir"])

    def records(self) -> list[dict]:
        """Returns flat rows (dicts): point, seed, each grid parameter, status, then every
        metric; takes no arguments."""
        out = []
        for r in self.rows:
            flat = {"point": r["point"], "seed": r["seed"], **r["grid"], "status": r["status"]}
            flat.update({k: r["metrics"].get(k) for k in self.metric_names})
            out.append(flat)
        return out

    def __repr__(self) -> str:
        done = sum(r["status"] == "completed" for r in self.rows)
        return (f"Sweep({str(self.path)!r}: {len(self.rows)} points, {done} completed, "
                f"parameters {self.parameters}, status {self.status})")

    def frame(self):
        """Returns points × metrics as a pandas DataFrame (index: point name); takes no
        arguments."""
        pd = _pandas()
        return pd.DataFrame(self.records()).set_index("point")


def open_sweep(path: str | Path) -> Sweep:
    """Open the sweep directory ``path`` (``sweep.json``); returns a :class:`Sweep`, each
    completed point's metrics from the sweep's Parquet table (``points/``, written as the
    points finished), recomputed from its ``log.mcap`` only where the table has no row."""
    from rampc_cli.sweep.summary import load_sweep
    from rampc_cli.sweep.table import read_points

    p = Path(path)
    if not (p / "sweep.json").exists():
        raise FileNotFoundError(f"{path}: not a sweep directory (no sweep.json in it)")
    state = load_sweep(p)  # DamagedFile (a ValueError) naming sweep.json when it is not a sweep's
    table = read_points(p) or {}
    rows = []
    typed = _grid_types(p, state)
    for rec in state["points"]:
        run_dir = Path(str(rec.get("run_dir") or rec["name"]))
        if not run_dir.is_absolute() and not run_dir.exists():
            run_dir = p / rec["name"]
        row = table.get(rec["name"])
        metrics, error = {}, rec.get("error")
        if rec["status"] == "completed" and row is not None and row.get("status") == "completed":
            metrics = row["metrics"]
        elif (run_dir / "log.mcap").exists() and rec["status"] == "completed":
            log = read_log(run_dir / "log.mcap")
            if log.note:  # said per point, as `rampc show` does for the sweep
                error = f"{run_dir / 'log.mcap'}: {log.note}"
                warnings.warn(error, DamagedLog, stacklevel=2)
            if log.messages:
                metrics = Run(run_dir, log).metrics
        rows.append({"point": rec["name"], "seed": rec["seed"],
                     "grid": {k: typed(k, v) for k, v in dict(rec["grid"]).items()},
                     "status": rec["status"], "error": error, "metrics": metrics,
                     "run_dir": str(run_dir)})
    return Sweep(p, state["definition"], state.get("status", "unknown"), rows)


def run_sweep(scenario: str | Path, grid: Mapping[str, list] | None = None, seeds=None,
              overrides: Mapping[str, Any] | None = None, duration: float | None = None,
              executor: str = "local", workers: int | None = None, address: str | None = None,
              name: str | None = None, out: str | Path = "runs", resume: bool = False) -> Sweep:
    """Run a sweep as ``rampc sweep`` does and return it opened (:class:`Sweep`).

    ``scenario``: a file or a shipped scenario's name; ``grid``: ``{"controller.horizon":
    [0.5, 1.0], …}`` (the product of all lists); ``seeds``: a list of ints or ``"0..63"``;
    ``overrides`` as in :func:`run_scenario` (for every point); ``duration`` (s, None: the
    scenario's); the sweep directory is made under ``out``; ``executor``, ``workers``,
    ``address``, ``name``, ``resume`` as the command's options. Raises
    :class:`rampc_cli.config.errors.ScenarioError` when a point is invalid."""
    from rampc_cli.config.shipped import find_scenario
    from rampc_cli.sweep import parse_seeds
    from rampc_cli.sweep import run_sweep as sweep

    source = str(find_scenario(scenario))
    if isinstance(seeds, str):
        seeds = parse_seeds(seeds)
    cells = [(path, [v if isinstance(v, str) else json.dumps(v) for v in values])
             for path, values in (grid or {}).items()]
    sets = [_override(k, v) for k, v in (overrides or {}).items()]
    result = sweep(source, sets=sets, duration=duration, grid=cells,
                   seeds=list(seeds) if seeds is not None else None, executor=executor,
                   workers=workers, address=address, name=name, out=str(out), resume=resume)
    return open_sweep(result.path)


def _grid_types(sweep_dir: Path, state: dict):
    """``typed(path, text)``: a grid value (given on the command line as text) as the type the
    scenario schema gave it in the resolved scenario of a point (float for
    ``controller.horizon``), so that sweep frames sort and plot numerically."""
    import yaml

    kinds: dict[str, type] = {}
    for rec in state.get("points", []):
        f = Path(rec.get("run_dir", "")) / "scenario.yaml"
        if not f.is_file():
            f = sweep_dir / str(rec.get("name")) / "scenario.yaml"
        if f.is_file() and f.stat().st_size < 1 << 20:
            resolved = yaml.safe_load(f.read_text(encoding="utf-8")) or {}
            for path in dict(rec.get("grid", {})):
                value = resolved
                for part in path.split("."):
                    value = value.get(part) if isinstance(value, dict) else None
                if isinstance(value, (bool, int, float, str)):
                    kinds[path] = type(value)
            break

    def typed(path: str, text):
        kind = kinds.get(path)
        if kind is None or not isinstance(text, str):
            return text
        try:
            value = yaml.safe_load(text)
            return kind(value) if kind is not bool or isinstance(value, bool) else text
        except (ValueError, TypeError, yaml.YAMLError):
            return text
    return typed


def _override(path: str, value: Any) -> str:
    """``--set PATH=VALUE`` text for a Python value (JSON is YAML)."""
    return f"{path}={value if isinstance(value, str) else json.dumps(value)}"


def run_scenario(scenario: str | Path | Mapping, overrides: Mapping[str, Any] | None = None,
                 seed: int | None = None, duration: float | None = None, out: str | Path = "runs",
                 rerun: str = "off", name: str | None = None, tags=(), note: str | None = None) -> Run:
    """Validate and run a scenario; return the finished :class:`Run`.

    ``scenario``: a file, a shipped scenario's name (``"aircraft_nmpc"``) or a mapping with
    the scenario's fields. ``overrides``: ``{"controller.horizon": 0.5, …}``, the same as
    ``--set`` (a string value is parsed as YAML). The run directory is created under ``out``
    as by ``rampc run``; ``seed`` and ``duration`` (s) as ``--seed`` and ``--duration`` (None:
    the scenario's); ``rerun`` as ``--rerun`` (default ``off``); ``name``, ``tags``,
    ``note`` as ``--name``, ``--tag``, ``--note`` (found again by :func:`find_runs`). Raises
    :class:`rampc_cli.config.ScenarioError` for an invalid scenario and RuntimeError when
    the run fails (the run directory and its ``error.txt`` stay)."""
    import yaml

    from rampc_cli.config.load import load_model
    from rampc_cli.config.shipped import find_scenario
    from rampc_cli.runner import execute
    from rampc_cli.scenario import load_scenario, scenario_model

    sets = [_override(k, v) for k, v in (overrides or {}).items()]
    if isinstance(scenario, Mapping):
        source = None
        sets += [f"seed={seed}"] if seed is not None else []
        sets += [f"duration={duration}"] if duration is not None else []
        text = yaml.safe_dump(dict(scenario), sort_keys=False, allow_unicode=True)
        scn = load_model(scenario_model(), text, "<mapping>", sets)
    else:
        source = str(find_scenario(scenario))
        scn = load_scenario(source, sets, seed, duration)
    outcome = execute(scn, Path(out), rerun=rerun, source=source,
                      argv=[Path(sys.argv[0]).name, "(rampc_cli.api.run_scenario)"],
                      warn=lambda msg: print(f"warning: {msg}", file=sys.stderr),
                      labels={k: v for k, v in (("name", name), ("tags", list(tags)), ("note", note)) if v})
    if outcome.status == "failed":
        raise RuntimeError(f"the run failed: {outcome.error} (see {outcome.run_dir.path / 'error.txt'})")
    return open_run(outcome.run_dir.path)
