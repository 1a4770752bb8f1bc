"""Rerun sink: stream a run to a live viewer and/or save it as an .rrd file.

Entity paths are the topics of ``sinks.py``. Scalar signals are buffered and sent in
columns (``send_columns``) a few times a second, so a ``write()`` call only appends to
Python lists and the control loop never waits on Rerun.

3-D fields, by name, in any message (units as logged; lines and points are drawn with a
fixed on-screen width, so any length unit works):

- ``strip3d``: ``[[x, y, z], ...]`` (one strip) or a list of them → ``LineStrips3D``
  (e.g. ``/arm/links``: an arm's chain of joints);
- ``points3d``: ``[[x, y, z], ...]`` → ``Points3D`` (e.g. ``/arm/target``);
- ``path3d``: one point ``[x, y, z]`` appended to a trail drawn as a ``LineStrips3D``
  (e.g. ``/arm/gripper``: the gripper's path so far).

The entity is the topic when the message has only that field, else ``topic/field``. When
the first 3-D field under a root (``/arm``) arrives, the recording's blueprint gains a
column with a ``Spatial3DView`` of that root (z up), one time-series view per other topic
under it (joint angles, commands, …) and the estimator (``/estimator``); it is re-sent
(with the next batch of scalars) whenever another topic under that root appears.
"""

from __future__ import annotations

import os
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from rampc_cli.record.sink import RunMeta

DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
MODES = ("auto", "connect", "spawn", "save", "off")
FLUSH_PERIOD = 0.25  # s of wall time between send_columns batches
# too dense for the viewer, or drawn already (/arm/links): the MCAP keeps them
SKIPPED_TOPICS = {"/truth/segment", "/arm/frames"}
SPATIAL_FIELDS = ("strip3d", "points3d", "path3d")
MAX_TRAIL = 5000  # points kept in a path3d trail (the whole trail is logged each time)

_LEVELS = {
    "info": rr.TextLogLevel.INFO,
    "warning": rr.TextLogLevel.WARN,
    "error": rr.TextLogLevel.ERROR,
}
# Fixed per-component colours so x1, x2, ... stay distinguishable in the plan view.
_PALETTE = [
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40),
    (148, 103, 189), (140, 86, 75), (227, 119, 194), (127, 127, 127),
]  # fmt: skip
# Fallback names for prediction components: the plan predicts states and inputs.
_PREDICTION_NAME_SOURCES = {"x": ("/truth/x", "x"), "u": ("/plant/u", "u")}


def _warn_stderr(msg: str) -> None:
    print(f"rampc: warning: {msg}", file=sys.stderr)


ADDR_ENV = "RAMPC_RERUN_ADDR"


def rerun_url(addr: str | None = None) -> str:
    """The viewer's gRPC url from ``HOST:PORT`` (or a full ``rerun+http://…`` url); default
    ``$RAMPC_RERUN_ADDR``, else 127.0.0.1:9876. Raises ValueError for a malformed address."""
    addr = addr if addr is not None else os.environ.get(ADDR_ENV) or ""
    addr = addr.strip()
    if not addr:
        return DEFAULT_URL
    if "://" in addr:
        return addr
    host, sep, port = addr.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"Rerun address {addr!r}: expected HOST:PORT, e.g. 127.0.0.1:9876")
    return f"rerun+http://{host}:{int(port)}/proxy"


def _host_port(url: str) -> tuple[str, int]:
    u = urlparse(url)
    return u.hostname or "127.0.0.1", u.port or 9876


def viewer_listening(url: str = DEFAULT_URL, timeout: float = 0.2) -> bool:
    """True if something accepts TCP connections at the url's host:port.

    A plain socket probe, because ``GrpcSink`` blocks 5 s and then silently drops
    everything when nobody listens.
    """
    try:
        with socket.create_connection(_host_port(url), timeout=timeout):
            return True
    except OSError:
        return False


