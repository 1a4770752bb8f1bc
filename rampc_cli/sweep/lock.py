"""One live process per sweep folder: ``sweep.lock`` (an ``flock`` plus the owner's pid)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from rampc_cli.config.errors import Problem, ScenarioError
from rampc_cli.record.rundir import utc_now

LOCK_FILE = "sweep.lock"


class SweepLock:
    """One live process per sweep folder: ``sweep.lock`` holds an ``flock`` for as long as the
    sweep runs (the kernel drops it when the process dies, so a stale lock is never a
    problem) and the owner's pid, host and start time for the message."""

    def __init__(self, sweep_dir: Path):
        self.path = Path(sweep_dir) / LOCK_FILE
        self.fd: int | None = None

    def acquire(self) -> None:
        import fcntl

        from rampc_cli.record.safe_files import UnsafeFile, open_lock

        try:  # never through a symbolic link, never a FIFO (rampc_cli.record.safe_files)
            fd = open_lock(self.path)
        except UnsafeFile as exc:
            raise ScenarioError([Problem(str(self.path.parent), 0, 0, "", str(exc))]) from None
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

    from rampc_cli.record.safe_files import UnsafeFile, open_regular

    path = Path(sweep_dir) / LOCK_FILE
    try:
        fd = open_regular(path, follow=False, what="the lock file")
    except UnsafeFile:  # missing, a link, a FIFO…: no live sweep holds it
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
