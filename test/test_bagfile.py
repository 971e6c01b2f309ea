import array
import os
import shutil

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Int32MultiArray, MultiArrayDimension, String

from chute_mapper.bag.bagfile import BagError, BagWriter, info, messages, read_metadata, recover
from chute_mapper.bag.msgdefs import MessageDefinitionError, definition


def _table(i, n=50):
    m = Int32MultiArray()
    m.layout.dim = [
        MultiArrayDimension(label="field:step,x", size=2, stride=2 * n),
        MultiArrayDimension(label="destination", size=n, stride=n),
    ]
    m.data = array.array("i", np.concatenate([np.full(n, i), np.arange(n) * i]).astype(np.int32).tobytes())
    return m


def _write(path, n_msgs, flush_every=None, close=True):
    w = BagWriter(path, chunk_size=4096)
    w.add_topic("/t", "std_msgs/msg/Int32MultiArray")
    w.add_topic("/s", "std_msgs/msg/String")
    for i in range(n_msgs):
        w.write("/t", serialize_message(_table(i)), 1_000_000_000 * i)
        if i % 10 == 0:
            w.write("/s", serialize_message(String(data=f"hello {i}")), 1_000_000_000 * i + 1)
        if flush_every and i % flush_every == flush_every - 1:
            w.flush()
    if close:
        w.close({"purpose": "test"})
    return w


def test_written_bags_read_back_with_rosbags(tmp_path):
    _write(tmp_path / "bag", 100)
    got = [(t, m) for t, _, _, m in messages(tmp_path / "bag")]
    tables = [m for t, m in got if t == "/t"]
    assert len(tables) == 100 and sum(t == "/s" for t, _ in got) == 10
    for i, m in enumerate(tables):  # compare decoded content, never bytes
        assert m.layout.dim[0].label == "field:step,x"
        np.testing.assert_array_equal(np.asarray(m.data)[50:], np.arange(50) * i)
    meta = read_metadata(tmp_path / "bag")
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap" and meta["ros_distro"] == "jazzy"
    assert meta["custom_data"] == {"purpose": "test"}
    tops = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert tops["/t"]["message_count"] == 100
    assert tops["/t"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    i = info(tmp_path / "bag")
    assert {t.name: t.count for t in i.topics} == {"/t": 100, "/s": 10}
    assert i.duration_s == pytest.approx(99, abs=1e-6)


def test_schemas_are_the_full_definition_with_dependencies():
    d = definition("std_msgs/msg/Int32MultiArray")
    assert "MSG: std_msgs/MultiArrayLayout" in d.text and "MSG: std_msgs/MultiArrayDimension" in d.text
    assert ("=" * 80) in d.text
    assert d.type_hash.startswith("RIHS01_")
    with pytest.raises(MessageDefinitionError, match="no Nope.msg"):
        definition("std_msgs/msg/Nope")
    with pytest.raises(MessageDefinitionError, match="not a message type name"):
        definition("Nope")


def test_a_torn_recording_is_recovered_up_to_its_last_flush(tmp_path):
    w = _write(tmp_path / "live", 60, flush_every=20, close=False)
    # what a SIGKILL leaves: the file as flushed so far, no summary, no metadata.yaml
    torn = tmp_path / "torn"
    torn.mkdir()
    shutil.copyfile(w.file, torn / "torn_0.mcap")
    with pytest.raises(BagError, match="metadata.yaml is missing"):
        info(torn)
    rep = recover(torn)
    assert rep.per_topic["/t"] == 60  # every message before the last flush survives
    assert info(rep.output).message_count == rep.messages
    assert len(list(messages(rep.output))) == rep.messages


@pytest.mark.parametrize("fraction", [0.15, 0.3, 0.5, 0.7, 0.9, 0.99])
def test_recovery_from_a_file_cut_anywhere(tmp_path, fraction):
    _write(tmp_path / "bag", 200)
    f = next((tmp_path / "bag").glob("*.mcap"))
    data = f.read_bytes()
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "cut_0.mcap").write_bytes(data[: int(len(data) * fraction)])
    try:
        rep = recover(cut)
    except BagError as exc:
        assert "no complete message" in str(exc)
        return
    n = len(list(messages(rep.output)))
    assert 0 < n == rep.messages <= 220


@pytest.mark.parametrize(
    "content, match",
    [(os.urandom(300), "cannot read"), (b"", "cannot read"), (b"\x89MCAP0\r\n" + os.urandom(100), "cannot read")],
)
def test_bad_files_are_named_errors(tmp_path, content, match):
    bag = tmp_path / "bad"
    bag.mkdir()
    (bag / "bad_0.mcap").write_bytes(content)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    with pytest.raises(BagError, match=match) as exc:
        info(bag)
    assert "bad_0.mcap" in str(exc.value)
    with pytest.raises(BagError, match="no complete message"):
        recover(bag, tmp_path / "out")


def test_writer_refuses_a_non_empty_directory_and_unknown_topics(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "keep.txt").write_text("mine")
    with pytest.raises(BagError, match="not empty"):
        BagWriter(tmp_path / "x")
    w = BagWriter(tmp_path / "y")
    with pytest.raises(BagError, match="not added"):
        w.write("/nope", b"", 0)
    w.close()
    with pytest.raises(BagError, match="no such bag"):
        info(tmp_path / "z")
    with pytest.raises(BagError, match=f"pass the bag directory {tmp_path / 'y'}"):
        info(next((tmp_path / "y").glob("*.mcap")))
