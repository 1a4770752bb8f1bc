"""``rampc sweep``: Monte Carlo over seeds × a parameter grid, locally or on Dask.

A sweep is the product of the grid (``--grid PATH=V1,V2,…``, repeatable) and the seeds
(``--seeds 0..63`` or ``0,3,7``). Every point is an ordinary run directory
``runs/<sweep name>/p0007/`` whose scenario is the base scenario with the point's
overrides; the point's seed is the listed seed, so ``rampc run SCENARIO --seed S --set …``
reproduces any point exactly. ``sweep.json`` records the definition, the executor and the
status of every point (rewritten atomically after each point); ``summary.json`` holds the
aggregate (mean, std, min, max of every metric over the seeds, per grid point).

Every point is validated before anything is submitted. A failing point is recorded with
its error and the others go on. ``--resume`` skips the points whose run directory says
``completed`` (the run's own manifest is the truth, so a point that finished after the
sweep was killed still counts).

One live process per sweep folder: ``sweep.lock`` (an ``flock`` plus the owner's pid) is
held while a sweep runs, so a second ``rampc sweep``/``--resume`` on the folder is refused
while the owner lives and a lock left by a killed process is simply free. A ``running``
sweep whose lock is free is shown as ``interrupted``. Local pool workers die with the
sweep (Linux ``PR_SET_PDEATHSIG``), even when it is SIGKILLed. Aggregates count only
points whose own manifest says ``completed`` and whose metrics are complete.

Executors run the same function (:func:`run_point`) on the same inputs: ``local`` is a
process pool sized to the machine; ``dask`` submits to a ``dask.distributed`` scheduler
(``--address``) or to a LocalCluster on loopback when none is given.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rampc_cli.record.rundir import RunDir, utc_now
from rampc_cli.record.salvage import DamagedFile, load_json_object
from rampc_cli.yamlio import Problem, ScenarioError

SWEEP_FILE = "sweep.json"
LOCK_FILE = "sweep.lock"
DASK_TIMEOUT_S = 10
SUMMARY_FILE = "summary.json"


MAX_POINTS = 100_000  # points per sweep (seeds × grid): each is a run directory
MAX_SEED = 2**64 - 1
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")


def check_name(name: str) -> None:
    """A sweep name is a directory name under --out, never a path (no separators, no ``..``)."""
    if not NAME.fullmatch(name) or ".." in name:
        raise ScenarioError([Problem(f"--name {name}", 0, 0, "", "a sweep name is a folder name: "
                                     "letters, digits, _ . - (no '/', no '..', at most 100 "
                                     "characters); use --out to choose where it goes")])


def parse_seeds(text: str | None) -> list[int] | None:
    """``0..63`` (inclusive), ``0,3,7`` or a mix ``0..3,10``; at most ``MAX_POINTS`` seeds,
    each below 2⁶⁴."""
    if not text:
        return None
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)\.\.(\d+)", part)
        if m:
            a, b = int(m[1]), int(m[2])
            if b < a:
                raise ValueError(f"--seeds {text}: range {part} is empty")
            if b > MAX_SEED:
                raise ValueError(f"--seeds {text}: seed {b} is not below 2^64")
            if len(seeds) + b - a + 1 > MAX_POINTS:
                raise ValueError(f"--seeds {text}: {len(seeds) + b - a + 1} seeds; a sweep has at "
                                 f"most {MAX_POINTS} points")
            seeds += range(a, b + 1)
        elif part.isdigit() and part.isascii():
            if int(part) > MAX_SEED:
                raise ValueError(f"--seeds {text}: seed {part} is not below 2^64")
            seeds.append(int(part))
        else:
            raise ValueError(f"--seeds {text}: '{part}' is not N or A..B (non-negative integers)")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds {text}: a seed is listed twice")
    return seeds


def parse_grid(items) -> list[tuple[str, list[str]]]:
    """``PATH=V1,V2`` → (PATH, [V1, V2]); a value may be a YAML list in brackets."""
    grid = []
    for item in items:
        path, eq, values = item.partition("=")
        if not eq or not path.strip() or not values.strip():
            raise ValueError(f"--grid {item}: expected PATH=V1,V2,... e.g. controller.horizon=1.0,1.5")
        parts, depth, cur = [], 0, ""
        for ch in values:  # split on commas outside brackets: x0=[1,0],[0,1]
            depth += ch in "[{"
            depth -= ch in "]}"
            if ch == "," and depth == 0:
                parts.append(cur.strip())
                cur = ""
            else:
                cur += ch
        parts.append(cur.strip())
        if any(not p for p in parts):
            raise ValueError(f"--grid {item}: empty value")
        if path.strip() in (g[0] for g in grid):
            raise ValueError(f"--grid {item}: {path.strip()} is gridded twice")
        grid.append((path.strip(), parts))
    return grid


@dataclass
class Point:
    index: int
    grid: dict[str, str]  # path -> value text
    seed: int

    @property
    def name(self) -> str:
        return f"p{self.index:04d}"

    def overrides(self) -> list[str]:
        return [f"{k}={v}" for k, v in self.grid.items()] + [f"seed={self.seed}"]

    @property
    def key(self) -> str:
        """The grid point (without the seed), for aggregation."""
        return ", ".join(f"{k}={v}" for k, v in self.grid.items()) or "(base)"


def make_points(grid, seeds: list[int]) -> list[Point]:
    total = len(seeds)
    for _path, vals in grid:
        total *= len(vals)
    if total > MAX_POINTS:
        raise ScenarioError([Problem("--grid/--seeds", 0, 0, "", f"{total} points (seeds × grid); a "
                                     f"sweep has at most {MAX_POINTS}")])
    combos = itertools.product(*[[(p, v) for v in vals] for p, vals in grid]) if grid else [()]
    points = []
    for combo in combos:
        for seed in seeds:
            points.append(Point(len(points), dict(combo), seed))
    return points


def validate_points(scenario_path: str, sets, duration, points: list[Point]):
    """Validate every distinct grid point once (the seed cannot make a scenario invalid)."""
    from rampc_cli.scenario import load_scenario

    problems, base_name, seen = [], None, set()
    for p in points:
        if p.key in seen:
            continue
        seen.add(p.key)
        try:
            scn = load_scenario(scenario_path, [*sets, *p.overrides()], None, duration)
            base_name = base_name or scn.name
        except ScenarioError as err:
            grid_args = {f"--set {k}={v}" for k, v in p.grid.items()}
            for prob in err.problems:
                path = prob.path.replace("--set ", "--grid ", 1) if prob.path in grid_args else prob.path
                problems.append(Problem(path, prob.line, prob.col, prob.field, prob.message))
    if problems:
        unique = list(dict.fromkeys(problems))
        raise ScenarioError(unique)
    return base_name


def run_point(scenario_path: str, sets: list[str], duration, run_dir: str) -> dict:
    """Run one point in a worker (process pool or Dask): the same function for both."""
    from rampc_cli.runner import execute
    from rampc_cli.scenario import load_scenario

    _exit_if_orphaned()
    try:
        scn = load_scenario(scenario_path, sets, None, duration)
        out = execute(scn, Path(run_dir).parent, rerun="off", run_dir=Path(run_dir),
                      logger="inline", source=scenario_path,
                      argv=["rampc", "run", scenario_path, *[f"--set {s}" for s in sets]],
                      warn=lambda msg: None)
        _exit_if_orphaned()
        return {"status": out.status, "error": out.error, "metrics": out.metrics,
                "wall_time_s": round(out.wall_time, 4)}
    except Exception as exc:  # noqa: BLE001 - a broken point is recorded, the sweep goes on
        return {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "metrics": {}}


def point_done(run_dir: Path) -> dict | None:
    """The result of a point that already completed (from its own files), else None."""
    try:
        manifest = load_json_object(run_dir / "manifest.json")
        if manifest.get("status") != "completed":
            return None
        metrics = load_json_object(run_dir / "metrics.json")
        if not metrics_complete(metrics):
            return None
        return {"status": "completed", "error": None, "metrics": metrics,
                "wall_time_s": manifest.get("wall_time_s")}
    except DamagedFile:
        return None


def metrics_complete(metrics) -> bool:
    """A completed run's metrics: an object of numbers (or nulls) with at least one update."""
    return (isinstance(metrics, dict) and isinstance(metrics.get("updates"), int)
            and metrics["updates"] >= 1 and all(
        v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in metrics.values()))


