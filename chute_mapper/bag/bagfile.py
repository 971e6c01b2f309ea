"""rosbag2-compatible MCAP bags, written and read without rosbag2 (which is not on PyPI).

A bag is a directory: ``metadata.yaml`` (rosbag2 version 9, written when the bag is closed) and one
``.mcap`` file with the ``ros2`` profile, ``ros2msg`` schemas holding the full definition text, ``cdr``
messages, and channel metadata ``offered_qos_profiles`` and ``topic_type_hash``. A ``rosbag2`` metadata
record at the end holds the same bag information. Messages are written already serialised (CDR bytes, as
rclpy hands them to a raw subscription), so recording never decodes anything.

Reading goes through ``rosbags`` (pure Python), which decodes from the definitions embedded in the bag.
``recover`` rewrites the readable part of a torn recording (a killed recorder) as a valid bag.
"""

from __future__ import annotations

import os
import struct
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from chute_mapper.bag.msgdefs import definition
from sim_node.errors import InputError

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9


class BagError(InputError):
    """A bag cannot be opened, read, or written; the message names the bag and what is wrong."""


def qos_profile(reliability="reliable", durability="volatile", depth=10, history="keep_last") -> dict[str, Any]:
    """One offered QoS profile in rosbag2's v9 layout."""
    inf = {"sec": 2147483647, "nsec": 4294967295}
    return {
        "history": history,
        "depth": depth,
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(inf),
        "lifespan": dict(inf),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(inf),
        "avoid_ros_namespace_conventions": False,
    }


@dataclass
class _Topic:
    name: str
    type_name: str
    qos: dict
    type_hash: str
    channel_id: int
    count: int = 0


class BagWriter:
    """Write a bag directory. Call ``flush()`` periodically (a killed writer loses only the open chunk)."""

    def __init__(self, path: str | Path, chunk_size: int = 768 * 1024, compression: str = "zstd"):
        self.path = Path(path)
        if self.path.exists() and any(self.path.iterdir()):
            raise BagError(f"bag directory {self.path} exists and is not empty")
        self.path.mkdir(parents=True, exist_ok=True)
        self.file = self.path / f"{self.path.name}_0.mcap"
        self._fh = open(self.file, "wb")
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        self._w = Writer(self._fh, chunk_size=chunk_size, compression=comp)
        self._w.start(profile="ros2", library="chute_mapper")
        self._schemas: dict[str, int] = {}
        self.topics: dict[str, _Topic] = {}
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.closed = False

    def add_topic(self, name: str, type_name: str, qos: dict | None = None, text: str | None = None,
                  type_hash: str | None = None) -> None:
        if name in self.topics:
            return
        if text is None or type_hash is None:
            d = definition(type_name)
            text, type_hash, type_name = d.text, d.type_hash, d.type_name
        if type_name not in self._schemas:
            self._schemas[type_name] = self._w.register_schema(type_name, "ros2msg", text.encode())
        qos = qos or qos_profile()
        cid = self._w.register_channel(
            name,
            "cdr",
            self._schemas[type_name],
            {"offered_qos_profiles": yaml.safe_dump([qos], sort_keys=False), "topic_type_hash": type_hash},
        )
        self.topics[name] = _Topic(name, type_name, qos, type_hash, cid)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        t = self.topics.get(topic)
        if t is None:
            raise BagError(f"{self.path}: topic {topic} was not added before writing")
        log_time_ns = int(log_time_ns)
        publish = publish_time_ns if publish_time_ns is not None else log_time_ns
        self._w.add_message(t.channel_id, log_time_ns, bytes(data), int(publish), sequence=0)
        t.count += 1
        self.start_ns = log_time_ns if self.start_ns is None else min(self.start_ns, log_time_ns)
        self.end_ns = log_time_ns if self.end_ns is None else max(self.end_ns, log_time_ns)

    def flush(self) -> None:
        self._w.flush()
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def bag_info(self, custom_data: dict[str, str] | None = None) -> dict[str, Any]:
        start = self.start_ns or 0
        duration = (self.end_ns - self.start_ns) if self.start_ns is not None else 0
        count = sum(t.count for t in self.topics.values())
        return {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "relative_file_paths": [self.file.name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.type_name,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": [t.qos],
                        "type_description_hash": t.type_hash,
                    },
                    "message_count": t.count,
                }
                for t in self.topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": self.file.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": dict(custom_data) if custom_data else None,
            "ros_distro": ROS_DISTRO,
        }

    def close(self, custom_data: dict[str, str] | None = None) -> Path:
        if self.closed:
            return self.path
        info = self.bag_info(custom_data)
        self._w.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(info, sort_keys=False)})
        self._w.finish()
        self._fh.close()
        tmp = self.path / ".metadata.yaml.tmp"
        tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
        os.replace(tmp, self.path / "metadata.yaml")
        self.closed = True
        return self.path


# ---------------------------------------------------------------------------------------------- reading
@dataclass
class TopicInfo:
    name: str
    type_name: str
    count: int


@dataclass
class BagInfo:
    path: Path
    topics: list[TopicInfo]
    start_ns: int
    end_ns: int
    message_count: int
    custom_data: dict = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9


