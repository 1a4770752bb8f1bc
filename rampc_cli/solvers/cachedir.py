"""Where rampc caches (partitions, the C kernel): chosen by the user's environment only.

``$RAMPC_CACHE_DIR``, else ``$XDG_CACHE_HOME/rampc``, else ``~/.cache/rampc``. A scenario
cannot set it (issue: a scenario must not choose where rampc writes or what it loads).
"""

from __future__ import annotations

import os
from pathlib import Path


def default_cache_dir() -> Path:
    if os.environ.get("RAMPC_CACHE_DIR"):
        return Path(os.environ["RAMPC_CACHE_DIR"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or "~/.cache"
    return Path(base).expanduser() / "rampc"
