"""The run's record: every signal as JSON messages in ``log.mcap`` (one channel per topic).

Each channel carries a JSON Schema (draft 2020-12, ``$schema``) inferred from its first
message (numbers, strings, booleans, vectors and matrices of numbers), every field
``required``, the signal names and units in each field's ``description``, so Foxglove and
any MCAP reader can decode it; events and the arm's geometry also on Foxglove's well-known
schemas (``/foxglove/...``, :mod:`rampc_cli.record.foxglove`). Metadata records: ``scenario`` (the resolved scenario as JSON), ``versions`` and
``signals`` (names and units per topic field). Log time is simulated time in ns; the
MCAP ``sequence`` is the controller step.

Durability: chunks are closed and the file flushed every ``flush_interval`` seconds of
wall time, so a run killed with SIGKILL still leaves every message up to the last flush
readable by :func:`rampc_cli.record.mcap_read.read_run` (which recovers files with no footer).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import orjson
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType

from rampc_cli.record import rundir
from rampc_cli.record.foxglove import SCHEMA_OF, FoxgloveView, schema_data
from rampc_cli.record.mcap_writer import LeanWriter
from rampc_cli.record.sink import RunMeta, dumps

COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
def _field_description(key: str, info: dict | None) -> str:
    """``measurement y = x + ω: x1 measured [rad], x2 measured [rad/s]`` from the signal metadata."""
    if info is None:
        return ""
    names = info.get("names") or []
    units = [u.strip() for u in (info.get("unit") or "").split(",")]
    units = units * len(names) if len(units) == 1 else units
    parts = [f"{n} [{u}]" if u else n for n, u in zip(names, units + [""] * len(names))]
    desc = info.get("description") or ""
    return f"{desc}: {', '.join(parts)}" if desc and parts else desc or ", ".join(parts)


def _catalogue_description(topic: str, key: str, signals: dict) -> str:
    """A field's meaning and unit from :mod:`rampc_cli.record.fields`, units resolved for the plant."""
    from rampc_cli.record.fields import field_entry, resolve_unit

    entry = field_entry(topic, key)
    if entry is None:
        return ""
    text, unit = entry
    xs = (signals.get("/truth/x", {}).get("x", {}).get("unit")
          or signals.get("/plant/y", {}).get("y", {}).get("unit", ""))
    us = signals.get("/plant/u", {}).get("u", {}).get("unit", "")
    unit = resolve_unit(unit, xs, us)
    return f"{text} [{'dimensionless' if unit == '1' else unit}]" if unit else text


def message_schema(topic: str, msg: dict, signals: dict | None = None) -> dict:
    """The JSON Schema of a topic's messages: types from the first message, every field
    ``required``, each field's meaning with its unit in its ``description`` (the plant's
    signal names and units, else :mod:`rampc_cli.record.fields`)."""
    schema = {"$schema": JSON_SCHEMA_DIALECT, "title": topic, **json_schema_of(msg)}
    signals = signals or {}
    fields = signals.get(topic, {})
    for key, prop in schema.get("properties", {}).items():
        desc = _field_description(key, fields.get(key)) or _catalogue_description(topic, key, signals)
        if desc:
            prop["description"] = desc
    schema["required"] = list(msg)
    return schema


def json_schema_of(value: Any) -> dict:
    if isinstance(value, bool):
        return {"type": "boolean"}
    if isinstance(value, int):
        return {"type": "integer"}
    if isinstance(value, float):
        return {"type": "number"}
    if isinstance(value, str):
        return {"type": "string"}
    if isinstance(value, (list, tuple)):
        return {"type": "array", "items": json_schema_of(value[0]) if value else {}}
    if isinstance(value, dict):
        return {"type": "object", "properties": {k: json_schema_of(v) for k, v in value.items()}}
    return {}


