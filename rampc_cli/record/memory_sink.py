"""Sink ``memory``: the run's record kept in this process, never written (``rampc sweep
--log summary``): :meth:`MemorySink.log` gives the :class:`~rampc_cli.record.mcap_read.RunLog`
that :func:`~rampc_cli.record.mcap_read.read_mcap` would give for the MCAP of the same run.

Exactly the same, not nearly: every message is encoded by the one encoder of the MCAP sink
(:func:`~rampc_cli.record.sink.dumps`) and decoded by ``orjson`` as the reader does, and its
log time goes through the same integer nanoseconds, so metrics computed from it are the
metrics of ``rampc run`` to the last bit."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import orjson

from rampc_cli.record.mcap_read import RunLog
from rampc_cli.record.sink import RunMeta, to_json_default

OPTIONS = orjson.OPT_SERIALIZE_NUMPY  # the options of record.sink.dumps


class MemorySink:
    def __init__(self):
        self._topics: dict[str, tuple[list[bytes], list[float]]] = {}  # payloads, times
        self._metadata: dict[str, dict] = {}

    def open(self, meta: RunMeta) -> None:
        signals = {topic: {f: {"names": s.names, "unit": s.unit, "description": s.description}
                           for f, s in fields.items()} for topic, fields in meta.signals.items()}
        self._metadata = {
            "scenario": {"json": json.dumps(meta.scenario), "run_id": meta.run_id,
                         "name": meta.scenario_name},
            "versions": {k: str(v) for k, v in meta.versions.items()},
            "signals": {"json": json.dumps(signals)}}

    def write(self, topic: str, t: float, step: int, data: dict[str, Any]) -> None:
        msg = {"t": t, "step": step, **data} if "t" not in data else {"step": step, **data}
        lists = self._topics.get(topic)
        if lists is None:
            lists = self._topics[topic] = ([], [])
        lists[0].append(orjson.dumps(msg, option=OPTIONS, default=to_json_default))  # = dumps
        lists[1].append(t)

    def close(self) -> None:
        pass

    def log(self) -> RunLog:
        log = RunLog(Path("<memory>"), metadata=dict(self._metadata))
        for topic, (payloads, times) in self._topics.items():
            log.messages.add_raw(topic, payloads)
            # the MCAP's integer nanoseconds: round half to even, as int(round(t * 1e9))
            log.times[topic] = (np.rint(np.asarray(times, float) * 1e9).astype(np.int64) / 1e9).tolist()
        return log
