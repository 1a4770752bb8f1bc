"""Where points run: warm local workers (:class:`~rampc_cli.sweep.warm.WarmPool`, one per
core) or a Dask cluster, whose every worker keeps a warm worker of its own
(:func:`~rampc_cli.sweep.warm.run_on_dask_worker`); the same function (:func:`run_point`)
on the same inputs either way, with the same crash isolation and time limit."""

from __future__ import annotations

import os
from pathlib import Path

DASK_TIMEOUT_S = 10
LOG_MODES = ("full", "summary")
_PARENT: int | None = None  # the sweep process (or Dask worker), in a warm worker


def run_point(scenario_path: str, sets: list[str], duration, run_dir: str, log: str = "full") -> dict:
    """Run one point in this process (a warm worker): the same function for every executor.
    ``log="summary"`` keeps the manifest and the metrics, not the MCAP."""
    from rampc_cli.runner import execute
    from rampc_cli.scenario import load_scenario

    _exit_if_orphaned()
    try:
        scn = load_scenario(scenario_path, sets, None, duration)
        out = execute(scn, Path(run_dir).parent, rerun="off", run_dir=Path(run_dir),
                      logger="inline", source=scenario_path, log=log,
                      argv=["rampc", "run", scenario_path, *[f"--set {s}" for s in sets]],
                      warn=lambda msg: None)
        _exit_if_orphaned()
        return {"status": out.status, "error": out.error, "metrics": out.metrics,
                "wall_time_s": round(out.wall_time, 4)}
    except Exception as exc:  # noqa: BLE001 - a broken point is recorded, the sweep goes on
        return {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "metrics": {}}


def _die_with_parent(parent: int | None = None) -> None:
    """Linux: SIGTERM this worker when the process that started it dies (even by SIGKILL).
    An idle worker dies at once; a worker in a run ends it as ``interrupted`` (the runner's
    stop flag) and then exits in :func:`_exit_if_orphaned` instead of taking a point."""
    import ctypes
    import signal

    global _PARENT
    _PARENT = parent or os.getppid()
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
    """``run(tasks)`` yields ``(key, result)`` as points finish (``tasks``: ``(key, args)``
    with ``args`` for :func:`run_point`); ``interrupt()``; ``close()``. ``limit``: seconds a
    point may run before its worker is killed and the point recorded failed (None: none)."""

    def __init__(self, kind: str, workers: int | None, address: str | None,
                 limit: float | None = None):
        self.kind = kind
        self.limit = limit
        self.workers = workers or os.cpu_count() or 1
        self.cluster = self.client = self.pool = None
        self.futures: list = []
        if kind == "local":
            from rampc_cli.sweep.warm import WarmPool

            self.pool = WarmPool(self.workers, limit)
        elif kind == "dask":
            try:
                from dask.distributed import Client, LocalCluster
            except ImportError:
                raise RuntimeError("the dask executor needs dask.distributed: "
                                   "pip install 'rampc[dask]'") from None
            if address:
                try:
                    self.client = Client(address, timeout=f"{DASK_TIMEOUT_S}s")
                except (OSError, TimeoutError, ValueError, TypeError) as exc:
                    raise RuntimeError(f"cannot reach the Dask scheduler at {address} within "
                                       f"{DASK_TIMEOUT_S} s ({type(exc).__name__}: {exc}); start one "
                                       "(`dask scheduler`) or drop --address for a local cluster") from None
            else:
                self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                            processes=True, host="127.0.0.1",
                                            dashboard_address="127.0.0.1:0")
                self.client = Client(self.cluster)
        else:
            raise ValueError(f"unknown executor {kind!r}")

    def run(self, tasks):
        if self.pool is not None:
            yield from self.pool.run(tasks)
            return
        from dask.distributed import as_completed

        from rampc_cli.sweep.warm import run_on_dask_worker

        keys = {}
        for key, args in tasks:
            # retries=0: a point that kills a Dask worker is not tried on the next one
            f = self.client.submit(run_on_dask_worker, key, args, self.limit, pure=False, retries=0)
            keys[f.key] = key
            self.futures.append(f)
        for f in as_completed(self.futures):
            if f.cancelled():
                continue
            try:
                res = f.result()
            except Exception as exc:  # noqa: BLE001 - the Dask worker itself died: record it
                res = {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "metrics": {}}
            yield keys[f.key], res

    def interrupt(self) -> None:
        if self.pool is not None:
            self.pool.interrupt()
        else:
            for f in self.futures:
                f.cancel()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
        else:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()
