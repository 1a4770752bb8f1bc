"""The MCAP writer of the run's record: ``mcap``'s :class:`~mcap.writer.Writer` with a lean
``add_message`` that writes the very same bytes.

A run writes about 1 200 messages (12 topics × 100 steps); ``Writer.add_message`` spends
about 7 µs on each (a ``Message`` dataclass, then ten small writes and two seeks into the
chunk buffer): 8 ms a run, more than its metrics take. :class:`LeanWriter` packs the message
record in one ``struct`` call (and a chunk's message indexes in one each when ``Writer``
closes the chunk) and keeps the same chunk, its message index, its time bounds and the
file's statistics exactly as ``Writer`` does (its own code, ``mcap`` 1.6), so the
file is byte for byte the one ``Writer`` writes (tests/record/test_mcap_writer.py), and
chunks are still closed by ``Writer`` itself. With another ``mcap`` release than the
ones it was checked against (:data:`KNOWN_VERSIONS`), it is simply ``Writer``.
"""

from __future__ import annotations

import struct

import mcap
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

# opcode, record length, then the Message fields: channel_id u16, sequence u32,
# log_time u64, publish_time u64 (the MCAP spec's Message record), then the data
MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE = int(Opcode.MESSAGE)
_FIELDS = MESSAGE_HEAD.size - 9  # the record length counts what follows opcode and length
_INDEX_HEAD = "<BQHI"  # opcode, record length, channel_id u16, records length u32 (then u64 pairs)
KNOWN_VERSIONS = ("1.6.",)  # the mcap releases whose Writer internals it was checked against
_KNOWN = ("_Writer__statistics", "_Writer__chunk_builder", "_Writer__chunk_size",
          "_Writer__finalize_chunk")


class LeanMessageIndex(MessageIndex):
    """A chunk's message index for one channel, its record packed in one call (the bytes of
    ``MessageIndex.write``: its ``(log_time, offset)`` pairs as u64 after the header)."""

    def write(self, stream) -> None:
        n = len(self.records)
        stream.write(struct.pack(f"{_INDEX_HEAD}{2 * n}Q", Opcode.MESSAGE_INDEX, 6 + 16 * n,
                                 self.channel_id, 16 * n, *(v for rec in self.records for v in rec)))


class LeanWriter(Writer):
    """``Writer`` whose :meth:`add_message` is lean (the module docstring)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        cb = getattr(self, "_Writer__chunk_builder", None)
        self._lean = (str(getattr(mcap, "__version__", "")).startswith(KNOWN_VERSIONS)
                      and all(hasattr(self, a) for a in _KNOWN) and cb is not None
                      and all(hasattr(cb, a) for a in ("message_indices", "record_writer",
                                                       "num_messages", "message_start_time",
                                                       "message_end_time"))
                      and hasattr(cb.record_writer, "_buffer"))
        if self._lean:  # the objects Writer keeps for the file's life (a chunk resets in place)
            self._stats, self._cb = self._Writer__statistics, cb

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0):
        if not self._lean:
            return super().add_message(channel_id, log_time, data, publish_time, sequence)
        head = MESSAGE_HEAD.pack(_MESSAGE, _FIELDS + len(data), channel_id, sequence,
                                 log_time, publish_time)  # packed first: a bad field raises here
        stats = self._stats
        if stats.message_count == 0 or log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        cb = self._cb
        if cb.num_messages == 0 or log_time < cb.message_start_time:
            cb.message_start_time = log_time
        if log_time > cb.message_end_time:
            cb.message_end_time = log_time
        buf = cb.record_writer._buffer  # a fresh buffer after every chunk
        index = cb.message_indices.get(channel_id)
        if index is None:
            index = cb.message_indices[channel_id] = LeanMessageIndex(channel_id=channel_id,
                                                                           records=[])
        offset = buf.tell()
        index.records.append((log_time, offset))
        cb.num_messages += 1
        buf.write(head)
        buf.write(data)
        if offset + len(head) + len(data) > self._Writer__chunk_size:
            self._Writer__finalize_chunk()