def default_blueprint(spatial: dict[str, list[str]] | None = None) -> rrb.Blueprint:
    """Viewer layout: signals on the left, controller internals on the right; with
    ``spatial`` ({root: [other topics under it]}) a third column: the 3-D view of each root,
    a time series per other topic, and the estimator."""
    columns = [
        rrb.Vertical(
            rrb.TimeSeriesView(
                name="States", origin="/", contents=["/plant/y/**", "/truth/x/**"]
            ),
            rrb.TimeSeriesView(name="Inputs", origin="/plant/u"),
            rrb.TimeSeriesView(name="Disturbance", origin="/truth/delta"),
        ),
        rrb.Vertical(
            rrb.Spatial2DView(name="Plan", origin="/controller/prediction"),
            rrb.TimeSeriesView(name="Solve time", origin="/controller/solve_time"),
            rrb.TimeSeriesView(name="Cost", origin="/controller/cost"),
            rrb.TextLogView(
                name="Events", origin="/", contents=["/controller/event", "/controller/status"]
            ),
        ),
    ]
    if spatial:
        views: list[Any] = []
        for root, topics in spatial.items():
            views.append(rrb.Spatial3DView(name=f"{root} 3D", origin=root))
            views += [rrb.TimeSeriesView(name=topic, origin=topic) for topic in topics]
        views.append(rrb.TimeSeriesView(name="Estimator", origin="/estimator"))
        columns.append(rrb.Vertical(*views))
    return rrb.Blueprint(rrb.Horizontal(*columns), collapse_panels=True)


def _root(topic: str) -> str:
    return "/" + topic.strip("/").split("/", 1)[0]


def _numeric_row(v: Any) -> list[float] | None:
    """The value as a flat list of floats, or None if it is not a numeric scalar/vector."""
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float, np.number)):
        return [float(v)]
    if isinstance(v, np.ndarray):
        if v.ndim == 1 and v.size and np.issubdtype(v.dtype, np.number):
            return v.tolist()  # a copy: the caller may reuse its array
        return None
    if isinstance(v, (list, tuple)) and v:
        if all(isinstance(x, (int, float, np.number)) and not isinstance(x, bool) for x in v):
            return list(v)  # a copy, see above
    return None


class _Series:
    """Scalar rows of one entity waiting for the next send_columns."""

    __slots__ = ("width", "t_ns", "steps", "rows")

    def __init__(self, width: int):
        self.width = width
        self.t_ns: list[int] = []
        self.steps: list[int] = []
        self.rows: list[list[float]] = []


