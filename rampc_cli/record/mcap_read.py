"""Read a run back from its ``log.mcap`` — the only source ``compare`` and metrics use.

A file whose writer was killed has no summary/footer; :func:`read_mcap` then streams it
record by record in file order and keeps every complete chunk
(``recovered=True``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata
from mcap.stream_reader import StreamReader


@dataclass
class RunLog:
    path: Path
    messages: dict[str, list[dict]] = field(default_factory=dict)  # topic -> decoded messages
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
        except (McapError, ValueError, AssertionError, OSError, EOFError):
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
        except (McapError, ValueError, AssertionError, EOFError, OSError):
            pass  # the torn tail of a killed writer: keep what came before it
    return log


def _add(log: RunLog, topic: str, message) -> None:
    log.messages.setdefault(topic, []).append(json.loads(message.data))
    log.times.setdefault(topic, []).append(message.log_time / 1e9)
