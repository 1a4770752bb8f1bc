"""Disk cache of explicit partitions, with an integrity check.

Location: :func:`rampc_cli.solvers.cachedir.default_cache_dir` — chosen by the user's
environment, never by a scenario.
An entry is ``mpqp/<key>.npz`` (the key: SHA-256 of the problem data and the build
settings, :meth:`~rampc_cli.solvers.explicit.mpqp.ParametricQP.key`) holding the regions, the laws,
the build facts and ``sha256``: a hash over every array and the facts, recomputed on load.
An entry whose hash does not match (damaged or edited), whose arrays are not finite, or whose
offsets do not index its rows is not used: the caller rebuilds it and says why
(:class:`CacheRejected`). The hash detects damage and naive edits; it is not a signature:
what keeps a forged entry (hash recomputed) out is the folder's trust rules, checked before
the entry is opened (:mod:`rampc_cli.solvers.cachedir`: a private folder and a private
regular file of the user's, no link, no FIFO, a size limit). :func:`load` with ``expect``
also refuses an entry of another problem's dimensions.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from rampc_cli.solvers import cachedir
from rampc_cli.solvers.cachedir import default_cache_dir  # noqa: F401 - re-exported
from rampc_cli.solvers.explicit.mpqp import Partition

MAX_ENTRY_BYTES = 500_000_000
FIELDS = ("d", "nu", "n_out", "theta_lo", "theta_hi", "A", "b", "offsets", "K", "k", "active")


class CacheRejected(ValueError):
    """A cache entry that failed its integrity or sanity check (the message says which)."""


def digest(arrays: dict, info: str) -> str:
    h = hashlib.sha256()
    for name in FIELDS:
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    h.update(info.encode())
    return h.hexdigest()


def _arrays(part: Partition) -> dict:
    act = np.full((part.n_regions, max([len(a) for a in part.active] + [1])), -1, np.int32)
    for i, a in enumerate(part.active):
        act[i, :len(a)] = a
    return {"d": np.int64(part.d), "nu": np.int64(part.nu), "n_out": np.int64(part.n_out),
            "theta_lo": part.theta_lo, "theta_hi": part.theta_hi, "A": part.A, "b": part.b,
            "offsets": part.offsets, "K": part.K, "k": part.k, "active": act}


def save(part: Partition, path: Path) -> None:
    path = Path(path)
    cachedir.private_dir(path.parent, tighten=True)  # raises UnsafeDirectory (an OSError)
    arrays = _arrays(part)
    info = json.dumps(part.info, sort_keys=True, default=str)
    cachedir.write_entry(path, lambda fh: np.savez_compressed(fh, **arrays, info=info,
                                                              sha256=digest(arrays, info)))


def load(path: Path, kernel: str = "auto", expect=None) -> Partition:
    """The partition stored at ``path``; raises :class:`CacheRejected` (or OSError).
    ``expect``: the :class:`~rampc_cli.solvers.explicit.mpqp.ParametricQP` it must solve
    (its ``d``, ``nu``, ``n_out`` and parameter box)."""
    try:
        fh = cachedir.open_entry(Path(path), MAX_ENTRY_BYTES)
    except cachedir.UntrustedEntry as exc:
        raise CacheRejected(str(exc)) from None
    try:
        with fh, np.load(fh, allow_pickle=False) as z:
            arrays = {name: z[name] for name in FIELDS}
            info, stored = str(z["info"]), str(z["sha256"])
    except (KeyError, ValueError, EOFError) as exc:
        raise CacheRejected(f"unreadable ({type(exc).__name__}: {exc})") from None
    except Exception as exc:  # noqa: BLE001 - zip/zlib damage surfaces as many types
        if isinstance(exc, OSError):
            raise
        raise CacheRejected(f"unreadable ({type(exc).__name__}: {exc})") from None
    if digest(arrays, info) != stored:
        raise CacheRejected("integrity hash mismatch (the entry was damaged or edited)")
    d, nu = int(arrays["d"]), int(arrays["nu"])
    off, A, b = arrays["offsets"], arrays["A"], arrays["b"]
    R = len(off) - 1
    ok = (R >= 0 and off.size and off[0] == 0 and np.all(np.diff(off) >= 0)
          and off[-1] == len(b) and A.shape == (len(b), d) and arrays["K"].shape == (R, nu, d)
          and arrays["k"].shape == (R, nu) and len(arrays["active"]) == R)
    if not ok:
        raise CacheRejected("inconsistent shapes or offsets")
    for name in ("A", "b", "K", "k", "theta_lo", "theta_hi"):
        if not np.all(np.isfinite(arrays[name])):
            raise CacheRejected(f"non-finite values in {name}")
    if expect is not None and not (
            d == expect.d and nu == expect.nu and int(arrays["n_out"]) == expect.n_out
            and arrays["theta_lo"].shape == expect.theta_lo.shape
            and np.allclose(arrays["theta_lo"], expect.theta_lo) and np.allclose(arrays["theta_hi"], expect.theta_hi)):
        raise CacheRejected(f"an entry of another problem (d={d}, nu={nu}; want d={expect.d}, nu={expect.nu})")
    act = [tuple(int(v) for v in row if v >= 0) for row in arrays["active"]]
    return Partition(d, nu, int(arrays["n_out"]), arrays["theta_lo"], arrays["theta_hi"], A, b,
                     off, arrays["K"], arrays["k"], act, json.loads(info), kernel=kernel)