def verified(records: list[dict]) -> list[dict]:
    """The records with ``completed`` kept only where the point's own manifest says
    completed and its metrics are complete (a point half-written by another process, or
    damaged since, is not aggregated: it counts as ``unverified``)."""
    out = []
    for rec in records:
        if rec.get("status") == "completed":
            done = point_done(Path(rec["run_dir"])) if isinstance(rec.get("run_dir"), str) else None
            if done is None:
                rec = {**rec, "status": "unverified",
                       "error": "its manifest does not say completed or its metrics are incomplete"}
            else:
                rec = {**rec, "metrics": done["metrics"]}
        out.append(rec)
    return out


_PARENT: int | None = None  # the sweep process, in a local pool worker


def _ignore_sigint() -> None:
    """Pool workers leave Ctrl-C to the run in progress (which stops cleanly) and to the
    sweep, instead of dying with a traceback between points; and they die with the sweep
    (:func:`_die_with_parent`)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()


def _die_with_parent() -> None:
    """Linux: SIGTERM this worker when the sweep process dies (even by SIGKILL). An idle
    worker dies at once; a worker in a run ends it as ``interrupted`` (the runner's stop
    flag) and then exits in :func:`_exit_if_orphaned` instead of taking a queued point."""
    import ctypes
    import signal

    global _PARENT
    _PARENT = os.getppid()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: orphans still stop at their next point
        pass
    if os.getppid() != _PARENT:  # the parent died before prctl took effect
        os._exit(1)


def _exit_if_orphaned() -> None:
    if _PARENT is not None and os.getppid() != _PARENT:
        os._exit(1)  # the sweep is gone: run nothing more; the points on disk are the truth


class Executor:
    """``submit(fn, *args) -> future``; ``as_completed(futures)``; ``close()``."""

    def __init__(self, kind: str, workers: int | None, address: str | None):
        self.kind = kind
        self.workers = workers or os.cpu_count() or 1
        if kind == "local":
            import multiprocessing
            import threading
            from concurrent.futures import ProcessPoolExecutor

            import rampc_cli.runner  # noqa: F401 - imported once here, inherited by forked workers

            # fork when this process is single-threaded (safe, and the workers start warm with
            # everything imported); spawn otherwise (each worker then imports rampc itself)
            fork_ok = "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1
            ctx = multiprocessing.get_context("fork" if fork_ok else "spawn")
            self.pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_ignore_sigint)
            self.cluster = None
        elif kind == "dask":
            try:
                from dask.distributed import Client, LocalCluster
            except ImportError:
                raise RuntimeError("the dask executor needs dask.distributed: "
                                   "pip install 'rampc[dask]'") from None
            if address:
                self.cluster = None
                try:
                    self.pool = Client(address, timeout=f"{DASK_TIMEOUT_S}s")
                except (OSError, TimeoutError, ValueError, TypeError) as exc:
                    raise RuntimeError(f"cannot reach the Dask scheduler at {address} within "
                                       f"{DASK_TIMEOUT_S} s ({type(exc).__name__}: {exc}); start one "
                                       "(`dask scheduler`) or drop --address for a local cluster") from None
            else:
                self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                            processes=True, host="127.0.0.1",
                                            dashboard_address="127.0.0.1:0")
                self.pool = Client(self.cluster)
        else:
            raise ValueError(f"unknown executor {kind!r}")

    def submit(self, fn, *args):
        if self.kind == "dask":
            return self.pool.submit(fn, *args, pure=False)
        return self.pool.submit(fn, *args)

    def as_completed(self, futures):
        if self.kind == "dask":
            from dask.distributed import as_completed

            return as_completed(futures)
        from concurrent.futures import as_completed

        return as_completed(futures)

    def cancel(self, futures) -> None:
        for f in futures:
            f.cancel()

    def close(self) -> None:
        if self.kind == "dask":
            self.pool.close()
            if self.cluster is not None:
                self.cluster.close()
        else:
            self.pool.shutdown(wait=True, cancel_futures=True)


class SweepLock:
    """One live process per sweep folder: ``sweep.lock`` holds an ``flock`` for as long as the
    sweep runs (the kernel drops it when the process dies, so a stale lock is never a
    problem) and the owner's pid, host and start time for the message."""

    def __init__(self, sweep_dir: Path):
        self.path = Path(sweep_dir) / LOCK_FILE
        self.fd: int | None = None

    def acquire(self) -> None:
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            owner = lock_owner(self.path.parent) or {}
            raise ScenarioError([Problem(str(self.path.parent), 0, 0, "", (
                f"this sweep is being run by process {owner.get('pid', '?')} on "
                f"{owner.get('host', '?')} since {owner.get('started', '?')}; wait for it to end "
                "(or stop it) before --resume, or pass --name for a new sweep"))]) from None
        import platform

        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "host": platform.node(),
                                 "started": utc_now()}).encode())
        self.fd = fd

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # drops the flock; the file stays (unlinking would race)
            self.fd = None