class McapSink:
    """Sink ``mcap``: every message as JSON on its topic's channel of one MCAP file (the
    record ``compare`` and the metrics read back, :mod:`rampc_cli.record.mcap_read`)."""

    @staticmethod
    def example_spec(directory: Path) -> dict:
        """A spec writing into ``directory`` (the conformance tests use it)."""
        return {"path": str(Path(directory) / "log.mcap")}

    @staticmethod
    def read_series(spec: dict, topic: str, key: str):
        """``(t, values)`` of one numeric field as written under ``spec``."""
        from rampc_cli.record.mcap_read import read_mcap

        return read_mcap(spec["path"]).series(topic, key)

    def __init__(self, path: Path, flush_interval: float = 0.5, compression: str = "zstd"):
        self.path = Path(path)
        self.flush_interval = flush_interval
        self.compression = COMPRESSION[compression]
        self._file = None
        self._writer = None
        self._channels: dict[str, int] = {}
        self._topics: dict[str, tuple[int, bool]] = {}  # a topic's channel, whether Foxglove views it
        self._signals: dict = {}
        self._last_flush = 0.0
        self._foxglove = FoxgloveView()

    def open(self, meta: RunMeta) -> None:
        self._file = open(self.path, "wb")
        self._writer = LeanWriter(self._file, compression=self.compression, chunk_size=256 * 1024)
        self._writer.start(profile="", library="rampc")
        self._writer.add_metadata("scenario", {"json": json.dumps(meta.scenario),
                                               "run_id": meta.run_id, "name": meta.scenario_name})
        self._writer.add_metadata("versions", {k: str(v) for k, v in meta.versions.items()})
        signals = {topic: {f: {"names": s.names, "unit": s.unit, "description": s.description}
                           for f, s in fields.items()} for topic, fields in meta.signals.items()}
        self._signals = signals
        self._writer.add_metadata("signals", {"json": json.dumps(signals)})
        self._last_flush = time.monotonic()

    def _channel(self, topic: str, msg: dict) -> int:
        sid = self._writer.register_schema(
            name="rampc" + topic.replace("/", "."), encoding=SchemaEncoding.JSONSchema,
            data=json.dumps(message_schema(topic, msg, self._signals), ensure_ascii=False).encode())
        cid = self._writer.register_channel(topic, MessageEncoding.JSON, sid)
        self._channels[topic] = cid
        return cid

    def _foxglove_channel(self, topic: str) -> int:
        name = SCHEMA_OF[topic]
        sid = self._writer.register_schema(name=name, encoding=SchemaEncoding.JSONSchema,
                                           data=schema_data(name))
        cid = self._channels[topic] = self._writer.register_channel(topic, MessageEncoding.JSON, sid)
        return cid

    def write(self, topic: str, t: float, step: int, data: dict[str, Any]) -> None:
        msg = {"t": t, "step": step, **data} if "t" not in data else {"step": step, **data}
        payload = dumps(msg)
        self._add(self._topics.get(topic) or self._known(topic, msg), topic, t, step, payload, msg)

    def write_encoded(self, topic: str, t: float, step: int, payload: bytes, msg=None) -> None:
        """Write an already JSON-encoded message (the logger process's fast path), and its
        Foxglove view (:mod:`rampc_cli.record.foxglove`)."""
        known = self._topics.get(topic)
        if known is None or (msg is None and known[1]):
            msg = msg if msg is not None else orjson.loads(payload)
        self._add(known or self._known(topic, msg), topic, t, step, payload, msg)

    def _known(self, topic: str, msg: dict) -> tuple[int, bool]:
        """A topic's channel (made from its first message) and whether Foxglove views it."""
        cid = self._channels.get(topic)
        self._topics[topic] = (self._channel(topic, msg) if cid is None else cid,
                               self._foxglove.wants(topic))
        return self._topics[topic]

    def _add(self, known: tuple[int, bool], topic: str, t: float, step: int, payload: bytes, msg) -> None:
        """The message on its channel at log time ``t`` in integer ns, its Foxglove view,
        and a flush when one is due."""
        ns = int(round(t * 1e9))
        self._writer.add_message(known[0], ns, payload, ns, step)
        if known[1]:
            self._view(topic, t, ns, step, msg)
        now = time.monotonic()
        if now - self._last_flush >= self.flush_interval:
            self.flush()
            self._last_flush = now

    def _view(self, topic: str, t: float, ns: int, step: int, msg: dict) -> None:
        """The message's Foxglove view (:mod:`rampc_cli.record.foxglove`), at the same times."""
        for ftopic, fmsg in self._foxglove.translate(topic, t, msg):
            fid = self._channels.get(ftopic)
            if fid is None:
                fid = self._foxglove_channel(ftopic)
            self._writer.add_message(fid, ns, dumps(fmsg), ns, step)

    def flush(self) -> None:
        """Every message so far into the file (the OS has it: it survives this process's
        death), and onto the disk unless :data:`rampc_cli.record.rundir.SYNC` is off (sweep
        workers: a power cut costs the points since the kernel last wrote back)."""
        self._writer.flush()
        self._file.flush()
        if rundir.SYNC:
            os.fsync(self._file.fileno())

    def close(self) -> None:
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.finish()
        if self._file is not None:
            f, self._file = self._file, None
            f.close()
