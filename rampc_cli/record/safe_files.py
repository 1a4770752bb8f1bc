"""One policy for the files rampc writes or reads by name (locks, ``init``, exports, caches).

- **Created files never follow a link**: a new file is made with ``O_CREAT | O_EXCL |
  O_NOFOLLOW`` (a temporary name beside the target, then ``os.replace``, which replaces a
  name and never writes through it); a name that is a symbolic link is refused
  (:func:`refuse_link`), so nothing is written to where a planted link points.
- **Regular files only**: a file is opened with ``O_NONBLOCK`` (a FIFO with no writer does
  not hang the open) and checked with ``fstat`` before a byte is read: FIFOs, devices
  (``/dev/zero``) and directories are refused.
- **Size limits before reading**: the size from ``fstat`` is checked against the limit,
  and at most ``limit + 1`` bytes are read (a file that grows is still caught).
- **Paths confined to the folder the user chose** (:func:`confined`): ``..`` or an absolute
  path cannot leave it.

Every refusal is :class:`UnsafeFile`, a ``ValueError`` whose message names the file and
says what it is.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)
_NOCTTY = getattr(os, "O_NOCTTY", 0)


class UnsafeFile(ValueError):
    """A file rampc will not read or write as asked; the message names it."""


def kind_of(mode: int) -> str:
    """What a file is, in words: ``a directory``, ``a FIFO``, ``a device`` …"""
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "a regular file" if stat.S_ISREG(mode) else "not a file"


def open_regular(path: Path | str, *, follow: bool = True, what: str = "file") -> int:
    """A read-only descriptor of the regular file ``path`` (never blocks: a FIFO is refused,
    not waited on). ``follow=False``: a symbolic link at ``path`` is refused too."""
    flags = os.O_RDONLY | _NONBLOCK | _NOCTTY | (0 if follow else _NOFOLLOW)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        if not follow and Path(path).is_symlink():
            raise UnsafeFile(f"{path}: {what} is a symbolic link; rampc does not follow it") from None
        raise UnsafeFile(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    return _regular(fd, lambda kind: f"{path}: {what} is not a regular file ({kind})")


def read_regular(path: Path | str, limit: int, *, follow: bool = True, what: str = "file") -> bytes:
    """The bytes of the regular file ``path``, refused (:class:`UnsafeFile`) when it is not a
    regular file or is larger than ``limit`` bytes — checked before reading."""
    fd = open_regular(path, follow=follow, what=what)
    with os.fdopen(fd, "rb") as f:
        if os.fstat(fd).st_size > limit:
            raise UnsafeFile(f"{path}: {what} is larger than {_size(limit)}")
        data = f.read(limit + 1)
    if len(data) > limit:
        raise UnsafeFile(f"{path}: {what} is larger than {_size(limit)}")
    return data


def _size(n: int) -> str:
    return f"{n / 1e6:g} MB" if n >= 1_000_000 else f"{n / 1e3:g} kB" if n >= 1000 else f"{n} bytes"


def refuse_link(path: Path | str, what: str = "file") -> None:
    """:class:`UnsafeFile` when ``path`` is a symbolic link or exists as anything but a
    regular file: rampc writes only to names that are its own."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise UnsafeFile(f"{path}: cannot use {what}: {exc.strerror or exc}") from None
    if stat.S_ISLNK(st.st_mode):
        raise UnsafeFile(f"{path}: {what} is a symbolic link; rampc does not write through it "
                         "(remove it or choose another name)")
    if not stat.S_ISREG(st.st_mode):
        raise UnsafeFile(f"{path}: {what} exists and is {kind_of(st.st_mode)}, not a regular file")


def write_new(path: Path | str, fill: Callable, *, mode: int = 0o644, what: str = "file") -> Path:
    """Write ``path`` through a new temporary file beside it (``O_EXCL | O_NOFOLLOW``) that
    then replaces the name: ``fill(f)`` writes the content to the binary file object ``f``.
    A link, FIFO or directory at ``path`` is refused (:func:`refuse_link`)."""
    path = Path(path)
    refuse_link(path, what)
    replace_atomically(path, fill, mode, lambda: refuse_link(path, what))  # planted meanwhile: refused
    return path


def replace_atomically(path: Path, fill: Callable, mode: int, before_replace: Callable | None = None) -> None:
    """``fill(f)`` into a new temporary file beside ``path`` (``O_EXCL | O_NOFOLLOW``, ``mode``;
    a stale one of this process is removed first — unlinking a link never follows it), then
    ``before_replace()`` and the rename over ``path``; the temporary file never outlives a failure."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW, mode)
    try:
        with os.fdopen(fd, "wb") as f:
            fill(f)
        if before_replace is not None:
            before_replace()
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_text(path: Path | str, text: str, *, mode: int = 0o644, what: str = "file") -> Path:
    """:func:`write_new` of UTF-8 text."""
    data = text.encode("utf-8")
    return write_new(path, lambda f: f.write(data), mode=mode, what=what)


def open_lock(path: Path | str, mode: int = 0o644) -> int:
    """A read-write descriptor of the lock file ``path``, created if need be; never through
    a symbolic link (``O_NOFOLLOW``), never a FIFO or device (``O_NONBLOCK`` + ``fstat``)."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | _NOFOLLOW | _NONBLOCK | _NOCTTY, mode)
    except OSError as exc:
        if Path(path).is_symlink():
            raise UnsafeFile(f"{path}: the lock file is a symbolic link; rampc does not follow "
                             "it (remove it)") from None
        raise UnsafeFile(f"{path}: cannot open the lock file: {exc.strerror or exc}") from None
    return _regular(fd, lambda kind: f"{path}: the lock file is {kind}, not a regular file (remove it)")


def _regular(fd: int, refusal) -> int:
    """``fd`` when it is a regular file; else it is closed and :class:`UnsafeFile` raised
    with ``refusal(kind)`` (what it is instead)."""
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise UnsafeFile(refusal(kind_of(st.st_mode)))
    return fd


def confined(path: Path | str, root: Path | str, what: str = "path") -> Path:
    """``path`` (relative to ``root``) if it stays inside ``root`` once ``..`` and links are
    resolved, else :class:`UnsafeFile`."""
    root_r = Path(root).resolve()
    full = (root_r / path).resolve()
    if full != root_r and root_r not in full.parents:
        raise UnsafeFile(f"{path}: the {what} is outside {root_r}; give a name inside it")
    return full
