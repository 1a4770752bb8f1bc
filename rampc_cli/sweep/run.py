"""``rampc sweep``: Monte Carlo over seeds × a parameter grid, locally or on Dask.

A sweep is the product of the grid (``--grid PATH=V1,V2,…``, repeatable) and the seeds
(``--seeds 0..63`` or ``0,3,7``). Every point is an ordinary run directory
``runs/<sweep name>/p0007/`` whose scenario is the base scenario with the point's
overrides; the point's seed is the listed seed, so ``rampc run SCENARIO --seed S --set …``
reproduces any point exactly. ``sweep.json`` records the definition, the executor and the
status of every point (rewritten atomically as points finish, at most once a second, and at
the end); ``points/part-*.parquet`` the finished points' rows as they come
(:mod:`~rampc_cli.sweep.table`, what ``api.open_sweep`` reads); ``summary.json`` the
aggregate (mean, std, min, max of every metric over the seeds, per grid point).
``--log summary`` keeps each point's manifest and metrics but no MCAP (for very large
studies; the metrics are the same numbers, :mod:`rampc_cli.record.memory_sink`).

Every point is validated before anything is submitted. A failing point is recorded with
its error and the others go on. ``--resume`` skips the points whose run directory says
``completed`` (the run's own manifest is the truth, so a point that finished after the
sweep was killed still counts).

One live process per sweep folder: ``sweep.lock`` (an ``flock`` plus the owner's pid) is
held while a sweep runs, so a second ``rampc sweep``/``--resume`` on the folder is refused
while the owner lives and a lock left by a killed process is simply free. A ``running``
sweep whose lock is free is shown as ``interrupted``. Aggregates count only points whose
own manifest says ``completed`` and whose metrics are complete.

Executors run the same function (:func:`~rampc_cli.sweep.executors.run_point`) on the same
inputs, in warm workers (:mod:`~rampc_cli.sweep.warm`): ``local`` keeps one per core;
``dask`` submits to a ``dask.distributed`` scheduler (``--address``) or to a LocalCluster on
loopback, each Dask worker keeping one. A point that crashes its worker or runs past
``--point-timeout`` is recorded failed and its worker replaced; workers die with the sweep
(Linux ``PR_SET_PDEATHSIG``), even when it is SIGKILLed.
"""


from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from rampc_cli.config.errors import Problem, ScenarioError
from rampc_cli.record.rundir import RunDir, utc_now
from rampc_cli.record.salvage import DamagedFile, load_json_object
from rampc_cli.sweep.executors import LOG_MODES, Executor
from rampc_cli.sweep.lock import SweepLock
from rampc_cli.sweep.points import check_name, make_points, validate_points
from rampc_cli.sweep.summary import SUMMARY_FILE, SWEEP_FILE, aggregate, point_done, verified
from rampc_cli.sweep.table import PointTable

STATE_INTERVAL_S = 1.0


@dataclass
class SweepResult:
    path: Path
    status: str  # completed | completed_with_failures | interrupted
    points: list[dict]
    wall_time: float


def write_json(path: Path, data: dict) -> None:
    RunDir(path.parent).write_json(path, data)


def run_sweep(scenario_path: str, *, sets=(), duration=None, grid=(), seeds=None, executor="local",
              workers=None, address=None, name=None, out="runs", resume=False, log="full",
              point_timeout: float | None = None, progress: Callable | None = None,
              should_stop: Callable[[], bool] = lambda: False) -> SweepResult:
    from rampc_cli.scenario import load_scenario

    if name is not None:
        check_name(name)
    if log not in LOG_MODES:
        raise ValueError(f"log must be one of {', '.join(LOG_MODES)}, not {log!r}")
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
                           executor, workers, address, resume, log, point_timeout, progress,
                           should_stop)
    finally:
        lock.release()


class StateWriter:
    """``sweep.json`` rewritten as points finish, at most every :data:`STATE_INTERVAL_S` (or
    ten times as long as the last write took: the file grows with the points), and always
    at the end; the points' own files stay the truth in between."""

    def __init__(self, path: Path, state: dict):
        self.path, self.state = path, state
        self.last, self.cost = float("-inf"), 0.0

    def write(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self.last < max(STATE_INTERVAL_S, 10 * self.cost):
            return
        write_json(self.path, self.state)
        self.last = time.monotonic()
        self.cost = self.last - now


def _run_locked(sweep_dir, sweep_file, definition, points, scenario_path, sets, duration, executor,
                workers, address, resume, log, point_timeout, progress, should_stop) -> SweepResult:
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
             "address": address, "log": log, "point_timeout_s": point_timeout,
             "status": "running", "created": utc_now(), "ended": None, "points": records}
    todo = []
    for p, rec in zip(points, records):
        done = point_done(sweep_dir / p.name) if resume else None
        if done:
            rec.update(done, resumed=True)
        else:
            todo.append(p)
    writer = StateWriter(sweep_file, state)
    writer.write(force=True)
    table = PointTable(sweep_dir)
    t0 = time.perf_counter()
    counts = {"done": len(points) - len(todo), "failed": 0, "total": len(points)}
    if progress:
        progress(counts)
    status = "completed"
    if todo:
        ex = Executor(executor, workers, address, point_timeout)
        tasks = ((p.index, (str(scenario_path), [*sets, *p.overrides()], duration,
                            str(sweep_dir / p.name), log)) for p in todo)
        for p in todo:
            records[p.index]["status"] = "submitted"
        try:
            for index, res in ex.run(tasks):
                records[index].update(res)
                table.add(records[index])
                counts["done"] += 1
                counts["failed"] += res["status"] != "completed"
                writer.write()
                if progress:
                    progress(counts)
                if should_stop() and status != "interrupted":
                    status = "interrupted"
                    ex.interrupt()
        except KeyboardInterrupt:
            status = "interrupted"
            ex.interrupt()
        finally:
            ex.close()
            table.close()
    for rec in records:
        if rec["status"] in ("submitted", "pending"):
            rec["status"] = "not run" if status == "interrupted" else rec["status"]
    if status == "completed" and any(r["status"] != "completed" for r in records):
        status = "completed_with_failures"
    state.update(status=status, ended=utc_now(), wall_time_s=round(time.perf_counter() - t0, 3))
    writer.write(force=True)
    write_json(sweep_dir / SUMMARY_FILE, {"groups": aggregate(verified(records))})
    return SweepResult(sweep_dir, status, records, time.perf_counter() - t0)
