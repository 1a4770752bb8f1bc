"""CasADi functions compiled to C once per machine and kept in the cache (issue 26 item 4).

:func:`compile_functions` turns CasADi ``Function`` s (an ``nlpsol`` included: its whole
solver loop, oracle and QP calls, as CasADi's code generator writes it) into one shared
library built by the system C compiler (``-O1``), and returns them as ``casadi.external``
functions of that library. The library is kept in ``<cache>/casadi`` under the cache's trust
rules (:mod:`rampc_cli.solvers.cachedir`):

- the folder is private (0700, the user's own; one open to others is refused and the
  library is built in a fresh private temporary folder for this process only);
- its name is the SHA-256 of what it is built from (the functions serialised, the CasADi
  version and folder, the compiler and its flags): a changed problem is a new entry;
- the SHA-256 of the library is recorded beside it when it is built and checked before it
  is loaded; a library that is not a private regular file of the user's, or whose bytes do
  not hash to the recorded value (tampered, planted, damaged), is never loaded: it is
  rebuilt and the event is told on stderr (:func:`~rampc_cli.solvers.cachedir.warn`) and in
  :attr:`Compiled.note`;
- the verified bytes are copied into a fresh private temporary folder and loaded from
  there, so the bytes loaded are the bytes checked.

No compiler (``$CC``, ``cc``, ``gcc``) or ``RAMPC_NO_JIT=1``: :func:`compile_functions`
returns None with the reason in :data:`STATUS`, and the caller keeps its interpreted
functions. A compiled function computes what the interpreted one does, in the same order
(the code generator emits the same operations; tests/solvers/test_compiled.py compares them
on real solves).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from rampc_cli.config.lazy import lazy
from rampc_cli.solvers import cachedir

ca = lazy("casadi")

FORMAT = "rampc-compiled-1"  # bump when what is generated or how it is built changes
FLAGS = ("-O1", "-fPIC", "-shared")  # -O2: 1.6× the compile time for ~8 % faster solves
LIMIT = 64 * 10**6  # bytes: a larger entry is refused unread
_LOADED: dict = {}  # key -> Compiled (one load per process)
STATUS = {"note": None}  # the last outcome, for reports


@dataclass
class Compiled:
    """The loaded library: ``functions`` (``casadi.external``, in the order given),
    ``lib`` (the same library through ctypes, for what a patch exports), ``path`` of the
    cache entry and ``note`` (how it was obtained: loaded, built, refused and rebuilt)."""

    functions: list
    lib: ctypes.CDLL
    path: Path
    note: str


MAX_SOURCE = 600_000  # characters of generated C compiled at most (the crane's SQP: 362 kB, ~10 s)


def compiler() -> str | None:
    """The C compiler to use (``$CC``, else ``cc``, else ``gcc``), or None."""
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def _casadi_dir() -> str:
    return os.path.dirname(ca.__file__)


def entry_key(functions, patch_tag: str, cc: str) -> str:
    """The SHA-256 naming the library of ``functions``: what it is built from and how."""
    h = hashlib.sha256(f"{FORMAT}|{ca.__version__}|{_casadi_dir()}|{cc}|{' '.join(FLAGS)}|"
                       f"{patch_tag}|".encode())
    for f in functions:
        h.update(f.name().encode() + b"|" + f.serialize().encode() + b"|")
    return h.hexdigest()


def _source(functions, name: str, folder: Path, patch) -> Path:
    cg = ca.CodeGenerator(name, {"with_header": False})
    for f in functions:
        cg.add(f)
    cg.generate(str(folder) + os.sep)
    src = folder / f"{name}.c"
    if patch is not None:
        src.write_text(patch(src.read_text()))
    return src


def _build(functions, name: str, patch, cc: str) -> bytes:
    """Generate, patch and compile in a fresh private folder; the library's bytes."""
    with tempfile.TemporaryDirectory(prefix="rampc-cc-") as tmp:
        src = _source(functions, name, Path(tmp), patch)
        so = Path(tmp) / f"{name}.so"
        lib_dir = _casadi_dir()
        cmd = [cc, *FLAGS, "-I", os.path.join(lib_dir, "include"), "-o", str(so), str(src),
               "-L", lib_dir, f"-Wl,-rpath,{lib_dir}", "-lm"]
        text = src.read_text()
        if len(text) > MAX_SOURCE:  # the compiler's time grows faster than the source
            raise ValueError(f"the generated C is {len(text) // 1000} kB (> {MAX_SOURCE // 1000} kB: "
                             "compiling it would take minutes); interpreted")
        if "daqp" in text:
            cmd.append("-ldaqp")
        subprocess.run(cmd, check=True, capture_output=True, timeout=600)
        return so.read_bytes()


def _verified(folder: Path, name: str) -> tuple[bytes | None, str | None]:
    """``(bytes, None)`` of a trusted entry whose hash matches its record; ``(None, why)``
    for an absent (why None) or refused one."""
    so, rec = folder / f"{name}.so", folder / f"{name}.sha256"
    try:
        with cachedir.open_entry(so, LIMIT) as f:
            data = f.read()
        with cachedir.open_entry(rec, 1000) as f:
            recorded = f.read().decode("ascii", "replace").strip()
    except FileNotFoundError:
        return None, None if not so.exists() else "its recorded hash is missing"
    except (cachedir.UntrustedEntry, OSError) as exc:
        return None, str(exc)
    if hashlib.sha256(data).hexdigest() != recorded:
        return None, "its bytes do not match the hash recorded when it was built"
    return data, None


