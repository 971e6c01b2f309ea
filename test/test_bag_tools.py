"""The bag subcommands on bad input and damaged bags: unknown topics, sqlite3 bags, chunks that fail their CRC."""

import shutil
import struct
from collections import Counter
from dataclasses import fields, is_dataclass
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader, breakup_chunk
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from chute_mapper.bag.bagfile import BagError, BagWriter, info, messages, recover
from chute_mapper.bag.recorded import find_bags
from chute_mapper.cli import main
from test_bagfile import _table, _write

DEMO = Path(__file__).resolve().parents[1] / "bags" / "demo"


def _run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def _one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("chute-mapper: error: "), err
    return lines[0]


# ------------------------------------------------------------------------------------------------ echo
def test_echo_of_a_topic_the_bag_lacks_is_one_line_naming_the_bags_topics(capsys):
    rc, out, err = _run(capsys, "bag", "echo", str(DEMO), "--topic", "/floor/nope")
    assert rc == 2 and out == ""
    line = _one_error_line(err)
    assert "/floor/nope" in line and str(DEMO) in line
    assert "/floor/state" in line and "/clock" in line  # the topics the bag has


def test_echo_reads_a_relative_topic_name_from_the_root_namespace(capsys):
    rc, out, err = _run(capsys, "bag", "echo", str(DEMO), "--topic", "floor/state", "--count", "3")
    assert rc == 0, err
    heads = [ln for ln in out.splitlines() if ln.startswith("--- ")]
    assert len(heads) == 3 and all(h.startswith("--- /floor/state ") for h in heads)
    rc, out, err = _run(capsys, "bag", "echo", str(DEMO), "--topic", "floor/stat")
    assert rc == 2 and "no topic /floor/stat in the bag" in _one_error_line(err)


@pytest.mark.parametrize("option", ["--count", "--width"])
def test_echo_refuses_a_count_or_width_below_one(capsys, option):
    rc, out, err = _run(capsys, "bag", "echo", str(DEMO), "--topic", "/clock", option, "0")
    assert rc == 2 and f"{option} must be >= 1, got 0" in _one_error_line(err)


def test_messages_of_topics_a_bag_lacks_are_none_not_every_topic(tmp_path):
    _write(tmp_path / "bag", 20)
    assert list(messages(tmp_path / "bag", ["/nope"])) == []  # rosbags reads no connections as "all"
    assert {t for t, *_ in messages(tmp_path / "bag", ["s", "/nope"])} == {"/s"}
    with pytest.raises(BagError, match="no topic /nope in the bag; it has /s, /t"):
        list(messages(tmp_path / "bag", ["/nope"], strict=True))


# ------------------------------------------------------------------------------------------------ sqlite3
def _sqlite3_bag(path: Path, version: int) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    String_ = ts.types["std_msgs/msg/String"]
    with Writer(path, version=version, storage_plugin=StoragePlugin.SQLITE3) as w:
        a = w.add_connection("/floor/info", "std_msgs/msg/String", typestore=ts)
        b = w.add_connection("/notes", "std_msgs/msg/String", typestore=ts)
        for i in range(5):
            w.write(a, 1_000 + i, ts.serialize_cdr(String_(data=f"info {i}"), "std_msgs/msg/String"))
        w.write(b, 7_000, ts.serialize_cdr(String_(data="note"), "std_msgs/msg/String"))


@pytest.mark.parametrize("version", [8, 9])
def test_bag_info_reads_a_sqlite3_bag(tmp_path, capsys, version):
    bag = tmp_path / "sq"
    _sqlite3_bag(bag, version)
    assert any(bag.glob("*.db3")) and not any(bag.glob("*.mcap"))
    i = info(bag)
    assert {t.name: (t.type_name, t.count) for t in i.topics} == {
        "/floor/info": ("std_msgs/msg/String", 5), "/notes": ("std_msgs/msg/String", 1)}
    assert (i.message_count, i.start_ns, i.end_ns) == (6, 1_000, 7_000)
    rc, out, err = _run(capsys, "bag", "info", str(bag))
    assert rc == 0 and "/floor/info" in out and "messages   6" in out, err
    rc, out, err = _run(capsys, "bag", "echo", str(bag), "--topic", "notes")
    assert rc == 0 and "--- /notes" in out and "note" in out
    assert find_bags(tmp_path) == [bag]  # a folder of sqlite3 bags is found too


def test_a_damaged_sqlite3_bag_is_a_named_error(tmp_path, capsys):
    bag = tmp_path / "sq"
    _sqlite3_bag(bag, 9)
    db = next(bag.glob("*.db3"))
    db.write_bytes(b"not a database" * 100)
    rc, out, err = _run(capsys, "bag", "info", str(bag))
    assert rc == 2 and f"{db}: cannot read the sqlite3 database" in _one_error_line(err)
    rc, out, err = _run(capsys, "bag", "recover", str(bag))
    assert rc == 2 and "a sqlite3 bag; only MCAP recordings can be recovered" in _one_error_line(err)


# ------------------------------------------------------------------------------------------------ recover
def _plain(value):
    """A decoded message as nested tuples, to compare content (never bytes: rclpy leaves padding uninitialised)."""
    if is_dataclass(value):
        return tuple((f.name, _plain(getattr(value, f.name))) for f in fields(value))
    if isinstance(value, np.ndarray):
        return ("array", value.dtype.str, tuple(value.tolist()))
    if isinstance(value, (list, tuple)):
        return tuple(_plain(v) for v in value)
    return value


def _decoded(bag: Path) -> list:
    return [(topic, t, _plain(msg)) for topic, _, t, msg in messages(bag)]


