"""Where points run: warm local workers (:class:`~rampc_cli.sweep.warm.WarmPool`, one per
core) or a Dask cluster, whose every worker keeps a warm worker of its own
(:func:`~rampc_cli.sweep.warm.run_on_dask_worker`); the same function (:func:`run_point`)
on the same inputs either way, with the same crash isolation and time limit."""

from __future__ import annotations

import os

from rampc_cli.sweep.worker import run_point

__all__ = ["DASK_TIMEOUT_S", "LOG_MODES", "Executor", "run_point"]
DASK_TIMEOUT_S = 10
LOG_MODES = ("full", "summary")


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

        keys, mine = {}, []  # this call's futures (run may be called again: rampc falsify)
        for key, args in tasks:
            # retries=0: a point that kills a Dask worker is not tried on the next one
            f = self.client.submit(run_on_dask_worker, key, args, self.limit, pure=False, retries=0)
            keys[f.key] = key
            mine.append(f)
        self.futures += mine
        for f in as_completed(mine):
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
