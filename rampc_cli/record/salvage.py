"""Damaged runs: read what is readable, or say clearly that nothing is.

:func:`read_log` is :func:`rampc_cli.record.mcap_read.read_mcap` with a safety net. When
the fast reader fails, or reports an unfinished file, the file is parsed again here record
by record, tolerantly: a chunk that does not decompress or fails its CRC is skipped, a
message that is not a JSON object is skipped, and after damage to the record framing the
parser re-synchronises on the next chunk that decompresses and passes its CRC. The result
carries ``note``: ``None`` for a sound file, ``"recovered: N messages up to t = … s"`` or
``"log unreadable: …"`` otherwise.

:func:`load_json_object` reads ``manifest.json`` / ``metrics.json`` / ``sweep.json``:
a dict or :class:`DamagedFile` naming the file and what is wrong with it.
"""

from __future__ import annotations

import json
import stat
import struct
import zlib
from pathlib import Path

import yaml

from rampc_cli.record.mcap_read import FOXGLOVE_VIEW, RunLog, read_mcap

MAGIC = b"\x89MCAP0\r\n"
OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_METADATA, OP_FOOTER = 0x04, 0x05, 0x06, 0x0C, 0x02
MAX_JSON_BYTES = 50_000_000  # a manifest is ~2 kB, a sweep file of 100 000 points ~50 MB


class DamagedFile(ValueError):
    """A run's or sweep's JSON file that cannot be used; the message names it."""


