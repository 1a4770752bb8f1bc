"""What a warm worker process does with a point: :func:`run_point` runs it in this process
(the same function for every executor); the worker dies with the process that started it
(:func:`die_with_parent`)."""

from __future__ import annotations

import os
from pathlib import Path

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


def die_with_parent(parent: int | None = None) -> None:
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
