"""The logger process: MCAP and Rerun writing off the control loop's core.

The runner's :class:`LoggerClient` (a :class:`~rampc_cli.record.sink.Sink`) serialises each
message once with orjson and pushes length-prefixed frames down a pipe; a child process
(``python -m rampc_cli.record.logger``) decodes them and fans them out to the real sinks
(:class:`~rampc_cli.record.mcap_sink.McapSink`, :class:`~rampc_cli.record.rerun_sink.RerunSink`). On a
2-core machine the loop keeps one core while compression and Rerun's encoding use the
other, and the loop never waits on a disk or a viewer.

Durability: the child ignores SIGINT/SIGTERM and finishes its files when the pipe closes,
so Ctrl-C, a SIGTERM and even a SIGKILL of the runner alone leave a complete ``log.mcap``
(the manifest then says ``running`` with a dead pid, which ``rampc show`` reports). If both
processes are killed, the MCAP holds every chunk flushed so far (``flush_interval``).

Frame: ``<u32 length><u16 topic length><f64 t><i64 step><topic utf-8><message JSON>``;
the first frame (empty topic) carries the run metadata and the sink specs.
"""

from __future__ import annotations

import json
import signal
import struct
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import orjson

from rampc_cli.record.sink import RunMeta, SignalInfo, dumps, make_sink

HEADER = struct.Struct("<IHdq")
class LoggerError(RuntimeError):
    """The logger process failed or went away."""


class LoggerClient:
    """A sink that forwards to sinks living in a child process.

    ``specs``: ``[("mcap", {"path": ..., "flush_interval": ..., "compression": ...}),
    ("rerun", {"mode": ..., "rrd_path": ...})]``.
    """

    def __init__(self, specs: list[tuple[str, dict]], flush_interval: float = 0.5):
        self.specs = specs
        self.flush_interval = flush_interval
        self.proc: subprocess.Popen | None = None
        self.report: dict = {}
        self._last = 0.0
        self._opened = False

    def start(self) -> None:
        """Start the child process (it imports its sinks, then waits for :meth:`open`'s
        header): called early, its start-up overlaps the runner's building the controller."""
        if self.proc is not None:
            return
        self.proc = subprocess.Popen([sys.executable, "-m", "rampc_cli.record.logger"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, bufsize=256 * 1024)
        self._pipe = self.proc.stdin
        try:  # a deep pipe (Linux F_SETPIPE_SZ) absorbs the child's start-up and any hiccup
            import fcntl

            fcntl.fcntl(self._pipe.fileno(), 1031, 1024 * 1024)
        except (ImportError, OSError):
            pass

    def open(self, meta: RunMeta) -> None:
        self.start()
        header = {"meta": {**asdict(meta), "run_dir": str(meta.run_dir)}, "specs": self.specs}
        self._send("", 0.0, 0, orjson.dumps(header, default=str))
        self._pipe.flush()
        self._opened = True
        self._last = time.monotonic()

    def wait_ready(self, timeout: float = 60.0) -> None:
        """Block until the child has opened its sinks (so the loop starts at full speed)."""
        line = self.proc.stdout.readline()
        if not line:
            raise LoggerError(self._failure("the logger process did not start"))
        self.ready = json.loads(line)

    def _send(self, topic: str, t: float, step: int, payload: bytes) -> None:
        tb = topic.encode()
        self._pipe.write(HEADER.pack(HEADER.size - 4 + len(tb) + len(payload), len(tb), t, step))
        self._pipe.write(tb)
        self._pipe.write(payload)

    def write(self, topic: str, t: float, step: int, data: dict[str, Any]) -> None:
        msg = {"t": t, "step": step, **data} if "t" not in data else {"step": step, **data}
        try:
            self._send(topic, t, step, dumps(msg))
            now = time.monotonic()
            if now - self._last >= self.flush_interval:
                self._pipe.flush()
                self._last = now
        except BrokenPipeError:
            raise LoggerError(self._failure("the logger process exited early")) from None

    def _failure(self, what: str) -> str:
        err = b""
        if self.proc is not None:
            try:
                _, err = self.proc.communicate(timeout=10)
            except (subprocess.TimeoutExpired, ValueError):
                pass
        tail = err.decode(errors="replace").strip().splitlines()[-5:]
        return what + (": " + " | ".join(tail) if tail else "")

    def close(self) -> None:
        if self.proc is None:
            return
        proc, self.proc = self.proc, None
        if not self._opened:  # started, never opened (the run failed before): nothing to finish
            proc.communicate(timeout=120)
            return
        try:
            proc.stdin.flush()
        except (BrokenPipeError, ValueError):
            pass
        out, err = proc.communicate(timeout=120)  # closes the pipe: the child finishes up
        lines = out.decode().strip().splitlines()
        self.report = json.loads(lines[-1]) if lines else {}
        if proc.returncode != 0 or not self.report.get("ok"):
            tail = err.decode(errors="replace").strip().splitlines()[-5:]
            raise LoggerError("the logger process failed: " + " | ".join(tail))


def _read_exact(stream, n: int) -> bytes | None:
    buf = stream.read(n)
    return buf if buf is not None and len(buf) == n else None


def serve(stream=None, out=None) -> int:
    """Child side: read frames until EOF, feed the sinks, close them, report as JSON."""
    stream = stream or sys.stdin.buffer
    out = out or sys.stdout
    warnings: list[str] = []
    import rampc_cli.record.mcap_sink  # noqa: F401 - every run has one: imported while the runner builds
    head = _read_exact(stream, HEADER.size)
    if head is None:
        return 1
    length, tlen, _, _ = HEADER.unpack(head)
    setup = orjson.loads(stream.read(length - (HEADER.size - 4)))
    m = setup["meta"]
    signals = {topic: {f: SignalInfo(**s) for f, s in fields.items()}
               for topic, fields in m["signals"].items()}
    meta = RunMeta(m["run_id"], m["scenario_name"], Path(m["run_dir"]), m["scenario"],
                   m["versions"], signals)
    sinks = [make_sink(kind, spec, warn=warnings.append) for kind, spec in setup["specs"]]
    # the MCAP sink takes the encoded frames as they come (no decode, no re-encode)
    raw = next((s for s in sinks if hasattr(s, "write_encoded")), None)
    report: dict = {"ok": False}
    try:
        for s in sinks:
            s.open(meta)
        print(json.dumps({"ready": True}), file=out, flush=True)
        decoded = [s for s in sinks if s is not raw]
        n = 0
        while True:
            head = _read_exact(stream, HEADER.size)
            if head is None:
                break
            length, tlen, t, step = HEADER.unpack(head)
            body = _read_exact(stream, length - (HEADER.size - 4))
            if body is None:
                break  # a torn last frame from a killed runner
            topic, payload = body[:tlen].decode(), body[tlen:]
            if raw is not None:
                raw.write_encoded(topic, t, step, payload)
            if decoded:
                msg = orjson.loads(payload)
                for s in decoded:
                    s.write(topic, t, step, msg)
            n += 1
        report = {"ok": True, "messages": n}
    finally:
        for s in sinks:
            try:
                s.close()
            except Exception as exc:  # noqa: BLE001 - close the others, report it
                warnings.append(f"closing {type(s).__name__}: {exc}")
        report["warnings"] = warnings
        report["rerun"] = next((getattr(s, "destination", None) for s in sinks
                                if getattr(s, "destination", None)), None)
        print(json.dumps(report), file=out, flush=True)
    return 0


if __name__ == "__main__":
    # The runner owns the interrupt: this process finishes the files when the pipe closes.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    sys.exit(serve())