def _load(functions, data: bytes, name: str) -> tuple[list, ctypes.CDLL]:
    """Load exactly ``data``: written into a fresh private folder, opened, then removed."""
    with tempfile.TemporaryDirectory(prefix="rampc-load-") as tmp:
        path = os.path.join(tmp, f"{name}.so")
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o700)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        exts = [ca.external(fn.name(), path) for fn in functions]
        lib = ctypes.CDLL(path)  # the same mapping (one library per file)
    return exts, lib


def compile_functions(functions, *, patch=None, patch_tag: str = "",
                      cache_root: Path | None = None) -> Compiled | None:
    """``functions`` compiled into one library, kept in ``<cache>/casadi`` (built on first
    use, loaded after its hash is checked), or None when no compiler exists, ``RAMPC_NO_JIT``
    is set or the build fails (:data:`STATUS` says why). ``patch(source) -> source`` edits
    the generated C before it is compiled (``patch_tag`` names it in the key)."""
    if os.environ.get("RAMPC_NO_JIT"):
        STATUS["note"] = "RAMPC_NO_JIT is set"
        return None
    cc = compiler()
    if cc is None:
        STATUS["note"] = "no C compiler (cc, gcc or $CC)"
        return None
    key = entry_key(functions, patch_tag, cc)
    name = f"{functions[0].name()}_{key[:24]}"
    root = Path(cache_root) if cache_root is not None else cachedir.default_cache_dir()
    if (key, str(root)) in _LOADED:
        return _LOADED[key, str(root)]
    folder, note = None, ""
    try:
        folder = cachedir.private_dir(root / "casadi", tighten=True)
    except (cachedir.UnsafeDirectory, OSError) as exc:
        note = f"cache refused ({exc}); built for this process only"
        cachedir.warn(f"compiled CasADi functions: {note}")
    data = None
    if folder is not None:
        data, why = _verified(folder, name)
        if data is not None:
            note = "loaded from the cache (hash verified)"
        elif why is not None:
            note = f"cache entry {folder / (name + '.so')} refused ({why}); rebuilt"
            cachedir.warn(f"compiled CasADi functions: {note}")
    try:
        if data is None:
            data = _build(functions, name, patch, cc)
            if folder is not None:
                cachedir.write_entry(folder / f"{name}.so", lambda f: f.write(data))
                digest = hashlib.sha256(data).hexdigest()
                cachedir.write_entry(folder / f"{name}.sha256", lambda f: f.write(f"{digest}\n".encode()))
            note = note or "built (hash recorded)"
        exts, lib = _load(functions, data, name)
    except (OSError, subprocess.SubprocessError, RuntimeError, ValueError) as exc:
        STATUS["note"] = f"compiling failed ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
        return None
    out = Compiled(exts, lib, (folder or Path(tempfile.gettempdir())) / f"{name}.so", note)
    STATUS["note"] = note
    _LOADED[key, str(root)] = out
    return out


# -- a compiled sqpmethod's outcome ---------------------------------------------------------
SQP_PATCH_TAG = "sqpmethod-exit-1"
SQP_EXITS = {1: ("Solve_Succeeded", True), 2: ("Maximum_Iterations_Exceeded", False),
             3: ("Search_Direction_Becomes_Too_Small", False)}


def sqpmethod_exit_patch(source: str) -> str:
    """The generated sqpmethod with its exit recorded: each of the three tests that end its
    loop (converged: primal and dual infeasibility below tolerance; ``max_iter`` reached;
    step below ``min_step_size``) also stores ``(iter_count, test number)`` in the exported
    ``rampc_sqp_exit`` (the interpreted solver's ``stats()``: ``iter_count``,
    ``return_status``, ``success``). ValueError when the source is not of the expected shape
    (another CasADi version): the caller then keeps the interpreted solver."""
    lines = source.split("\n")
    at = [i for i, line in enumerate(lines) if line.strip() == "/* Checking convergence criteria */"]
    if len(at) != 1:
        raise ValueError("generated sqpmethod: no single convergence block")
    i = at[0]
    for k, (word, absent) in enumerate((("du_inf", None), ("iter_count >=", "pr_inf"),
                                        ("dx_norminf", None)), 1):
        s = lines[i + k].strip()
        if not (s.startswith("if (") and s.endswith(") break;") and word in s
                and (absent is None or absent not in s)):
            raise ValueError(f"generated sqpmethod: unexpected exit test {k}: {s!r}")
        lines[i + k] = lines[i + k].replace(
            ") break;", f") {{ rampc_sqp_exit[0] = iter_count; rampc_sqp_exit[1] = {k}; break; }}")
    return "double rampc_sqp_exit[2];\n" + "\n".join(lines)


class SqpExit:
    """The exit of the last call of a compiled sqpmethod (:func:`sqpmethod_exit_patch`)."""

    def __init__(self, lib: ctypes.CDLL):
        self._v = (ctypes.c_double * 2).in_dll(lib, "rampc_sqp_exit")

    def clear(self) -> None:
        self._v[0] = self._v[1] = 0.0

    def stats(self) -> dict:
        """``{success, return_status, iter_count}`` as the interpreted ``stats()`` says them."""
        status, ok = SQP_EXITS.get(int(self._v[1]), ("Evaluation_Failed", False))
        return {"success": ok, "return_status": status, "iter_count": int(self._v[0])}