class RerunSink:
    """Sink ``rerun``: logs a run to Rerun (live viewer, .rrd file, or both)."""

    @staticmethod
    def example_spec(directory: Path) -> dict:
        """A spec writing into ``directory`` (the conformance tests use it)."""
        return {"mode": "save", "rrd_path": str(Path(directory) / "recording.rrd")}

    @staticmethod
    def read_series(spec: dict, topic: str, key: str):
        """``(t, values)`` of one numeric field as written under ``spec`` (one entity a topic)."""
        from rampc_cli.record.rerun_read import read_scalar_series

        return read_scalar_series(spec["rrd_path"], topic)

    def __init__(
        self,
        mode: str,
        rrd_path: Path,
        url: str | None = None,
        warn: Callable[[str], None] = _warn_stderr,
    ):
        """``url``: the viewer (default :func:`rerun_url`: ``$RAMPC_RERUN_ADDR`` or
        127.0.0.1:9876)."""
        if mode not in MODES:
            raise ValueError(f"rerun mode must be one of {MODES}, got {mode!r}")
        self.mode = mode
        self.rrd_path = Path(rrd_path)
        self.url = url or rerun_url()
        self.warn = warn
        self.destination = "off" if mode == "off" else "not opened"
        self._rec: rr.RecordingStream | None = None
        self._meta: RunMeta | None = None
        self._series: dict[str, _Series] = {}
        self._named: set[str] = set()  # entities whose SeriesLines names were logged
        self._strip_width: dict[str, int] = {}  # plan entity -> strip count its style is for
        self._last_status: tuple | None = None
        self._last_flush = 0.0
        self._trails: dict[str, list] = {}  # path3d entity -> points so far
        self._topics: dict[str, list[str]] = {}  # root -> topics seen (in order)
        self._spatial_topics: set[str] = set()
        self._spatial: dict[str, list[str]] = {}  # 3-D root -> its other topics (blueprint)
        self._blueprint_dirty = False

    # -- Sink interface -------------------------------------------------------------

    def open(self, meta: RunMeta) -> None:
        if self.mode == "off":
            return
        self._meta = meta
        # Set before anything can fail so close() can always clean up.
        self._rec = rec = rr.RecordingStream("rampc", recording_id=meta.run_id)
        self.rrd_path.parent.mkdir(parents=True, exist_ok=True)
        sinks: list[Any] = [rr.FileSink(str(self.rrd_path))]
        saved = f"saved {self.rrd_path}"
        if self._go_live():
            sinks.insert(0, rr.GrpcSink(self.url))
            self.destination = f"streaming to {self.url} and {saved}"
        else:
            self.destination = saved
        rec.set_sinks(*sinks, default_blueprint=default_blueprint())
        rec.send_recording_name(meta.scenario_name)
        self._last_flush = time.monotonic()

    def write(self, topic: str, t: float, step: int, data: dict[str, Any]) -> None:
        if self._rec is None or topic in SKIPPED_TOPICS:
            return
        if topic == "/controller/prediction":
            self._log_prediction(topic, t, step, data)
        elif topic == "/controller/event":
            self._set_time(t, step)
            level = _LEVELS.get(data.get("level"), rr.TextLogLevel.INFO)
            self._rec.log(topic, rr.TextLog(str(data.get("message", "")), level=level))
        else:
            if topic == "/controller/status":
                self._log_status_change(topic, t, step, data)
            spatial = [f for f in SPATIAL_FIELDS if f in data]
            if spatial:
                self._log_spatial(topic, t, step, data, spatial)
            self._track_topic(topic, bool(spatial))
            self._buffer_scalars(topic, t, step, data, bool(spatial))
        if time.monotonic() - self._last_flush >= FLUSH_PERIOD:
            self._flush()

    def close(self) -> None:
        if self._rec is None:
            return
        try:
            self._flush()
        finally:
            rec, self._rec = self._rec, None
            try:
                rec.flush(timeout_sec=10.0)  # bounded: a stuck viewer must not hang the runner
            finally:
                rec.disconnect()  # finalises the .rrd (writes its footer)

    # -- helpers --------------------------------------------------------------------

    def _go_live(self) -> bool:
        """Decide whether to stream to a viewer as well as to the file."""
        if self.mode == "save":
            return False
        if self.mode == "spawn":
            if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
                self.warn(
                    f"no DISPLAY/WAYLAND_DISPLAY, not spawning a viewer; saving {self.rrd_path}"
                )
                return False
            assert self._rec is not None
            try:  # blocks until the viewer listens (or gives up); never fatal for the run
                self._rec.spawn(port=_host_port(self.url)[1], connect=False)
            except Exception as exc:  # noqa: BLE001
                self.warn(f"could not spawn the Rerun viewer: {exc}")
        if viewer_listening(self.url):
            return True
        if self.mode in ("connect", "spawn"):
            self.warn(f"no Rerun viewer at {self.url}; saving {self.rrd_path} only")
        return False

    def _set_time(self, t: float, step: int) -> None:
        assert self._rec is not None
        self._rec.set_time("sim_time", duration=t)
        self._rec.set_time("step", sequence=step)

    def _names(self, topic: str, field: str) -> list[str] | None:
        assert self._meta is not None
        info = self._meta.signals.get(topic, {}).get(field)
        return list(info.names) if info and info.names else None

    def _buffer_scalars(self, topic: str, t: float, step: int, data: dict[str, Any],
                        has_spatial: bool = False) -> None:
        fields = [(k, v) for k, v in data.items()
                  if k != "t" and k != "step" and k not in SPATIAL_FIELDS]
        single = len(fields) == 1 and not has_spatial
        # Integer ns, rounded like set_time does (TimeColumn truncates float seconds).
        t_ns = round(t * 1e9)
        for field, value in fields:
            row = _numeric_row(value)
            if row is None:
                continue
            entity = topic if single else f"{topic}/{field}"
            s = self._series.get(entity)
            if s is None or s.width != len(row):
                s = self._new_series(entity, topic, field, len(row))
            s.t_ns.append(t_ns)
            s.steps.append(step)
            s.rows.append(row)

    def _new_series(self, entity: str, topic: str, field: str, width: int) -> _Series:
        assert self._rec is not None
        if entity in self._series:
            self._flush_one(entity, self._series[entity])  # width changed: rows must be uniform
        if entity not in self._named and (names := self._names(topic, field)):
            self._rec.log(entity, rr.SeriesLines(names=names), static=True)
            self._named.add(entity)
        s = self._series[entity] = _Series(width)
        return s

    def _flush_one(self, entity: str, s: _Series) -> None:
        if not s.steps:
            return
        assert self._rec is not None
        self._rec.send_columns(
            entity,
            indexes=[
                rr.TimeColumn("sim_time", duration=np.array(s.t_ns, dtype="timedelta64[ns]")),
                rr.TimeColumn("step", sequence=s.steps),
            ],
            columns=rr.Scalars.columns(scalars=np.array(s.rows, dtype=np.float64)),
        )
        s.t_ns, s.steps, s.rows = [], [], []

    def _flush(self) -> None:
        self._send_blueprint()
        for entity, s in self._series.items():
            self._flush_one(entity, s)
        self._last_flush = time.monotonic()

    def _log_spatial(self, topic: str, t: float, step: int, data: dict[str, Any],
                     fields: list[str]) -> None:
        """``strip3d`` / ``points3d`` / ``path3d`` fields as 3-D archetypes (module docstring)."""
        assert self._rec is not None
        others = [k for k in data if k not in ("t", "step") and k not in SPATIAL_FIELDS]
        self._set_time(t, step)
        for field in fields:
            entity = topic if len(fields) == 1 and not others else f"{topic}/{field}"
            pts = np.asarray(data[field], dtype=np.float64)
            if pts.size == 0 or pts.shape[-1] != 3:
                continue
            if field == "strip3d":
                strips = pts[None] if pts.ndim == 2 else pts.reshape(-1, pts.shape[-2], 3)
                self._rec.log(entity, rr.LineStrips3D(strips, radii=-2.0))
            elif field == "points3d":
                self._rec.log(entity, rr.Points3D(pts.reshape(-1, 3), radii=-6.0))
            else:
                trail = self._trails.setdefault(entity, [])
                trail.extend(pts.reshape(-1, 3).tolist())
                del trail[:-MAX_TRAIL]
                self._rec.log(entity, rr.LineStrips3D([trail], radii=-1.5))

    def _track_topic(self, topic: str, spatial: bool) -> None:
        """Keep the 3-D column of the blueprint in step with the topics under a 3-D root."""
        root = _root(topic)
        seen = self._topics.setdefault(root, [])
        new_topic = topic not in seen
        if new_topic:
            seen.append(topic)
        if spatial and topic not in self._spatial_topics:
            self._spatial_topics.add(topic)
            new_topic = True
        if not new_topic or not (spatial or root in self._spatial):
            return
        assert self._rec is not None
        if root not in self._spatial:
            self._rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._spatial[root] = [tp for tp in seen if tp not in self._spatial_topics]
        self._blueprint_dirty = True  # sent with the next flush: one blueprint per batch

    def _send_blueprint(self) -> None:
        if self._blueprint_dirty and self._rec is not None:
            self._blueprint_dirty = False
            self._rec.send_blueprint(default_blueprint(self._spatial), make_active=True,
                                     make_default=True)

    def _log_status_change(self, topic: str, t: float, step: int, data: dict[str, Any]) -> None:
        key = (data.get("status"), data.get("success"), data.get("path"))
        if key == self._last_status:
            return
        self._last_status = key
        status, success, path = key
        level = rr.TextLogLevel.WARN if success is False else rr.TextLogLevel.INFO
        text = f"{status} (path={path})" if path else str(status)
        self._set_time(t, step)
        assert self._rec is not None
        self._rec.log(topic, rr.TextLog(text, level=level))

    def _log_prediction(self, topic: str, t: float, step: int, data: dict[str, Any]) -> None:
        """The plan: one (t, x_i) strip per state, one zero-order-hold strip per input."""
        assert self._rec is not None
        tg = np.asarray(data.get("t", []), dtype=np.float64)
        self._set_time(t, step)
        for field in ("x", "u"):
            v = np.asarray(data.get(field, []), dtype=np.float64)
            if v.ndim != 2 or len(v) == 0:
                continue
            if field == "u":
                # u[j] is held on [t_j, t_{j+1}): draw it as a staircase.
                n = min(len(v), len(tg) - 1)
                if n < 1:
                    continue
                ts, v = np.repeat(tg[: n + 1], 2)[1:-1], np.repeat(v[:n], 2, axis=0)
            elif len(v) == len(tg):
                ts = tg
            else:
                continue
            k = v.shape[1]
            entity = f"{topic}/{field}"
            if self._strip_width.get(entity) != k:
                self._style_strips(entity, topic, field, k)
            # A (k, points, 2) array: the cheapest form for rerun to convert.
            self._rec.log(
                entity, rr.LineStrips2D(np.stack([np.broadcast_to(ts, v.T.shape), v.T], -1))
            )

    def _style_strips(self, entity: str, topic: str, field: str, k: int) -> None:
        """Labels and colours are static, logged once: converting them every step costs ~50 µs."""
        assert self._rec is not None
        names = self._names(topic, field) or self._names(*_PREDICTION_NAME_SOURCES[field])
        labels = names if names and len(names) == k else [f"{field}{i + 1}" for i in range(k)]
        colors = [_PALETTE[i % len(_PALETTE)] for i in range(k)]
        self._rec.log(
            entity, rr.LineStrips2D.from_fields(labels=labels, colors=colors), static=True
        )
        self._strip_width[entity] = k