def lock_owner(sweep_dir: Path) -> dict | None:
    """The owner ``{pid, host, started}`` of a live sweep in ``sweep_dir``, or None when no
    live process holds its lock."""
    import fcntl

    path = Path(sweep_dir) / LOCK_FILE
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            return None  # nobody holds it: a stale or released lock
        except OSError:
            pass
        try:
            owner = json.loads(os.read(fd, 4096) or b"{}")
            return owner if isinstance(owner, dict) else {}
        except ValueError:
            return {}
    finally:
        os.close(fd)


def live_status(sweep_dir: Path, state: dict) -> str:
    """The sweep's status as recorded, except that a ``running`` sweep whose process is gone
    (killed before it could say so) is ``interrupted``."""
    status = state.get("status", "unknown") if isinstance(state, dict) else "unknown"
    if status == "running" and lock_owner(sweep_dir) is None:
        return "interrupted"
    return str(status)


@dataclass
class SweepResult:
    path: Path
    status: str  # completed | completed_with_failures | interrupted
    points: list[dict]
    wall_time: float


def write_json(path: Path, data: dict) -> None:
    RunDir(path.parent).write_json(path, data)


def run_sweep(scenario_path: str, *, sets=(), duration=None, grid=(), seeds=None, executor="local",
              workers=None, address=None, name=None, out="runs", resume=False,
              progress: Callable | None = None, should_stop: Callable[[], bool] = lambda: False
              ) -> SweepResult:
    from rampc_cli.scenario import load_scenario

    if name is not None:
        check_name(name)
    base = load_scenario(scenario_path, sets, None, duration)
    seeds = seeds if seeds is not None else [base.seed]
    points = make_points(grid, seeds)
    validate_points(scenario_path, sets, duration, points)
    sweep_dir = Path(out) / (name or f"{base.name}-sweep")
    definition = {"scenario": str(scenario_path), "sets": list(sets), "duration": duration,
                  "grid": [[p, v] for p, v in grid], "seeds": seeds}
    sweep_file = sweep_dir / SWEEP_FILE
    sweep_dir.mkdir(parents=True, exist_ok=True)
    lock = SweepLock(sweep_dir)
    lock.acquire()
    try:
        return _run_locked(sweep_dir, sweep_file, definition, points, scenario_path, sets, duration,
                           executor, workers, address, resume, progress, should_stop)
    finally:
        lock.release()


