"""Where points run: ``run_point`` in a local process pool (workers die with the sweep) or on
a Dask cluster; the same function on the same inputs either way."""

from __future__ import annotations

import os
from pathlib import Path

DASK_TIMEOUT_S = 10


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


