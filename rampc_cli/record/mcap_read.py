"""Read a run back from its ``log.mcap`` — the only source ``compare`` and metrics use.

:func:`read_mcap` is a bulk reader: one pass over the file's records in file order
(chunks decompressed whole and checked against their CRC, messages sliced out with
``struct``), the payloads of each topic collected raw and decoded by ONE ``orjson.loads``
of their JSON array. A file whose
writer was killed has no summary/footer; the pass then stops at the torn tail (or at a
chunk that fails its CRC) and keeps every complete record before it (``recovered=True``;
:mod:`~rampc_cli.record.salvage` then reads on past a damaged chunk).

:func:`read_mcap_reference` reads the same through the ``mcap`` library's reader and the
standard ``json`` module (record by record): the independent yardstick of the tests and
``benchmarks/bench_readback.py``. Both give the same :class:`RunLog`. Both leave out the
``/foxglove/...`` channels (:mod:`rampc_cli.record.foxglove`: a view of the others).
"""

from __future__ import annotations

import gc
import json
import struct
import zlib
from collections.abc import MutableMapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import orjson

from rampc_cli.record.foxglove import PREFIX as FOXGLOVE_VIEW

MAGIC = b"\x89MCAP0\r\n"
OP_FOOTER, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_METADATA, OP_DATA_END = 0x02, 0x04, 0x05, 0x06, 0x0C, 0x0F
_OPLEN = struct.Struct("<BQ")
_MSG = struct.Struct("<BQHIQ")  # opcode, length, then a message's channel_id, sequence, log_time
_CHUNK = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length


class TopicMessages(MutableMapping):
    """``topic -> [decoded message, …]``, each topic decoded on first access by one
    ``orjson.loads`` of its payloads' JSON array (metrics never pay for the predictions)."""

    def __init__(self):
        self._raw: dict[str, list] = {}
        self._decoded: dict[str, list[dict]] = {}

    def add_raw(self, topic: str, payloads: list) -> None:
        self._raw[topic] = payloads
        self._decoded.pop(topic, None)

    def __getitem__(self, topic: str) -> list[dict]:
        out = self._decoded.get(topic)
        if out is None:
            raw = self._raw.pop(topic)  # KeyError when absent
            enabled = gc.isenabled()
            gc.disable()  # no cyclic GC passes while ~10⁵ containers are created
            try:
                out = orjson.loads(b"[" + b",".join(raw) + b"]")
            finally:
                if enabled:
                    gc.enable()
            self._decoded[topic] = out
        return out

    def __setitem__(self, topic: str, value: list[dict]) -> None:
        self._raw.pop(topic, None)
        self._decoded[topic] = value

    def __delitem__(self, topic: str) -> None:
        if topic not in self._raw and topic not in self._decoded:
            raise KeyError(topic)
        self._raw.pop(topic, None)
        self._decoded.pop(topic, None)

    def __iter__(self):
        return iter(list(self._decoded) + [t for t in self._raw if t not in self._decoded])

    def __len__(self) -> int:
        return len(self._decoded) + sum(1 for t in self._raw if t not in self._decoded)

    def __contains__(self, topic) -> bool:
        return topic in self._decoded or topic in self._raw

    def __repr__(self) -> str:
        return f"TopicMessages({sorted(self)})"


@dataclass
class RunLog:
    path: Path
    messages: TopicMessages = field(default_factory=TopicMessages)  # topic -> decoded messages
    times: dict[str, list[float]] = field(default_factory=dict)  # topic -> log time, s
    metadata: dict[str, dict] = field(default_factory=dict)
    recovered: bool = False

    @property
    def scenario(self) -> dict:
        return json.loads(self.metadata.get("scenario", {}).get("json", "{}"))

    @property
    def signals(self) -> dict:
        return json.loads(self.metadata.get("signals", {}).get("json", "{}"))

    def topics(self) -> list[str]:
        return sorted(self.messages)

    def series(self, topic: str, key: str) -> tuple[np.ndarray, np.ndarray]:
        """``(t, values)`` of one field over time; values stacked on the first axis."""
        msgs = self.messages.get(topic, [])
        t = np.asarray(self.times.get(topic, []), float)
        return t, np.asarray([m[key] for m in msgs], float)

    def field(self, topic: str, key: str) -> list:
        return [m[key] for m in self.messages.get(topic, [])]

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """The dense true state trajectory ``(t (k,), x (k, n))`` from ``/truth/segment``."""
        segs = self.messages.get("/truth/segment", [])
        if not segs:
            return self.series("/truth/x", "x")
        t = np.concatenate([np.asarray(s["t"], float) for s in segs])
        x = np.concatenate([np.asarray(s["x"], float) for s in segs])
        return t, x


