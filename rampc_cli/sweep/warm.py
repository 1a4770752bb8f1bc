"""Warm workers: long-lived processes that run sweep points in-process, one at a time.

A worker imports rampc once and keeps, between points, what points of the same structure
share (the solvers' in-process memo, :mod:`rampc_cli.solvers.memo`; the scenario files it
has parsed). Crash isolation stays: every point runs in a worker process, never in the
sweep's own, so a point that raises is recorded ``failed`` by the worker; a point that
kills its worker (a segfault, ``os._exit``, the OOM killer) or runs past the time limit
(the worker is then killed) is recorded ``failed`` by the parent, and the worker is
replaced by a fresh one while the others go on. Workers die with the process that started
them (Linux ``PR_SET_PDEATHSIG``), even when it is SIGKILLed.

:class:`WarmPool` is the local executor (one worker per core); on Dask each Dask worker
process keeps one :class:`WarmWorker` of its own (:func:`run_on_dask_worker`), the same
path with the same limits.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections import deque
from multiprocessing.connection import wait

FAULT_ENV = "RAMPC_SWEEP_TEST_FAULT"  # tests only: {"p0003": "segv" | "hang" | "exit"}


def _died(exitcode) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            return f"the worker process died of {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"the worker process died of signal {-exitcode}"
    return f"the worker process exited (code {exitcode})"


def failed(error: str) -> dict:
    return {"status": "failed", "error": error, "metrics": {}}


def _serve(conn, parent_pid: int) -> None:
    """A worker's life: take a point, run it in this process, send its result; until told
    to stop (``None``) or the sweep is gone."""
    from rampc_cli.record import rundir
    from rampc_cli.sweep import worker

    rundir.SYNC = False  # a point's files are renamed into place whole; see RunDir.write_json
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the run in progress and the sweep
    worker.die_with_parent(parent_pid)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            os._exit(0)
        if msg is None:
            os._exit(0)
        key, args = msg
        _test_fault(args)
        res = worker.run_point(*args)
        res["worker_pid"] = os.getpid()
        try:
            conn.send((key, res))
        except (BrokenPipeError, OSError):
            os._exit(0)


def _test_fault(args) -> None:
    """The tests' way to make a point crash its worker or hang (never set otherwise)."""
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    import json

    what = json.loads(spec).get(os.path.basename(str(args[3])))
    if what == "segv":
        os.kill(os.getpid(), signal.SIGSEGV)
    elif what == "exit":
        os._exit(3)
    elif what == "hang":
        while True:
            time.sleep(1)


class WarmWorker:
    """One worker process and the point it runs (``key``, ``deadline``)."""

    def __init__(self, ctx):
        parent, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child, os.getpid()), daemon=True,
                                name="rampc-sweep-worker")
        self.proc.start()
        child.close()
        self.conn = parent
        self.key = None
        self.deadline = None

    def send(self, key, args, limit: float | None) -> None:
        self.key = key
        self.deadline = None if limit is None else time.monotonic() + limit
        self.conn.send((key, args))

    def receive(self) -> dict:
        """The result of the point it ran, or ``failed`` when the worker died running it."""
        try:
            key, res = self.conn.recv()
        except (EOFError, OSError):
            self.proc.join(5)
            return failed(f"{_died(self.proc.exitcode)} while running this point")
        self.key = self.deadline = None
        return res

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5)
        self.conn.close()

    def stop(self) -> None:
        try:
            self.conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self.proc.join(5)
        if self.proc.is_alive():
            self.kill()
        self.conn.close()

    def run_one(self, key, args, limit: float | None) -> tuple[dict, bool]:
        """Run one point and wait for it: ``(result, alive)``; a hung worker is killed."""
        self.send(key, args, limit)
        ready = wait([self.conn, self.proc.sentinel], timeout=limit)
        if not ready:
            self.kill()
            return failed(f"the point ran past its time limit of {limit:g} s; its worker was "
                          "killed"), False
        res = self.receive()
        return res, self.key is None and self.proc.is_alive()


def context():
    """fork when this process is single-threaded (safe; the workers start warm with
    everything imported), spawn otherwise (each worker then imports rampc itself, once)."""
    import multiprocessing
    import threading

    if "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


def prewarm() -> None:
    """Load here, once, what every point's first run would load in each worker: the modules
    of recording and metrics, the manifest's package versions and git commit (two ``git``
    processes). Forked workers inherit them (with spawn each worker loads them itself)."""
    import rampc_cli.analysis.metrics  # noqa: F401
    import rampc_cli.guarantees.mismatch  # noqa: F401
    import rampc_cli.record.fields  # noqa: F401
    import rampc_cli.record.mcap_read  # noqa: F401
    import rampc_cli.record.mcap_sink  # noqa: F401
    import rampc_cli.record.memory_sink  # noqa: F401
    import rampc_cli.runner  # noqa: F401
    from rampc_cli.record.rundir import git_commit, versions

    versions()
    git_commit()


