"""An in-process memo of the CasADi solvers that are costly to construct (``nlpsol``: the
derivatives, sparsity patterns and plugin set-up: 0.1–2 s a build), keyed by the problem
itself, so the points of a sweep that share a structure build it once per worker process.

The key is the SHA-256 of the serialised problem (``x``, ``p`` → ``f``, ``g`` as one
CasADi ``Function``, deterministic for the same graph), the solver's name, plugin and
options: two problems share an entry only when they are the same problem. A solver
``Function`` keeps nothing from one call to the next (every input, warm start included,
is an argument), so a memoised solver returns what a fresh one would: the same bits
(tests/sweep/test_warm.py checks it against single runs). ``RAMPC_NO_SOLVER_MEMO=1`` turns
it off."""

from __future__ import annotations

import hashlib
import os
from collections import OrderedDict

from rampc_cli.config.lazy import lazy

ca = lazy("casadi")

MAX_ENTRIES = 32
_MEMO: OrderedDict = OrderedDict()  # key -> casadi.Function
stats = {"hits": 0, "builds": 0}


def _key(name: str, plugin: str, nlp: dict, opts: dict) -> str | None:
    try:
        text = repr(sorted(opts.items()))
    except TypeError:
        return None
    if "object at 0x" in text:  # a callback or other object: no stable key, no memo
        return None
    f = ca.Function("memo_key", [nlp["x"], nlp.get("p", ca.MX(0, 1))],
                    [nlp.get("f", 0), nlp.get("g", ca.MX(0, 1))])
    h = hashlib.sha256(f"{name}|{plugin}|{text}|".encode())
    h.update(f.serialize().encode())
    return h.hexdigest()


def nlpsol(name: str, plugin: str, nlp: dict, opts: dict | None = None):
    """``casadi.nlpsol(name, plugin, nlp, opts)``, built once per process per problem."""
    opts = dict(opts or {})
    key = None if os.environ.get("RAMPC_NO_SOLVER_MEMO") else _key(name, plugin, nlp, opts)
    if key is not None and key in _MEMO:
        _MEMO.move_to_end(key)
        stats["hits"] += 1
        return _MEMO[key]
    solver = ca.nlpsol(name, plugin, nlp, opts)
    stats["builds"] += 1
    if key is not None:
        _MEMO[key] = solver
        while len(_MEMO) > MAX_ENTRIES:
            _MEMO.popitem(last=False)
    return solver
