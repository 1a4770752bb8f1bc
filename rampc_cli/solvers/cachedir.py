"""Where rampc caches (partitions, QP matrices, the C kernel), and what it trusts there.

``$RAMPC_CACHE_DIR``, else ``$XDG_CACHE_HOME/rampc``, else ``~/.cache/rampc``. A scenario
cannot set it (issue: a scenario must not choose where rampc writes or what it loads).

Every cache folder (``kernels/``, ``qp/``, ``mpqp/``) follows the same trust rules
(:func:`private_dir`, :func:`open_entry`), checked before anything is loaded:

- the folder is a real directory (not a link), owned by the user and open to nobody else
  (mode 700; one of the user's own that only others could *read* is tightened to 700, one
  that others can *write* is refused: entries may have been planted there);
- an entry is a regular file (no link, no FIFO: nothing hangs), owned by the user, writable
  by nobody else, of at most ``limit`` bytes, opened without following links;
- what it holds is then checked by its cache (recorded hash, shapes, finite values); a bad
  entry is rebuilt with a one-line warning (:func:`warn`), never used.
"""

from __future__ import annotations

import os
import stat
import sys
from pathlib import Path

from rampc_cli.record.safe_files import replace_atomically

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)


def default_cache_dir() -> Path:
    if os.environ.get("RAMPC_CACHE_DIR"):
        return Path(os.environ["RAMPC_CACHE_DIR"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or "~/.cache"
    return Path(base).expanduser() / "rampc"


class UnsafeDirectory(OSError):
    """A cache directory that is not private to the user."""


class UntrustedEntry(ValueError):
    """A cache entry that is not a private regular file of the user's (the message says why)."""


def _mine(st) -> bool:
    return not hasattr(os, "getuid") or st.st_uid == os.getuid()


def private_dir(path: Path, tighten: bool = False) -> Path:
    """``path`` as a private directory (created 0700); raises :class:`UnsafeDirectory` if it
    is a symlink, not a directory, not owned by the user, or open to group/others
    (``tighten``: one only readable by others is made 0700 instead; writable is refused)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        path.mkdir(mode=0o700)
    except FileExistsError:
        pass
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        raise UnsafeDirectory(f"{path} is not a plain directory")
    if not _mine(st):
        raise UnsafeDirectory(f"{path} is owned by uid {st.st_uid}, not by this user")
    if st.st_mode & 0o077:
        if tighten and not st.st_mode & 0o022:
            os.chmod(path, 0o700)
        else:
            raise UnsafeDirectory(f"{path} is open to other users (mode {stat.S_IMODE(st.st_mode):o}; "
                                  "want 700)")
    return path


def open_entry(path: Path, limit: int):
    """The cache entry ``path`` opened for reading (a binary file object), after the trust
    checks above; :class:`UntrustedEntry` when it fails one, FileNotFoundError when absent."""
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISREG(st.st_mode):
        raise UntrustedEntry("not a regular file" + (" (a symbolic link)" if stat.S_ISLNK(st.st_mode)
                                                     else " (a FIFO)" if stat.S_ISFIFO(st.st_mode) else ""))
    if not _mine(st):
        raise UntrustedEntry(f"owned by uid {st.st_uid}, not by this user")
    if st.st_mode & 0o022:
        raise UntrustedEntry(f"writable by other users (mode {stat.S_IMODE(st.st_mode):o})")
    if st.st_size > limit:
        raise UntrustedEntry(f"larger than {limit // 10**6} MB")
    fd = os.open(path, os.O_RDONLY | _NOFOLLOW | _NONBLOCK)
    fst = os.fstat(fd)
    if (fst.st_ino, fst.st_dev) != (st.st_ino, st.st_dev) or not stat.S_ISREG(fst.st_mode):
        os.close(fd)
        raise UntrustedEntry("replaced while it was opened")
    return os.fdopen(fd, "rb")


def write_entry(path: Path, fill) -> None:
    """Write a cache entry through a new private temporary file (``O_EXCL | O_NOFOLLOW``,
    mode 600) that then replaces the name (also a bad entry, a FIFO or a link: the name is
    replaced, never written through). ``fill(f)`` writes to the binary file object."""
    replace_atomically(Path(path), fill, 0o600)


def warn(message: str) -> None:
    """A cache problem, one line on stderr (the run goes on with a rebuilt entry)."""
    print(f"warning: {message}", file=sys.stderr)
