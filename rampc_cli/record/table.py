"""One topic of a run as a flat table: named columns of equal length, with units.

The rule (the same for ``rampc export-data``, :meth:`rampc_cli.api.Run.frame` and any
reader): one row per message; a scalar field is one column; a vector field ``y`` of
length n is n columns ``y[0] … y[n-1]``; a matrix field ``x`` (k × n) becomes ``x[0][0] …``.
Topics whose ``t`` is a time grid (``/truth/segment``, ``/controller/prediction``) are
exploded: one row per grid point, with ``t0`` (the message time) and ``step`` repeated,
``t`` the grid time and every field sampled at the grid point (a field one shorter than
the grid, such as the held inputs of a prediction, is ``NaN`` on the last node).

Each column carries the signal name and unit from the ``signals`` metadata of the MCAP
(``names`` per vector element, ``unit`` a comma-separated list or one unit for all), so a
column ``y[1]`` of ``/plant/y`` is ``x2 [rad/s]`` (measured).
Values are the logged JSON numbers, unchanged (exact: no resampling, no rounding).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rampc_cli.record.mcap_read import RunLog


@dataclass
class Column:
    name: str  # e.g. "y[0]"
    values: np.ndarray  # float, int, bool or object (strings)
    signal: str = ""  # the plant's name for it, e.g. "x1"
    unit: str = ""
    description: str = ""


@dataclass
class Table:
    topic: str
    columns: list[Column] = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.columns]

    def __getitem__(self, name: str) -> np.ndarray:
        for c in self.columns:
            if c.name == name:
                return c.values
        raise KeyError(f"{self.topic}: no column {name!r}; columns: {', '.join(self.names)}")

    def __len__(self) -> int:
        return len(self.columns[0].values) if self.columns else 0

    def __repr__(self) -> str:
        return f"Table({self.topic!r}: {len(self)} rows × {len(self.columns)} columns {self.names})"


def _units(info: dict, k: int) -> list[str]:
    units = [u.strip() for u in (info.get("unit") or "").split(",")]
    if len(units) == 1:
        return units * k
    return (units + [""] * k)[:k]


# fields without metadata of their own that are the plant's states and inputs
_SAME_AS = {("/controller/prediction", "x"): ("/truth/x", "x"),
            ("/controller/prediction", "u"): ("/plant/u", "u"),
            ("/truth/segment", "x"): ("/truth/x", "x")}


def _element_info(signals: dict, topic: str, key: str, k: int) -> tuple[list[str], list[str], str]:
    info = signals.get(topic, {}).get(key)
    if info is None and (topic, key) in _SAME_AS:
        src = _SAME_AS[(topic, key)]
        info = {**signals.get(src[0], {}).get(src[1], {}), "description": ""}
    info = info or {}
    names = list(info.get("names") or [])
    names = names if len(names) == k else [""] * k
    return names, _units(info, k), info.get("description", "")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _column_values(values: list) -> np.ndarray:
    if all(isinstance(v, bool) for v in values):
        return np.asarray(values, bool)
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return np.asarray(values, np.int64)
    if all(_is_number(v) or v is None for v in values):
        return np.asarray([np.nan if v is None else v for v in values], float)
    return np.asarray(values, object)


def _flatten(key: str, rows: list, signals: dict, topic: str) -> list[Column]:
    """Columns of one field over all rows (each row a scalar, a vector or a matrix)."""
    first = next((r for r in rows if r is not None), None)
    if not isinstance(first, list):
        info = signals.get(topic, {}).get(key, {})
        names = info.get("names") or []
        return [Column(key, _column_values(rows), names[0] if len(names) == 1 else "",
                       _units(info, 1)[0], info.get("description", ""))]
    try:
        arr = np.asarray([np.full(np.shape(first), np.nan) if r is None else r for r in rows], float)
    except (ValueError, TypeError):  # ragged or not numbers: one column of JSON text per row
        import json

        return [Column(key, np.asarray([json.dumps(r) for r in rows], object),
                       description="JSON (ragged or non-numeric)")]
    if arr.ndim == 2:  # a vector per row
        names, units, desc = _element_info(signals, topic, key, arr.shape[1])
        return [Column(f"{key}[{i}]", arr[:, i], names[i], units[i], desc) for i in range(arr.shape[1])]
    flat = arr.reshape(len(rows), -1)
    idx = list(np.ndindex(*arr.shape[1:]))
    names, units, desc = _element_info(signals, topic, key, arr.shape[-1])
    return [Column(key + "".join(f"[{j}]" for j in ij), flat[:, c], names[ij[-1]], units[ij[-1]], desc)
            for c, ij in enumerate(idx)]


def topic_table(log: RunLog, topic: str) -> Table:
    """The flat table of ``topic`` (see the module docstring); raises KeyError if absent."""
    if topic not in log.messages:
        raise KeyError(f"no topic {topic!r} in {log.path}; topics: {', '.join(log.topics())}")
    msgs = log.messages[topic]
    times = log.times[topic]
    signals = log.signals
    table = Table(topic)
    if msgs and isinstance(msgs[0].get("t"), list):
        return _grid_table(table, msgs, times, signals)
    keys = list(dict.fromkeys(k for m in msgs for k in m))
    # "t" first: the message's simulated time (equal to the MCAP log time)
    table.columns.append(Column("t", np.asarray([m.get("t", tt) for m, tt in zip(msgs, times)], float),
                                unit="s", description="simulated time"))
    for key in keys:
        if key == "t":
            continue
        table.columns += _flatten(key, [m.get(key) for m in msgs], signals, topic)
    return table


def _grid_table(table: Table, msgs: list[dict], times: list[float], signals: dict) -> Table:
    keys = [k for k in dict.fromkeys(k for m in msgs for k in m) if k not in ("t", "step")]
    t0, step, tg = [], [], []
    per_key: dict[str, list] = {k: [] for k in keys}
    for m, tt in zip(msgs, times):
        grid = m["t"]
        g = len(grid)
        t0 += [tt] * g
        step += [m.get("step")] * g
        tg += list(grid)
        for k in keys:
            v = m.get(k)
            if isinstance(v, list) and len(v) in (g, g - 1):
                per_key[k] += list(v) + [None] * (g - len(v))
            else:  # a per-message value: repeated on every grid row
                per_key[k] += [v] * g
    table.columns += [Column("t0", np.asarray(t0, float), unit="s", description="message time"),
                      Column("step", _column_values(step)),
                      Column("t", np.asarray(tg, float), unit="s", description="grid time")]
    for k in keys:
        table.columns += _flatten(k, per_key[k], signals, table.topic)
    return table