def _mcap_file(path: Path) -> Path:
    if path.is_file() and path.suffix == ".mcap":
        return path
    if path.is_dir():
        files = sorted(path.glob("*.mcap"))
        if len(files) == 1:
            return files[0]
        if not files:
            raise BagError(f"{path}: no .mcap file in the bag directory")
        raise BagError(f"{path}: {len(files)} .mcap files; split bags are not supported")
    raise BagError(f"{path}: no such bag (a bag directory or an .mcap file)")


def read_metadata(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if path.is_file() and (path.parent / "metadata.yaml").is_file():
        raise BagError(f"{path}: is a file of a bag; pass the bag directory {path.parent}")
    if not path.is_dir():
        raise BagError(f"{path}: no such bag directory")
    mf = path / "metadata.yaml"
    if not mf.is_file():
        raise BagError(f"{path}: metadata.yaml is missing "
                       f"(the recording was not closed; try `chute-mapper bag recover {path}`)")
    try:
        data = yaml.safe_load(mf.read_text())
        info = data["rosbag2_bagfile_information"]
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagError(f"{mf}: not rosbag2 metadata ({exc})") from None
    if info.get("version") not in (8, 9):
        raise BagError(f"{mf}: metadata version {info.get('version')}, expected 9")
    return info


def info(path: str | Path) -> BagInfo:
    path = Path(path)
    meta = read_metadata(path)
    f = _mcap_file(path)
    try:
        with open(f, "rb") as fh:
            summary = make_reader(fh).get_summary()
    except (McapError, struct.error, OSError, ValueError) as exc:
        raise BagError(f"{f}: cannot read the MCAP summary ({type(exc).__name__}: {exc})") from None
    if summary is None or summary.statistics is None:
        raise BagError(f"{f}: the MCAP file has no summary (it was not closed)")
    counts = summary.statistics.channel_message_counts
    topics = []
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        topics.append(TopicInfo(ch.topic, schema.name if schema else "?", int(counts.get(cid, 0))))
    st = summary.statistics
    return BagInfo(path, sorted(topics, key=lambda t: t.name), int(st.message_start_time), int(st.message_end_time),
                   int(st.message_count), meta.get("custom_data") or {})


def messages(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, str, int, Any]]:
    """(topic, type name, log time ns, decoded message) in log-time order, decoded by rosbags."""
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import ConnectionExtRosbag2  # noqa: F401 - import check for a useful error

    path = Path(path)
    read_metadata(path)
    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises several types; all mean "unreadable"
        raise BagError(f"{path}: cannot open with rosbags ({type(exc).__name__}: {exc})") from None
    try:
        wanted = set(topics) if topics is not None else None
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for conn, t, raw in reader.messages(connections=conns):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:  # noqa: BLE001
                where = f"a {conn.msgtype} message on {conn.topic} at {t}"
                raise BagError(f"{path}: {where} does not decode ({exc})") from None
            yield conn.topic, conn.msgtype, t, msg
    finally:
        reader.close()


# ---------------------------------------------------------------------------------------------- recovery
@dataclass
class RecoveryReport:
    source: Path
    output: Path
    messages: int
    per_topic: dict[str, int]
    stopped_at: str  # why reading stopped: "end of file" or the error at the tear
    last_log_time_ns: int


def recover(path: str | Path, out: str | Path | None = None) -> RecoveryReport:
    """Rewrite every complete record of a torn (or intact) recording as a new, valid bag directory."""
    path = Path(path)
    f = _mcap_file(path)
    out = Path(out) if out is not None else path.with_name(path.name + "_recovered")
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    msgs: list[Message] = []
    stopped = "end of file"
    with open(f, "rb") as fh:
        try:
            for rec in StreamReader(fh, skip_magic=False, emit_chunks=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    msgs.append(rec)
        except Exception as exc:  # noqa: BLE001 - a tear shows as EndOfFile, struct.error, CRC or zstd errors
            stopped = f"{type(exc).__name__}: {exc}".strip()
    if not msgs:
        raise BagError(f"{f}: no complete message could be recovered ({stopped})")
    w = BagWriter(out)
    per_topic: dict[str, int] = defaultdict(int)
    for ch in channels.values():
        sc = schemas.get(ch.schema_id)
        if sc is None:
            continue
        qos_list = yaml.safe_load(ch.metadata.get("offered_qos_profiles", "")) or [qos_profile()]
        w.add_topic(ch.topic, sc.name, qos_list[0], sc.data.decode(), ch.metadata.get("topic_type_hash", ""))
    for m in sorted(msgs, key=lambda m: m.log_time):
        ch = channels.get(m.channel_id)
        if ch is None or ch.topic not in w.topics:
            continue
        w.write(ch.topic, m.data, m.log_time, m.publish_time)
        per_topic[ch.topic] += 1
    custom = {}
    try:
        custom = read_metadata(path).get("custom_data") or {}
    except BagError:
        pass
    custom = {**custom, "recovered_from": str(path), "recovery_stopped_at": stopped[:200]}
    w.close(custom)
    return RecoveryReport(path, out, sum(per_topic.values()), dict(per_topic), stopped, max(m.log_time for m in msgs))
