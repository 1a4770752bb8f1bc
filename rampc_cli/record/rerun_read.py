"""Read signals back from an .rrd file written by ``RerunSink`` (tests, reports).

Uses ``rerun.chunk.RrdReader``'s chunk stream, which also reads files without a footer
(e.g. from a killed run): rerun then warns and recovers everything up to the last flush.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from rerun.chunk import RrdReader

_SCALARS = "Scalars:scalars"
_TEXT = "TextLog:text"


def _entity(entity: str) -> str:
    return entity if entity.startswith("/") else "/" + entity  # rerun stores a leading "/"


def _batches(path: str | Path, entity: str, component: str):
    """Record batches of the temporal chunks of ``entity`` that carry ``component``."""
    stream = RrdReader(Path(path)).stream()  # the first recording store, not the blueprint
    chunks = stream.filter(content=_entity(entity), is_static=False, components=component)
    for chunk in chunks.to_chunks():
        rb = chunk.to_record_batch()
        if component in rb.schema.names:
            yield rb.filter(rb.column(component).is_valid())


def read_scalar_series(
    path: str | Path, entity: str, timeline: str = "sim_time"
) -> tuple[np.ndarray, np.ndarray]:
    """Times and values of a Scalars entity, sorted by time.

    Returns ``(t, values)`` with ``values`` of shape (rows, k). ``t`` is in seconds
    (float) for a duration timeline such as ``sim_time``, else the raw integers (``step``).
    """
    ts, vs = [], []
    for rb in _batches(path, entity, _SCALARS):
        if timeline not in rb.schema.names:
            continue
        col = rb.column(timeline)
        if pa.types.is_duration(col.type):
            ts.append(col.cast(pa.int64()).to_numpy() / 1e9)
        else:
            ts.append(col.cast(pa.int64()).to_numpy())
        lists = rb.column(_SCALARS)
        k = pc.max(pc.list_value_length(lists)).as_py() or 0
        vs.append(lists.flatten().to_numpy().reshape(-1, k))  # rows have one width per entity
    if not ts:
        return np.empty(0), np.empty((0, 0))
    t, values = np.concatenate(ts), np.concatenate(vs)
    order = np.argsort(t, kind="stable")  # chunks are not guaranteed to be in time order
    return t[order], values[order]


def read_text_log(path: str | Path, entity: str) -> list[str]:
    """Texts of the TextLog rows of ``entity``, in logging order."""
    texts: list[str] = []
    for rb in _batches(path, entity, _TEXT):
        for row in rb.column(_TEXT).to_pylist():
            texts.extend(row)
    return texts