def _run_locked(sweep_dir, sweep_file, definition, points, scenario_path, sets, duration, executor,
                workers, address, resume, progress, should_stop) -> SweepResult:
    if sweep_file.exists():
        try:
            old = load_json_object(sweep_file)
        except DamagedFile as exc:
            raise ScenarioError([Problem(str(sweep_dir), 0, 0, "", f"{exc}; remove the folder or "
                                         "pass --name for a new sweep")]) from None
        if not resume:
            raise ScenarioError([Problem(str(sweep_dir), 0, 0, "", "a sweep with this name exists; "
                                         "pass --resume to complete it or --name for a new one")])
        if old.get("definition") != definition:
            raise ScenarioError([Problem(str(sweep_dir), 0, 0, "", "--resume: the grid, seeds or "
                                         "overrides differ from the sweep on disk")])
    records = [{"index": p.index, "name": p.name, "grid": p.grid, "seed": p.seed,
                "run_dir": str(sweep_dir / p.name), "status": "pending", "error": None,
                "metrics": {}} for p in points]
    state = {"definition": definition, "executor": executor, "workers": workers,
             "address": address, "status": "running", "created": utc_now(), "ended": None,
             "points": records}
    todo = []
    for p, rec in zip(points, records):
        done = point_done(sweep_dir / p.name) if resume else None
        if done:
            rec.update(done, resumed=True)
        else:
            todo.append(p)
    write_json(sweep_file, state)
    t0 = time.perf_counter()
    counts = {"done": len(points) - len(todo), "failed": 0, "total": len(points)}
    if progress:
        progress(counts)
    status = "completed"
    if todo:
        ex = Executor(executor, workers, address)
        futures = {}
        try:
            for p in todo:
                f = ex.submit(run_point, str(scenario_path), [*sets, *p.overrides()], duration,
                              str(sweep_dir / p.name))
                futures[f] = p
                records[p.index]["status"] = "submitted"
            for f in ex.as_completed(list(futures)):
                p = futures[f]
                try:
                    res = f.result()
                except Exception as exc:  # noqa: BLE001 - a worker died: record the point
                    res = {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "metrics": {}}
                records[p.index].update(res)
                counts["done"] += 1
                counts["failed"] += res["status"] != "completed"
                write_json(sweep_file, state)
                if progress:
                    progress(counts)
                if should_stop():
                    status = "interrupted"
                    ex.cancel(list(futures))
                    break
        except KeyboardInterrupt:
            status = "interrupted"
            ex.cancel(list(futures))
        finally:
            ex.close()
    for rec in records:
        if rec["status"] in ("submitted", "pending"):
            rec["status"] = "not run" if status == "interrupted" else rec["status"]
    if status == "completed" and any(r["status"] != "completed" for r in records):
        status = "completed_with_failures"
    state.update(status=status, ended=utc_now(), wall_time_s=round(time.perf_counter() - t0, 3))
    write_json(sweep_file, state)
    write_json(sweep_dir / SUMMARY_FILE, {"groups": aggregate(verified(records))})
    return SweepResult(sweep_dir, status, records, time.perf_counter() - t0)


