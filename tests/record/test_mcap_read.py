"""The bulk MCAP reader against the ``mcap`` library's reader (independent truth)."""

import numpy as np
import pytest
import yaml

from conftest import SCENARIOS
from rampc_cli.analysis.metrics import compute_metrics
from rampc_cli.record.mcap_read import TopicMessages, read_mcap, read_mcap_reference
from rampc_cli.record.mcap_sink import McapSink
from rampc_cli.record.sink import RunMeta
from rampc_cli.runner import execute
from rampc_cli.scenario import Scenario


@pytest.fixture(scope="module")
def mcap_path(tmp_path_factory):
    data = yaml.safe_load((SCENARIOS / "aircraft_nmpc.yaml").read_text())
    scn = Scenario.model_validate({**data, "duration": 6.0})
    out = execute(scn, tmp_path_factory.mktemp("rb"), rerun="off")
    assert out.status == "completed", out.error
    return out.run_dir.mcap


def same(a, b):
    assert sorted(a.messages) == sorted(b.messages)
    for topic in b.messages:
        assert a.messages[topic] == b.messages[topic], topic
        assert a.times[topic] == b.times[topic], topic
    assert a.metadata == b.metadata
    assert a.recovered == b.recovered


def test_bulk_reader_equals_the_mcap_library_and_gives_the_same_metrics(mcap_path):
    a, b = read_mcap(mcap_path), read_mcap_reference(mcap_path)
    same(a, b)
    assert not a.recovered and len(a.messages["/plant/u"]) == 60
    assert a.scenario["name"] == "aircraft_nmpc" and a.signals
    assert compute_metrics(read_mcap(mcap_path)) == compute_metrics(read_mcap_reference(mcap_path))


def chunky(path, compression):
    """An MCAP written by the real sink with a chunk per message (flush after each)."""
    sink = McapSink(path, flush_interval=0.0, compression=compression)
    sink.open(RunMeta("r1", "chunky", path.parent, {"name": "chunky"}))
    for k in range(40):
        sink.write("/a", 0.1 * k, k, {"v": [k, float("nan"), 1e-300 * k], "s": f"é{k}"})
        if k % 3 == 0:
            sink.write("/b", 0.1 * k + 0.05, k, {"m": [[k, 2.5], [3.0, -k]]})
    sink.close()
    return path


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_chunked_files_and_every_truncation_read_as_the_library_reads_them(tmp_path, compression):
    """A killed writer's file (cut anywhere: inside a chunk, between chunks, inside the
    summary): both readers keep every complete record before the tear, say ``recovered``."""
    path = chunky(tmp_path / "full.mcap", compression)
    a = read_mcap(path)
    same(a, read_mcap_reference(path))
    assert len(a.messages["/a"]) == 40 and len(a.messages["/b"]) == 14 and not a.recovered
    assert a.messages["/a"][3] == {"t": pytest.approx(0.3), "step": 3, "v": [3, None, 3e-300], "s": "é3"}
    data = path.read_bytes()
    kept = []
    for keep in np.linspace(0.05, 0.995, 23):
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[: int(len(data) * keep)])
        a, b = read_mcap(cut), read_mcap_reference(cut)
        assert a.recovered and b.recovered
        same(a, b)
        kept.append(len(a.messages.get("/a", [])))
    assert kept == sorted(kept) and 0 < kept[len(kept) // 2] < 40 and kept[-1] == 40


def test_not_an_mcap_reads_as_empty_and_recovered(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"not an mcap file at all")
    log = read_mcap(p)
    assert log.recovered and not log.messages and not log.metadata


def test_topic_messages_decode_once_and_behave_like_a_dict():
    m = TopicMessages()
    m.add_raw("/a", [b'{"x": 1}', b'{"x": [1.5, null]}'])
    m["/b"] = [{"y": 2}]
    assert "/a" in m and "/c" not in m and len(m) == 2 and sorted(m) == ["/a", "/b"]
    first = m["/a"]
    assert first == [{"x": 1}, {"x": [1.5, None]}] and m["/a"] is first
    assert m.get("/c", []) == [] and dict(m) == {"/a": first, "/b": [{"y": 2}]}
    del m["/a"]
    with pytest.raises(KeyError):
        m["/a"]
    assert np.asarray([d["y"] for d in m["/b"]]).tolist() == [2]


@pytest.mark.parametrize("compression", ["none", "lz4"])
def test_a_chunk_changed_but_still_valid_json_is_never_read_as_sound(tmp_path, compression):
    """A flipped bit that leaves the JSON valid (a digit for another digit) is caught by the
    chunk's CRC: the fast reader says ``recovered`` and the salvaging reader drops that
    chunk, keeping the others; no changed value is ever read."""
    from rampc_cli.record.salvage import read_log

    path = chunky(tmp_path / "full.mcap", compression)
    data = bytearray(path.read_bytes())
    needle = b'"s":"\xc3\xa97"' if compression == "none" else b"\xc3\xa97"
    pos = data.find(needle)  # the literal text of message 7 (lz4 keeps it as a literal)
    assert pos > 0
    digit = pos + len(needle) - 1
    data[digit] ^= 0x01  # '7' -> '6': still valid JSON, another value
    path.write_bytes(bytes(data))
    fast = read_mcap(path)
    assert fast.recovered
    log = read_log(path)
    assert log.recovered and "recovered" in log.note
    values = [m["s"] for m in log.messages["/a"]]
    assert "é6" in values and values.count("é6") == 1  # message 6 itself; 7 is not read as 6
    assert "é7" not in values and 35 <= len(values) < 40