def load_json_object(path: Path | str, what: str | None = None) -> dict:
    """The JSON object in ``path``; :class:`DamagedFile` if it is missing, too large, not
    UTF-8, not JSON or not an object."""
    path = Path(path)
    what = what or path.name
    try:
        if not stat.S_ISREG(path.stat().st_mode):
            raise DamagedFile(f"{path}: {what} is not a regular file")
        if path.stat().st_size > MAX_JSON_BYTES:
            raise DamagedFile(f"{path}: {what} is larger than {MAX_JSON_BYTES // 10**6} MB")
        data = json.loads(path.read_bytes().decode("utf-8"))
    except DamagedFile:
        raise
    except FileNotFoundError:
        raise DamagedFile(f"{path}: {what} is missing") from None
    except OSError as exc:
        raise DamagedFile(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise DamagedFile(f"{path}: {what} is damaged (not UTF-8 text at byte {exc.start})") from None
    except (ValueError, RecursionError) as exc:
        raise DamagedFile(f"{path}: {what} is damaged (not valid JSON: {str(exc)[:80]})") from None
    if not isinstance(data, dict):
        raise DamagedFile(f"{path}: {what} is damaged (a JSON {type(data).__name__}, not an object)")
    return data


def try_json_object(path: Path | str) -> tuple[dict, str | None]:
    """``(object, None)``, or ``({}, why)`` for a missing or damaged file."""
    try:
        return load_json_object(path), None
    except DamagedFile as exc:
        return {}, str(exc)


# --------------------------------------------------------------------------- the log


def read_log(path: Path | str, decode_all: bool = True) -> RunLog:
    """The run's log, salvaged if need be; ``log.note`` says what happened (None: sound).
    ``decode_all``: decode every topic now (a reader that decodes lazily would otherwise
    meet a damaged payload only when the topic is used), salvaging on failure."""
    path = Path(path)
    log, error = None, None
    try:
        unreadable = None if stat.S_ISREG(path.stat().st_mode) else f"{path.name} is not a regular file"
    except OSError as exc:
        unreadable = exc.strerror or str(exc)
    if unreadable:  # a FIFO would hang the reader
        log = RunLog(path, recovered=True)
        _scenario_fallback(log, path.parent)
        log.note = f"log unreadable: {unreadable}"
        return log
    try:
        log = read_mcap(path)
        if decode_all and not log.recovered:
            for topic in list(log.messages):
                log.messages[topic]  # noqa: B018 - decodes a lazily decoded topic
    except Exception as exc:  # noqa: BLE001 - any decoding error: salvage below
        log, error = None, f"{type(exc).__name__}: {str(exc)[:100]}"
    if log is None or log.recovered:  # only chunks that pass their CRC are trusted
        log, why = salvage(path)
        why = why or error
    _sanitize(log, messages=log.recovered)  # a sound file's messages are left to the fast reader
    _scenario_fallback(log, path.parent)
    n = _count(log)
    if not log.recovered:
        log.note = None
    elif n == 0:
        log.note = f"log unreadable: no message could be read from {path.name}" + (f" ({why})" if why else "")
    else:
        t_end = max((ts[-1] for ts in log.times.values() if ts), default=0.0)
        log.note = f"recovered: {n} messages up to t = {t_end:.3f} s" + (f" ({why})" if why else "")
    return log


def _count(log: RunLog) -> int:
    return sum(len(v) for v in log.messages.values())


def _sanitize(log: RunLog, messages: bool = True) -> None:
    """Drop what a damaged file may leave that readers cannot use: messages that are not
    JSON objects (if ``messages``), metadata whose JSON does not parse."""
    for topic in list(log.messages) if messages else ():
        msgs, times = log.messages[topic], log.times.get(topic, [])
        keep = [i for i, m in enumerate(msgs) if isinstance(m, dict)]
        if len(keep) != len(msgs) or len(times) != len(msgs):
            log.messages[topic] = [msgs[i] for i in keep if i < len(times)]
            log.times[topic] = [times[i] for i in keep if i < len(times)]
        if not log.messages[topic]:
            del log.messages[topic]
            log.times.pop(topic, None)
    for name in list(log.metadata):
        md = log.metadata[name]
        if "json" in md:
            try:
                if not isinstance(json.loads(md["json"]), dict):
                    raise ValueError
            except (ValueError, TypeError, RecursionError):
                del log.metadata[name]


def _scenario_fallback(log: RunLog, run_dir: Path) -> None:
    """A log without a readable ``scenario`` metadata record takes the run's scenario.yaml."""
    if "scenario" in log.metadata:
        return
    try:
        data = yaml.safe_load((run_dir / "scenario.yaml").read_text(encoding="utf-8"))
        if isinstance(data, dict):
            log.metadata["scenario"] = {"json": json.dumps(data)}
    except (OSError, UnicodeDecodeError, yaml.YAMLError, TypeError, ValueError, RecursionError):
        pass


class _Buf:
    """Little-endian MCAP primitives over bytes; every read checks the bounds."""

    def __init__(self, data: bytes, pos: int = 0, end: int | None = None):
        self.data, self.pos, self.end = data, pos, len(data) if end is None else end

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > self.end:
            raise ValueError("record runs past its end")
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def u16(self) -> int:
        return struct.unpack("<H", self.take(2))[0]

    def u32(self) -> int:
        return struct.unpack("<I", self.take(4))[0]

    def u64(self) -> int:
        return struct.unpack("<Q", self.take(8))[0]

    def string(self) -> str:
        return self.take(self.u32()).decode("utf-8")

    def str_map(self) -> dict[str, str]:
        size = self.u32()
        sub = _Buf(self.data, self.pos, self.pos + size)
        if sub.end > self.end:
            raise ValueError("map runs past its record")
        out = {}
        while sub.pos < sub.end:
            k = sub.string()
            out[k] = sub.string()
        self.pos = sub.end
        return out


class _Salvage:
    def __init__(self):
        self.channels: dict[int, str] = {}
        self.messages: list[tuple[int, int, bytes]] = []  # (channel id, log time ns, data)
        self.metadata: dict[str, dict] = {}
        self.skipped = 0

    def record(self, op: int, body: _Buf, nested: bool) -> None:
        if op == OP_CHANNEL:
            cid = body.u16()
            body.u16()
            self.channels.setdefault(cid, body.string())
        elif op == OP_MESSAGE:
            cid = body.u16()
            body.u32()
            log_time = body.u64()
            body.u64()
            self.messages.append((cid, log_time, body.take(body.end - body.pos)))
        elif op == OP_METADATA and not nested:
            name = body.string()
            self.metadata[name] = body.str_map()
        elif op == OP_CHUNK and not nested:
            self.chunk(body)

    def chunk(self, body: _Buf) -> None:
        body.u64(), body.u64()
        size, crc = body.u64(), body.u32()
        compression = body.string()
        data = body.take(body.u64())
        if size > 1 << 31:
            raise ValueError("implausible chunk size")
        if compression == "zstd":
            import zstandard

            raw = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        elif compression == "lz4":
            import lz4.frame

            raw = lz4.frame.decompress(data)
        elif compression == "":
            raw = data
        else:
            raise ValueError(f"unknown compression {compression!r}")
        if len(raw) != size or (crc and zlib.crc32(raw) != crc):
            raise ValueError("chunk fails its CRC")
        inner = _Buf(raw)
        found = []
        while inner.pos < inner.end:  # parse all first: a damaged chunk adds nothing
            op, length = inner.take(1)[0], inner.u64()
            found.append((op, _Buf(raw, inner.pos, inner.pos + length)))
            inner.take(length)
        for op, rec in found:
            self.record(op, rec, nested=True)


def salvage(path: Path | str) -> tuple[RunLog, str | None]:
    """Every record that can be read from a damaged MCAP file, and why the rest could not."""
    path = Path(path)
    log = RunLog(path, recovered=True)
    try:
        data = path.read_bytes()
    except OSError as exc:
        return log, f"cannot read: {exc.strerror or exc}"
    s, why = _Salvage(), None
    pos = len(MAGIC) if data.startswith(MAGIC) else 0
    if pos == 0:
        why = "not an MCAP file (bad magic)"
    while pos + 9 <= len(data):
        op, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        end = pos + 9 + length
        if op == OP_FOOTER or data[pos:pos + 8] == MAGIC:
            break
        try:
            if end > len(data) or op == 0 or op > 0x10:
                raise ValueError("damaged record framing")
            s.record(op, _Buf(data, pos + 9, end), nested=False)
            pos = end
        except Exception as exc:  # noqa: BLE001 - damage of any kind: skip it, resynchronise
            framed = end <= len(data) and (end == len(data) or 0 < data[end] <= 0x10)
            if framed and op in (OP_CHUNK, OP_MESSAGE, OP_CHANNEL, OP_METADATA):
                s.skipped += 1
                why = why or f"damaged from byte {pos}: {str(exc)[:60]}"
                pos = end
                continue
            before, at = len(s.messages), pos
            pos = _resync(data, pos + 1, s)
            if end > len(data) and len(s.messages) == before:  # nothing readable after it
                why = why or f"the file ends inside a record at byte {at} (a killed writer or a cut file)"
            else:
                s.skipped += 1
                why = why or f"damaged from byte {at}: {str(exc)[:60]}"
    if pos + 9 > len(data) and pos < len(data):
        why = why or f"truncated at byte {len(data)}"
    for cid, t_ns, raw in s.messages:
        topic = s.channels.get(cid)
        if topic and topic.startswith(FOXGLOVE_VIEW):
            continue
        try:
            msg = json.loads(raw) if topic else None
        except (ValueError, RecursionError):
            msg = None
        if not isinstance(msg, dict):
            s.skipped += 1
            continue
        log.messages.setdefault(topic, []).append(msg)
        log.times.setdefault(topic, []).append(t_ns / 1e9)
    log.metadata.update(s.metadata)
    if s.skipped:
        why = (why + "; " if why else "") + f"{s.skipped} damaged record(s) skipped"
    return log, why


def _resync(data: bytes, start: int, s: _Salvage) -> int:
    """Position of the next chunk that parses (decompresses, passes its CRC), after
    recording it; the end of the data if there is none."""
    i = data.find(bytes([OP_CHUNK]), start)
    while 0 <= i and i + 9 <= len(data):
        length = struct.unpack_from("<Q", data, i + 1)[0]
        if i + 9 + length <= len(data) and length >= 36:
            try:
                s.chunk(_Buf(data, i + 9, i + 9 + length))
                return i + 9 + length
            except Exception:  # noqa: BLE001, S112 - not a chunk start: keep looking
                pass
        i = data.find(bytes([OP_CHUNK]), i + 1)
    return len(data)


# --------------------------------------------------------------------------- repair


def repair_run(run_dir: Path, log: RunLog, metrics: dict, manifest_problem: str | None,
               metrics_problem: str | None) -> list[str]:
    """``rampc show --repair``: rebuild a missing or damaged ``metrics.json`` (from the log)
    and a damaged ``manifest.json`` (what the log can tell: status ``unknown``), keeping the
    damaged originals as ``*.damaged``. Returns one line per action."""
    from rampc_cli.record.rundir import RunDir, utc_now

    rd, done = RunDir(run_dir), []
    if metrics_problem:
        if metrics:
            _keep_damaged(rd.metrics_path)
            rd.write_json(rd.metrics_path, metrics)
            done.append(f"metrics.json rebuilt from the log ({len(metrics)} metrics)")
        else:
            done.append("metrics.json not rebuilt: the log gives no metrics")
    if manifest_problem:
        kept = _keep_damaged(rd.manifest_path)
        scn = log.scenario
        rd.write_json(rd.manifest_path, {
            "status": "unknown", "run_id": rd.run_id, "scenario": scn.get("name"),
            "created": None, "ended": None, "error": None, "rebuilt": utc_now(),
            "note": "rebuilt by `rampc show --repair` from log.mcap; the run's status is not known"
                    + (f"; the damaged original is {kept.name}" if kept else ""),
            "log": log.note or "sound"})
        done.append("manifest.json rebuilt (status unknown)" + (f"; the original is {kept.name}" if kept else ""))
    return done or ["nothing to repair"]


def _keep_damaged(path: Path) -> Path | None:
    if not path.exists():
        return None
    target = path.with_name(path.name + ".damaged")
    path.replace(target)
    return target