def aggregate(records: list[dict]) -> list[dict]:
    """Per grid point: count, failures and mean/std/min/max of every metric over seeds."""
    groups: dict[str, list[dict]] = {}
    for rec in records:
        key = ", ".join(f"{k}={v}" for k, v in rec["grid"].items()) or "(base)"
        groups.setdefault(key, []).append(rec)
    out = []
    for key, recs in groups.items():
        ok = [r for r in recs if r["status"] == "completed"]
        stats = {}
        names = list(dict.fromkeys(k for r in ok for k in r["metrics"]))
        for k in names:
            vals = np.array([r["metrics"][k] for r in ok if isinstance(r["metrics"].get(k), (int, float))],
                            float)
            if vals.size:
                stats[k] = {"mean": float(vals.mean()), "std": float(vals.std(ddof=1)) if vals.size > 1 else 0.0,
                            "min": float(vals.min()), "max": float(vals.max())}
        out.append({"grid": recs[0]["grid"], "key": key, "points": len(recs), "completed": len(ok),
                    "failed": sum(r["status"] == "failed" for r in recs),
                    "seeds": [r["seed"] for r in ok], "metrics": stats})
    return out


def is_sweep(path: Path) -> bool:
    return (Path(path) / SWEEP_FILE).exists()


def load_sweep(path: Path) -> dict:
    """``sweep.json``, checked: :class:`DamagedFile` when it is not a sweep's state."""
    state = load_json_object(Path(path) / SWEEP_FILE)
    check_state(state, Path(path) / SWEEP_FILE)
    return state


def check_state(state: dict, where: Path) -> None:
    """The shape readers rely on: ``points`` a list of objects with ``grid`` (object),
    ``status`` (string), ``metrics`` (object), ``seed``, ``name``; ``definition.grid`` a list."""
    def bad(why: str):
        return DamagedFile(f"{where}: sweep.json is damaged ({why})")

    points = state.get("points")
    if not isinstance(points, list):
        raise bad("no list of points")
    for i, p in enumerate(points):
        if not (isinstance(p, dict) and isinstance(p.get("grid"), dict) and isinstance(p.get("status"), str)
                and isinstance(p.get("metrics", {}), dict) and "seed" in p and isinstance(p.get("name"), str)):
            raise bad(f"point {i} is not a point record")
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in p["grid"].items()):
            raise bad(f"point {i} has a grid that is not text")
    definition = state.get("definition")
    if not isinstance(definition, dict) or not isinstance(definition.get("grid", []), list) \
            or not isinstance(definition.get("seeds", []), list):
        raise bad("its definition is not a sweep definition")


