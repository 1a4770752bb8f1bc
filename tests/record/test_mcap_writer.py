"""The lean MCAP writer writes the bytes of ``mcap``'s own Writer, record for record."""

import io
import random
import struct

import pytest
from mcap.reader import SeekingReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from rampc_cli.record.mcap_writer import LeanWriter


def write(cls, compression, chunk_size, flushes=()):
    """Three channels, messages of varied sizes with log times out of order (and one past
    u32), a flush at ``flushes`` (the sink's periodic flush), metadata; the whole file."""
    rng = random.Random(7)
    out = io.BytesIO()
    w = cls(out, compression=compression, chunk_size=chunk_size)
    w.start(profile="", library="rampc")
    w.add_metadata("scenario", {"json": "{}"})
    sid = w.register_schema(name="s", encoding=SchemaEncoding.JSONSchema, data=b"{}")
    cids = [w.register_channel(f"/c{i}", MessageEncoding.JSON, sid) for i in range(3)]
    for k in range(600):
        t = 10**9 + k * 100_000_000 + rng.choice([0, -3, 7]) * 1_000_000 + (2**33 if k > 500 else 0)
        data = b'{"v":' + str(rng.random()).encode() * rng.randint(1, 40) + b"}"
        w.add_message(cids[k % 3] if k % 7 else cids[0], log_time=t, data=data, publish_time=t + 1,
                      sequence=k)
        if k in flushes:
            w.flush()
    w.finish()
    return out.getvalue()


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4,
                                         CompressionType.NONE])
@pytest.mark.parametrize("chunk_size", [1, 4096, 1 << 20])
def test_the_lean_writer_writes_the_bytes_of_mcaps_writer(compression, chunk_size):
    lean = write(LeanWriter, compression, chunk_size, flushes=(10, 11, 300))
    assert LeanWriter(io.BytesIO())._lean  # it did take its own path
    assert lean == write(Writer, compression, chunk_size, flushes=(10, 11, 300))
    reader = SeekingReader(io.BytesIO(lean), validate_crcs=True)
    stats = reader.get_summary().statistics
    assert stats.message_count == 600 and stats.chunk_count >= 2
    got = [(m.sequence, m.log_time) for _, _, m in reader.iter_messages(log_time_order=False)]
    assert [s for s, _ in got] == list(range(600))


def test_a_bad_field_raises_before_the_chunk_changes():
    w = LeanWriter(io.BytesIO())
    w.start()
    sid = w.register_schema(name="s", encoding=SchemaEncoding.JSONSchema, data=b"{}")
    cid = w.register_channel("/c", MessageEncoding.JSON, sid)
    with pytest.raises(struct.error):
        w.add_message(cid, log_time=-1, data=b"{}", publish_time=0)
    w.add_message(cid, log_time=5, data=b"{}", publish_time=5)
    w.finish()
    stats = w._Writer__statistics
    assert (stats.message_count, stats.message_start_time) == (1, 5)