def read_mcap(path: Path | str) -> RunLog:
    """The run's log, read in bulk (see the module docstring)."""
    path = Path(path)
    buf = path.read_bytes()
    log = RunLog(path)
    topics: dict[int, str] = {}
    payloads: dict[str, list[bytes]] = {}
    times: dict[str, list[int]] = {}
    complete = False
    if buf[:8] == MAGIC:
        try:
            ended = _records(memoryview(buf), 8, len(buf), topics, payloads, times, log.metadata)
            complete = ended and len(buf) >= 16 and buf.endswith(MAGIC)  # summary + footer whole
        except (ValueError, struct.error, KeyError, UnicodeDecodeError):
            complete = False  # a corrupt record: keep what came before it
    log.recovered = not complete
    for topic, datas in payloads.items():
        if not datas or topic.startswith(FOXGLOVE_VIEW):
            continue
        log.messages.add_raw(topic, datas)
        log.times[topic] = (np.asarray(times[topic], np.int64) / 1e9).tolist()
    return log


def _string(mv, pos: int) -> tuple[str, int]:
    (k,) = struct.unpack_from("<I", mv, pos)
    return str(mv[pos + 4:pos + 4 + k], "utf-8"), pos + 4 + k


def _string_map(mv, pos: int) -> tuple[dict, int]:
    (k,) = struct.unpack_from("<I", mv, pos)
    out, pos, end = {}, pos + 4, pos + 4 + k
    while pos < end:
        key, pos = _string(mv, pos)
        out[key], pos = _string(mv, pos)
    return out, pos


def _records(mv, pos, end, topics, payloads, times, metadata) -> bool:
    """Walk the records in ``mv[pos:end]``; True when the data section ended cleanly.
    ``topics`` maps a channel id to its ``(payloads, log times)`` lists."""
    unpack_oplen, unpack_msg, get = _OPLEN.unpack_from, _MSG.unpack_from, topics.get
    while pos + 9 <= end:
        if pos + 23 <= end:  # long enough for a message header: read it in the same call
            op, length, cid, _seq, log_time = unpack_msg(mv, pos)
        else:
            op, length = unpack_oplen(mv, pos)
        body, pos = pos + 9, pos + 9 + length
        if pos > end:
            return False  # torn tail
        if op == OP_MESSAGE:
            lists = get(cid)
            if lists is not None:
                lists[0].append(mv[body + 22:pos])
                lists[1].append(log_time)
        elif op == OP_CHUNK:
            _s, _e, size, crc, clen = _CHUNK.unpack_from(mv, body)
            kind = str(mv[body + 32:body + 32 + clen], "utf-8")
            q = body + 32 + clen
            (dlen,) = struct.unpack_from("<Q", mv, q)
            data = _decompress(kind, mv[q + 8:q + 8 + dlen], size)
            if len(data) != size or (crc and zlib.crc32(data) != crc):  # 0: written without
                raise ValueError("chunk fails its CRC")  # a damaged chunk is never trusted
            _records(memoryview(data), 0, len(data), topics, payloads, times, metadata)
        elif op == OP_CHANNEL:
            cid, _schema = struct.unpack_from("<HH", mv, body)
            topic, _ = _string(mv, body + 4)
            topics[cid] = (payloads.setdefault(topic, []), times.setdefault(topic, []))
        elif op == OP_METADATA:
            name, q = _string(mv, body)
            metadata[name], _ = _string_map(mv, q)
        elif op == OP_DATA_END:
            return True
    return False


def _decompress(kind: str, data, size: int) -> bytes:
    if kind == "":
        return bytes(data)
    if kind == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if kind == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise ValueError(f"unknown MCAP chunk compression {kind!r}")


def read_mcap_reference(path: Path | str) -> RunLog:
    """The same :class:`RunLog` through the ``mcap`` library, record by record (slow)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    path = Path(path)
    log = RunLog(path)
    with open(path, "rb") as f:
        try:
            reader = make_reader(f)
            reader.get_summary()
            items = reader.iter_messages(log_time_order=False)
            for _schema, channel, message in items:
                _add(log, channel.topic, message)
            for md in reader.iter_metadata():
                log.metadata[md.name] = dict(md.metadata)
            return log
        except (McapError, ValueError, AssertionError, OSError, EOFError, struct.error):
            log.messages.clear()
            log.times.clear()
            log.recovered = True
    with open(path, "rb") as f:
        channels: dict[int, Channel] = {}
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message) and record.channel_id in channels:
                    _add(log, channels[record.channel_id].topic, record)
                elif isinstance(record, Metadata):
                    log.metadata[record.name] = dict(record.metadata)
        except (McapError, ValueError, AssertionError, EOFError, OSError, struct.error):
            pass  # the torn tail of a killed writer: keep what came before it
    return log


def _add(log: RunLog, topic: str, message) -> None:
    if topic.startswith(FOXGLOVE_VIEW):
        return
    log.messages.setdefault(topic, []).append(json.loads(message.data))
    log.times.setdefault(topic, []).append(message.log_time / 1e9)