def render_summary(path: Path, form: str = "table") -> str:
    """The aggregate of a sweep, recomputed from its points' own MCAP-derived metrics."""
    from rampc_cli.analysis.compare import fmt

    state = load_sweep(path)
    state["status"] = live_status(path, state)
    state["points"] = verified(state["points"])
    groups = aggregate(state["points"])
    if form == "json":
        return json.dumps({"sweep": str(path), "status": state["status"], "groups": groups}, indent=2)
    header = ["grid point", "runs", "failed", "metric", "mean", "std", "min", "max"]
    rows = []
    for g in groups:
        first = True
        for k, s in g["metrics"].items():
            rows.append([g["key"] if first else "", str(g["completed"]) if first else "",
                         str(g["failed"]) if first else "", k, fmt(s["mean"]), fmt(s["std"]),
                         fmt(s["min"]), fmt(s["max"])])
            first = False
        if first:
            rows.append([g["key"], "0", str(g["failed"]), "—", "", "", "", ""])
    failures = [f"  {r['name']} ({', '.join(f'{k}={v}' for k, v in r['grid'].items())}, seed "
                f"{r['seed']}): {r['error']}" for r in state["points"] if r["status"] == "failed"]
    title = f"sweep {path} — {state['status']}, {len(state['points'])} points"
    if form == "markdown":
        lines = [title, "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
    else:
        widths = [max(len(c) for c in col) for col in zip(header, *rows)]
        fmt_row = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa: E731
        lines = [title, fmt_row(header), fmt_row(["-" * w for w in widths])] + [fmt_row(r) for r in rows]
    if failures:
        lines += ["failed points:", *failures]
    return "\n".join(lines)


def plot_sweep(path: Path, out: Path, metric: str = "total_cost") -> Path:
    """One gridded parameter: ``metric`` against it with a mean ± std band and min/max.
    Otherwise: the spread of each true state over the seeds (mean ± std, min–max) per
    grid point, read from the points' MCAP logs."""
    from rampc_cli.analysis.plotting import pyplot

    plt = pyplot()

    state = load_sweep(path)
    state["points"] = verified(state["points"])
    grid = state["definition"].get("grid", [])
    groups = aggregate(state["points"])
    if len(grid) == 1:
        param = grid[0][0]
        try:
            xs = np.array([float(g["grid"][param]) for g in groups])
            labels = None
        except ValueError:
            xs, labels = np.arange(len(groups)), [g["grid"][param] for g in groups]
        stat = [g["metrics"].get(metric) for g in groups]
        keep = [i for i, s in enumerate(stat) if s]
        if not keep:
            raise ValueError(f"no completed point has the metric {metric!r}")
        x = xs[keep]
        mean = np.array([stat[i]["mean"] for i in keep])
        std = np.array([stat[i]["std"] for i in keep])
        lo = np.array([stat[i]["min"] for i in keep])
        hi = np.array([stat[i]["max"] for i in keep])
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.fill_between(x, lo, hi, alpha=0.15, label="min–max over seeds")
        ax.fill_between(x, mean - std, mean + std, alpha=0.3, label="mean ± std")
        ax.plot(x, mean, "o-", label="mean")
        if labels:
            ax.set_xticks(x, [labels[i] for i in keep])
        ax.set_xlabel(param)
        ax.set_ylabel(metric)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        ax.set_title(f"{path.name}: {metric} vs {param} ({len(state['definition']['seeds'])} seeds)")
    else:
        from rampc_cli.record.salvage import read_log

        fig, axes = None, None
        for g in groups:
            recs = [r for r in state["points"] if r["status"] == "completed"
                    and (", ".join(f"{k}={v}" for k, v in r["grid"].items()) or "(base)") == g["key"]]
            trajs, t_ref = [], None
            for r in recs:
                t, x = read_log(Path(r["run_dir"]) / "log.mcap").series("/truth/x", "x")
                if t_ref is None:
                    t_ref = t
                if len(t) == len(t_ref):
                    trajs.append(x)
            if not trajs:
                continue
            X = np.stack(trajs)  # (seeds, k, n)
            if fig is None:
                fig, axes = plt.subplots(X.shape[2], 1, figsize=(8, 2.4 * X.shape[2]), sharex=True,
                                         squeeze=False)
            for i in range(X.shape[2]):
                ax = axes[i, 0]
                m, s = X[:, :, i].mean(0), X[:, :, i].std(0)
                line, = ax.plot(t_ref, m, label=f"{g['key']} (n={len(trajs)})")
                ax.fill_between(t_ref, m - s, m + s, color=line.get_color(), alpha=0.3)
                ax.fill_between(t_ref, X[:, :, i].min(0), X[:, :, i].max(0), color=line.get_color(),
                                alpha=0.1)
                ax.set_ylabel(f"x{i + 1}")
                ax.grid(True, alpha=0.3)
        if fig is None:
            raise ValueError("no completed point to plot")
        axes[0, 0].legend(fontsize="small")
        axes[-1, 0].set_xlabel("t [s]")
        fig.suptitle(f"{path.name}: true state over seeds (mean, ±std, min–max)", fontsize="medium")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return Path(out)