class WarmPool:
    """``workers`` warm workers; :meth:`run` yields ``(key, result)`` as points finish."""

    def __init__(self, workers: int, limit: float | None = None):
        self.ctx = context()
        if self.ctx.get_start_method() == "fork":
            prewarm()
        self.limit = limit
        self.workers = [WarmWorker(self.ctx) for _ in range(workers)]
        self.replaced = 0
        self.stopping = False

    def run(self, tasks):
        """``tasks``: ``(key, args)`` pairs (``args`` for :func:`~rampc_cli.sweep.worker.run_point`).
        A worker that finishes takes its next point before its result is handed on, so it
        never waits on what the sweep does with results (its table, ``sweep.json``)."""
        queue = deque(tasks)
        idle = list(self.workers)
        busy: list[WarmWorker] = []
        while queue or busy:
            self._dispatch(queue, idle, busy)
            if not busy:
                break
            deadlines = [w.deadline for w in busy if w.deadline is not None]
            timeout = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
            ready = set(wait([c for w in busy for c in (w.conn, w.proc.sentinel)], timeout=timeout))
            now = time.monotonic()
            done = []
            for w in list(busy):
                key = w.key
                if w.conn in ready or w.proc.sentinel in ready:
                    res = w.receive()
                    busy.remove(w)
                    idle.append(w if w.key is None and w.proc.is_alive() else self._replace(w))
                    done.append((key, res))
                elif w.deadline is not None and now >= w.deadline:
                    busy.remove(w)
                    idle.append(self._replace(w))
                    done.append((key, failed(f"the point ran past its time limit of {self.limit:g} s; "
                                             "its worker was killed")))
            self._dispatch(queue, idle, busy)
            yield from done

    def _dispatch(self, queue: deque, idle: list, busy: list) -> None:
        """Idle workers take the next points (none once :meth:`interrupt` was called)."""
        while queue and idle and not self.stopping:
            w = idle.pop()
            key, args = queue.popleft()
            try:
                w.send(key, args, self.limit)
            except (BrokenPipeError, OSError):  # died while idle: replace, retry the point
                queue.appendleft((key, args))
                idle.append(self._replace(w))
                continue
            busy.append(w)

    def _replace(self, w: WarmWorker) -> WarmWorker:
        w.kill()
        fresh = WarmWorker(self.ctx)
        self.workers[self.workers.index(w)] = fresh
        self.replaced += 1
        return fresh

    def interrupt(self) -> None:
        """No new points; the points running end as ``interrupted`` (SIGTERM: the runner
        stops after the current step) and are still collected by :meth:`run`."""
        self.stopping = True
        for w in self.workers:
            if w.key is not None and w.proc.is_alive():
                os.kill(w.proc.pid, signal.SIGTERM)

    def close(self, grace: float = 30.0) -> None:
        """Stop the idle workers; give the busy ones (told to stop by :meth:`interrupt`)
        ``grace`` seconds to finish their record, then kill them."""
        end = time.monotonic() + grace
        for w in self.workers:
            if w.key is not None and self.stopping \
                    and wait([w.conn, w.proc.sentinel], timeout=max(0.0, end - time.monotonic())):
                w.receive()  # its run ended (interrupted) and its record is finished
            if w.key is None:
                w.stop()
            else:
                w.kill()


# --- Dask: one warm worker per Dask worker process ---------------------------------------

_DASK = threading.local()  # per Dask worker thread: its warm worker (PDEATHSIG follows the thread)


def run_on_dask_worker(key, args, limit: float | None) -> dict:
    """A Dask task: run the point in this Dask worker thread's warm worker process (started
    at its first point, replaced when a point kills it or hangs)."""
    import multiprocessing

    w = getattr(_DASK, "worker", None)
    if w is None or not w.proc.is_alive():
        # the Dask worker has threads: the warm worker is spawned (it imports rampc once).
        # A nanny's worker is a daemonic process, which multiprocessing forbids children
        # (it would not wait for them at exit); ours die with it (PR_SET_PDEATHSIG).
        me = multiprocessing.current_process()
        daemonic = me._config.get("daemon")
        me._config["daemon"] = False
        try:
            w = _DASK.worker = WarmWorker(multiprocessing.get_context("spawn"))
        finally:
            me._config["daemon"] = daemonic
    try:
        res, alive = w.run_one(key, args, limit)
    except (BrokenPipeError, OSError):
        w.kill()
        _DASK.worker = None
        return failed(_died(w.proc.exitcode) + " before it took this point")
    if not alive:
        w.kill()
        _DASK.worker = None
    return res