def _chunks(f: Path) -> list[tuple[int, int, Chunk]]:
    """(start, end) of each chunk's compressed data, and the chunk."""
    out = []
    with open(f, "rb") as fh:
        for rec in StreamReader(fh, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                out.append((fh.tell() - len(rec.data), fh.tell(), rec))
    return out


def _chunk_messages(bag: Path, chunk: Chunk) -> list:
    """The decoded messages of one chunk of an intact bag."""
    from rosbags.highlevel import AnyReader

    f = next(bag.glob("*.mcap"))
    with open(f, "rb") as fh:
        summary = make_reader(fh).get_summary()
    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        out = []
        for m in breakup_chunk(chunk, validate_crc=True):
            if hasattr(m, "log_time"):
                topic = summary.channels[m.channel_id].topic
                out.append((topic, m.log_time, _plain(reader.deserialize(m.data, types[topic]))))
    return out


def _flip(f: Path, start: int, n: int = 64) -> None:
    data = bytearray(f.read_bytes())
    for i in range(start, start + n):
        data[i] ^= 0xFF
    f.write_bytes(data)


def _uncompressed_bag(path: Path) -> Path:
    w = BagWriter(path, chunk_size=8192, compression="none")
    w.add_topic("/t", "std_msgs/msg/Int32MultiArray")
    w.add_topic("/s", "std_msgs/msg/String")
    for i in range(120):
        w.write("/t", serialize_message(_table(i)), 1_000_000_000 * i)
        w.write("/s", serialize_message(String(data=f"hello {i}")), 1_000_000_000 * i + 1)
    w.close()
    return path


@pytest.mark.parametrize("source, where", [
    ("demo", 0.5), ("demo", 0.05), ("demo", 0.25),  # zstd: the flip breaks decompression, or only the CRC
    ("uncompressed", 0.5),  # no compression: only the CRC can tell
])
def test_recover_drops_exactly_the_chunk_whose_crc_fails(tmp_path, capsys, source, where):
    bag = tmp_path / "bag"
    if source == "demo":
        shutil.copytree(DEMO, bag)
    else:
        _uncompressed_bag(bag)
    f = next(bag.glob("*.mcap"))
    original = _decoded(bag)
    chunks = _chunks(f)
    assert len(chunks) >= 3
    start, end, bad = chunks[len(chunks) // 2]
    lost = _chunk_messages(bag, bad)
    assert lost
    _flip(f, start + int((end - start - 64) * where))

    rc, out, err = _run(capsys, "bag", "recover", str(bag), "--out", str(tmp_path / "rec"))
    assert rc == 0, err
    recovered = _decoded(tmp_path / "rec")
    assert Counter(recovered) == Counter(original) - Counter(lost)
    assert len(recovered) == len(original) - len(lost)
    assert f"{len(chunks)} read, {len(chunks)} checked by CRC, 1 dropped ({len(lost)} messages" in out
    assert f"recovered {len(recovered)} messages" in out
    assert info(tmp_path / "rec").custom_data["recovery_dropped_chunks"] == "1"


def test_recover_of_an_intact_bag_keeps_everything_and_checks_the_data_section_crc(tmp_path):
    _write(tmp_path / "bag", 50)
    rep = recover(tmp_path / "bag", tmp_path / "rec")
    assert rep.dropped == [] and rep.chunks > 1 and rep.unchecked_chunks == 0
    assert rep.data_crc == "match" and rep.stopped_at == "end of the data section"
    assert Counter(_decoded(tmp_path / "rec")) == Counter(_decoded(tmp_path / "bag"))


def test_recover_warns_when_the_data_section_crc_does_not_match(tmp_path):
    _write(tmp_path / "bag", 50)
    f = next((tmp_path / "bag").glob("*.mcap"))
    data = f.read_bytes()
    footer = len(data) - 8 - 29  # Footer: opcode, length, summary_start, summary_offset_start, summary_crc
    (summary_start,) = struct.unpack_from("<Q", data, footer + 9)
    _flip(f, summary_start - 4, 1)  # the data section CRC in DataEnd, just before the summary
    rep = recover(tmp_path / "bag", tmp_path / "rec")
    assert rep.data_crc == "mismatch" and rep.dropped == [] and rep.messages == 55
    assert any("data section CRC does not match" in ln for ln in rep.lines())


def test_recover_refuses_an_out_that_is_a_file_or_a_non_empty_directory(tmp_path, capsys):
    taken = tmp_path / "taken"
    taken.write_text("mine")
    rc, out, err = _run(capsys, "bag", "recover", str(DEMO), "--out", str(taken))
    assert rc == 2 and f"{taken} exists and is not a directory" in _one_error_line(err)
    assert taken.read_text() == "mine"
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("mine")
    rc, out, err = _run(capsys, "bag", "recover", str(DEMO), "--out", str(full))
    assert rc == 2 and f"bag directory {full} exists and is not empty" in _one_error_line(err)
    assert [p.name for p in full.iterdir()] == ["keep.txt"]


@pytest.mark.parametrize("where", [0.05, 0.5])  # rosbags sees a checksum mismatch, or a zstd error
def test_reading_a_damaged_chunk_is_one_line_that_points_to_recover(tmp_path, capsys, where):
    bag = tmp_path / "bag"
    shutil.copytree(DEMO, bag)
    start, end, _ = _chunks(next(bag.glob("*.mcap")))[1]
    _flip(next(bag.glob("*.mcap")), start + int((end - start - 64) * where))
    rc, out, err = _run(capsys, "bag", "echo", str(bag), "--topic", "/floor/state", "--count", "1000")
    line = _one_error_line(err)
    assert rc == 2 and f"{bag}: cannot read its messages" in line and f"bag recover {bag}" in line
