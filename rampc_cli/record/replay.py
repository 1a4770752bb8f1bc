"""A saved run seen again: its MCAP streamed through the Rerun sink (``rampc view``).

The run's messages are read with the salvaging reader (a damaged log gives what it holds,
and says so), put back in time order across topics and written to a :class:`RerunSink`
exactly as the loop wrote them — so a run made with ``--rerun off`` gets the same recording
(entities, timelines ``sim_time`` and ``step``, layout) as one recorded live.
"""

from __future__ import annotations

import heapq
from pathlib import Path

from rampc_cli.record.salvage import read_log
from rampc_cli.record.sink import RunMeta, SignalInfo


def messages_in_order(log):
    """``(t, step, topic, data)`` of every message, by log time (topics interleaved as the loop
    wrote them; ties keep the topic order); ``data`` without the ``t``/``step`` the MCAP sink
    added."""
    def stream(topic):
        for t, msg in zip(log.times.get(topic, []), log.messages.get(topic, [])):
            data = dict(msg)
            step = int(data.pop("step", 0))
            if not isinstance(data.get("t"), list):
                data.pop("t", None)
            yield t, step, topic, data

    order = {topic: i for i, topic in enumerate(log.messages)}
    return heapq.merge(*(stream(topic) for topic in log.messages), key=lambda m: (m[0], order[m[2]]))


def view_run(run_dir: Path, mode: str = "connect", rrd_path: Path | None = None,
             url: str | None = None, warn=None) -> tuple[str, int, str | None]:
    """Stream the run in ``run_dir`` to Rerun (``mode`` as ``--rerun``: ``connect`` a live
    viewer, ``save`` only the file); returns ``(destination, messages, note)``, ``note``
    saying what a damaged log lost (None: sound)."""
    from rampc_cli.record.rerun_sink import RerunSink

    run_dir = Path(run_dir)
    log = read_log(run_dir / "log.mcap", decode_all=True)
    signals = {topic: {f: SignalInfo(list(s.get("names") or []), s.get("unit", ""), s.get("description", ""))
                       for f, s in fields.items()} for topic, fields in log.signals.items()}
    scenario = log.scenario
    meta = RunMeta(f"{run_dir.parent.name}/{run_dir.name}", str(scenario.get("name", run_dir.parent.name)),
                   run_dir, scenario, {}, signals)
    kwargs = {"warn": warn} if warn else {}
    sink = RerunSink(mode, rrd_path or run_dir / "view.rrd", url=url, **kwargs)
    n = 0
    sink.open(meta)
    try:
        for t, step, topic, data in messages_in_order(log):
            sink.write(topic, t, step, data)
            n += 1
    finally:
        sink.close()
    return sink.destination, n, log.note
