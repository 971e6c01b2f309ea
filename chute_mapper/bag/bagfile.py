"""rosbag2-compatible MCAP bags, written and read without rosbag2 (which is not on PyPI).

A bag is a directory: ``metadata.yaml`` (rosbag2 version 9, written when the bag is closed) and one
``.mcap`` file with the ``ros2`` profile, ``ros2msg`` schemas holding the full definition text, ``cdr``
messages, and channel metadata ``offered_qos_profiles`` and ``topic_type_hash``. A ``rosbag2`` metadata
record at the end holds the same bag information. Messages are written already serialised (CDR bytes, as
rclpy hands them to a raw subscription), so recording never decodes anything.

Reading goes through ``rosbags`` (pure Python), which decodes from the definitions embedded in the bag;
``info`` also reads rosbag2's sqlite3 bags. ``recover`` rewrites the readable part of a torn recording (a
killed recorder) as a valid bag, keeping only chunks whose CRC matches.
"""

from __future__ import annotations

import datetime as dt
import os
import struct
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Message, MessageIndex, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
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


def check_new_bag_dir(path: Path) -> None:
    """A bag is written into a new or empty directory; anything else there is refused, never overwritten."""
    if path.exists() and not path.is_dir():
        raise BagError(f"{path} exists and is not a directory; give a new bag directory")
    if path.is_dir() and any(path.iterdir()):
        raise BagError(f"bag directory {path} exists and is not empty")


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
        check_new_bag_dir(self.path)
        self.file = self.path / f"{self.path.name}_0.mcap"
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.file, "wb")
        except OSError as exc:
            raise BagError(f"{self.path}: cannot create the bag ({exc.strerror or exc})") from None
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        # chunk CRCs (the default) and the data section CRC let `recover` tell damaged data from good
        self._w = Writer(self._fh, chunk_size=chunk_size, compression=comp, enable_data_crcs=True)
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
        if not files and any(path.glob("*.db3*")):
            raise BagError(f"{path}: a sqlite3 bag; only MCAP recordings can be recovered")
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
    version = info.get("version")
    if not isinstance(version, int) or not 1 <= version <= METADATA_VERSION:
        raise BagError(f"{mf}: metadata version {version!r}; versions 1 to {METADATA_VERSION} can be read")
    return info


def info(path: str | Path) -> BagInfo:
    """What a bag holds, counted from its data (the MCAP summary, or the sqlite3 database), not its metadata."""
    path = Path(path)
    meta = read_metadata(path)
    storage = meta.get("storage_identifier") or "mcap"
    if storage == "mcap":
        topics, start, end, count = _mcap_contents(_mcap_file(path))
    elif storage == "sqlite3":
        topics, start, end, count = _sqlite3_contents(path, meta)
    else:
        raise BagError(f"{path / 'metadata.yaml'}: storage {storage!r}; mcap and sqlite3 bags can be read")
    return BagInfo(path, sorted(topics, key=lambda t: t.name), start, end, count, meta.get("custom_data") or {})


def _mcap_contents(f: Path) -> tuple[list[TopicInfo], int, int, int]:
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
    return topics, int(st.message_start_time), int(st.message_end_time), int(st.message_count)


def _sqlite3_contents(path: Path, meta: dict) -> tuple[list[TopicInfo], int, int, int]:
    """Topics and counts as rosbags' sqlite3 storage reader counts them in the bag's database files."""
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

    if (meta.get("compression_mode") or "").lower() == "file":
        raise BagError(f"{path}: a file-compressed sqlite3 bag; decompress it first (rosbags-convert)")
    counts: dict[tuple[str, str], int] = defaultdict(int)
    start, end, total = None, None, 0
    names = meta.get("relative_file_paths") or []
    if not names:
        raise BagError(f"{path / 'metadata.yaml'}: relative_file_paths lists no database file")
    for name in names:
        f = path / Path(name).name
        if not f.is_file():
            raise BagError(f"{path}: {f.name} (in metadata.yaml) is missing")
        db = Sqlite3Reader(f)
        try:
            db.open()
        except Exception as exc:  # noqa: BLE001 - rosbags and apsw raise several types; all mean "unreadable"
            raise BagError(f"{f}: cannot read the sqlite3 database ({type(exc).__name__}: {exc})") from None
        try:
            for c in db.connections:
                counts[(c.topic, c.msgtype)] += c.msgcount
            m = db.metadata
        finally:
            db.close()
        if m.message_count:
            total += m.message_count
            start = m.start_time if start is None else min(start, m.start_time)
            end = m.end_time - 1 if end is None else max(end, m.end_time - 1)  # rosbags' end is one past the last
    topics = [TopicInfo(topic, typ, n) for (topic, typ), n in counts.items()]
    return topics, start or 0, end or 0, total


def normalise_topic(name: str) -> str:
    """A topic as bags store it, fully qualified: a relative name is resolved in the root namespace, as
    ``ros2 topic echo`` resolves it, so ``floor/state`` is ``/floor/state``."""
    return name if name.startswith("/") else "/" + name


def messages(path: str | Path, topics: Iterable[str] | None = None,
             strict: bool = False) -> Iterator[tuple[str, str, int, Any]]:
    """(topic, type name, log time ns, decoded message) in log-time order, decoded by rosbags.

    ``topics`` (names as ``normalise_topic`` reads them) limits the messages to those topics; one the bag does
    not have yields nothing, or with ``strict`` raises BagError naming the topics the bag has."""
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
        conns = reader.connections
        if topics is not None:
            wanted = {normalise_topic(t) for t in topics}
            have = sorted({c.topic for c in reader.connections})
            missing = sorted(wanted - set(have))
            if strict and missing:
                raise BagError(f"{path}: no topic {', '.join(missing)} in the bag; "
                               f"it has {', '.join(have) or 'no topics'}")
            conns = [c for c in reader.connections if c.topic in wanted]
            if not conns:
                return  # rosbags reads an empty connection list as "every topic"
        for conn, t, raw in _raw_messages(reader, conns, path):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:  # noqa: BLE001
                where = f"a {conn.msgtype} message on {conn.topic} at {t}"
                raise BagError(f"{path}: {where} does not decode ({exc})") from None
            yield conn.topic, conn.msgtype, t, msg
    finally:
        reader.close()


def _raw_messages(reader: Any, conns: list, path: Path) -> Iterator[tuple[Any, int, bytes]]:
    """rosbags' raw messages; a damaged chunk (a zstd error, a bad record) is a BagError naming the bag."""
    it = reader.messages(connections=conns)
    while True:
        try:
            item = next(it)
        except StopIteration:
            return
        except Exception as exc:  # noqa: BLE001 - rosbags, zstd and lz4 raise several types; all mean "damaged"
            raise BagError(f"{path}: cannot read its messages ({type(exc).__name__}: {exc}); "
                           f"`chute-mapper bag recover {path}` keeps the intact chunks") from None
        yield item


# ---------------------------------------------------------------------------------------------- recovery
@dataclass
class DroppedChunk:
    """A chunk that failed its CRC (or did not decompress or parse), and so was left out of the recovery."""

    start: int  # byte range of the chunk record in the file
    end: int
    start_ns: int  # log time range its header claims
    end_ns: int
    messages: int | None  # by the message index after it; None when there is none
    reason: str


@dataclass
class _Scan:
    """What reading a recording's records in order found."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    msgs: list[Message] = field(default_factory=list)
    chunks: int = 0
    unchecked_chunks: int = 0  # chunks without a CRC (uncompressed_crc 0)
    dropped: list[DroppedChunk] = field(default_factory=list)
    loose_messages: int = 0  # messages outside chunks: nothing but the data section CRC covers them
    data_crc: str = "not reached"  # "match", "mismatch", "absent" (0 in DataEnd) or "not reached"
    stopped: str = "end of the data section"
    stopped_at: int = 0  # byte offset where reading stopped


def _keep(rec: Any, scan: _Scan) -> None:
    if isinstance(rec, Schema):
        scan.schemas[rec.id] = rec
    elif isinstance(rec, Channel):
        scan.channels[rec.id] = rec
    elif isinstance(rec, Message):
        scan.msgs.append(rec)


def _read_chunk(chunk: Chunk, end: int, scan: _Scan) -> DroppedChunk | None:
    """Keep a chunk's records if its CRC matches (or it has none); otherwise return it as dropped."""
    scan.chunks += 1
    if chunk.uncompressed_crc == 0:
        scan.unchecked_chunks += 1
    try:
        records = breakup_chunk(chunk, validate_crc=True)
    except Exception as exc:  # noqa: BLE001 - CRCValidationError, zstd/lz4 errors, struct.error, EndOfFile
        size = 9 + 8 + 8 + 8 + 4 + 4 + len(chunk.compression.encode()) + 8 + len(chunk.data)
        reason = f"{type(exc).__name__}: {exc}".strip().rstrip(":")
        return DroppedChunk(end - size, end, chunk.message_start_time, chunk.message_end_time, None, reason)
    for rec in records:
        _keep(rec, scan)
    return None


def _scan(f: Path) -> _Scan:
    """Read records in order up to the end of the data section or the first unreadable record (a tear)."""
    scan = _Scan()
    dropped = None  # the chunk just dropped, while its message index follows
    with open(f, "rb") as fh:
        try:
            for rec in StreamReader(fh, emit_chunks=True, validate_crcs=True).records:
                if isinstance(rec, MessageIndex):
                    if dropped is not None:
                        dropped.messages = (dropped.messages or 0) + len(rec.records)
                    continue
                dropped = None
                if isinstance(rec, Chunk):
                    dropped = _read_chunk(rec, fh.tell(), scan)
                    if dropped is not None:
                        scan.dropped.append(dropped)
                elif isinstance(rec, DataEnd):
                    scan.data_crc = "match" if rec.data_section_crc else "absent"
                    break  # the summary section only repeats schemas and channels
                else:
                    scan.loose_messages += isinstance(rec, Message)
                    _keep(rec, scan)
        except Exception as exc:  # noqa: BLE001 - a tear shows as EndOfFile, struct.error, or a bad record
            if isinstance(exc, CRCValidationError) and isinstance(exc.record, DataEnd):
                scan.data_crc = "mismatch"  # raised at DataEnd: every record before it was read
            else:
                scan.stopped = f"{type(exc).__name__}: {exc}".strip().rstrip(":")
        scan.stopped_at = fh.tell()
    return scan


def _iso(ns: int) -> str:
    return dt.datetime.fromtimestamp(ns / 1e9, dt.timezone.utc).isoformat(timespec="seconds")


@dataclass
class RecoveryReport:
    source: Path
    output: Path
    messages: int
    per_topic: dict[str, int]
    stopped_at: str  # why reading stopped: "end of the data section" or the error at the tear
    last_log_time_ns: int
    file_bytes: int = 0
    stopped_at_byte: int = 0
    chunks: int = 0  # chunks read
    unchecked_chunks: int = 0
    dropped: list[DroppedChunk] = field(default_factory=list)
    loose_messages: int = 0
    data_crc: str = "not reached"

    @property
    def dropped_messages(self) -> int:
        return sum(d.messages or 0 for d in self.dropped)

    def lines(self) -> list[str]:
        """The report as printed by ``chute-mapper bag recover``."""
        out = [f"recovered {self.messages} messages from {self.source} into {self.output}",
               f"reading stopped at: {self.stopped_at} (byte {self.stopped_at_byte} of {self.file_bytes})"]
        checked = self.chunks - self.unchecked_chunks
        out.append(f"chunks: {self.chunks} read, {checked} checked by CRC, {len(self.dropped)} dropped"
                   + (f" ({self.dropped_messages} messages by their message index)" if self.dropped else ""))
        for d in self.dropped:
            n = "messages unknown (no message index)" if d.messages is None else f"{d.messages} messages"
            out.append(f"  dropped chunk at bytes {d.start}..{d.end} (log time {_iso(d.start_ns)} .. {_iso(d.end_ns)}, "
                       f"{n}): {d.reason}")
        if self.unchecked_chunks:
            out.append(f"warning: {self.unchecked_chunks} chunks carry no CRC; their content was not checked")
        if self.data_crc == "mismatch":
            out.append(f"warning: the data section CRC does not match: something outside the chunks is damaged "
                       f"({self.loose_messages} messages outside chunks were kept unchecked)")
        elif self.loose_messages:
            out.append(f"warning: {self.loose_messages} messages outside chunks were kept; no CRC checked them")
        return out


def recover(path: str | Path, out: str | Path | None = None) -> RecoveryReport:
    """Rewrite the good records of a torn, damaged or intact recording as a new, valid bag directory.

    Records are read in order up to the end of the data section or the first unreadable record (a tear). A chunk
    whose CRC does not match, or that does not decompress or parse, is dropped and reported."""
    path = Path(path)
    f = _mcap_file(path)
    out = Path(out) if out is not None else path.with_name(path.name + "_recovered")
    check_new_bag_dir(out)
    scan = _scan(f)
    if not scan.msgs:
        dropped = f"; dropped {len(scan.dropped)} damaged chunks" if scan.dropped else ""
        raise BagError(f"{f}: no complete message could be recovered ({scan.stopped}{dropped})")
    custom = {}
    try:
        custom = read_metadata(path).get("custom_data") or {}
    except BagError:
        pass
    custom = {**custom, "recovered_from": str(path), "recovery_stopped_at": scan.stopped[:200],
              "recovery_dropped_chunks": str(len(scan.dropped))}
    per_topic = _rewrite(scan, out, custom)
    return RecoveryReport(
        path, out, sum(per_topic.values()), per_topic, scan.stopped, max(m.log_time for m in scan.msgs),
        file_bytes=f.stat().st_size, stopped_at_byte=scan.stopped_at, chunks=scan.chunks,
        unchecked_chunks=scan.unchecked_chunks, dropped=scan.dropped, loose_messages=scan.loose_messages,
        data_crc=scan.data_crc,
    )


def _rewrite(scan: _Scan, out: Path, custom: dict[str, str]) -> dict[str, int]:
    w = BagWriter(out)
    per_topic: dict[str, int] = defaultdict(int)
    for ch in scan.channels.values():
        sc = scan.schemas.get(ch.schema_id)
        if sc is None:
            continue
        qos_list = yaml.safe_load(ch.metadata.get("offered_qos_profiles", "")) or [qos_profile()]
        w.add_topic(ch.topic, sc.name, qos_list[0], sc.data.decode(), ch.metadata.get("topic_type_hash", ""))
    for m in sorted(scan.msgs, key=lambda m: m.log_time):
        ch = scan.channels.get(m.channel_id)
        if ch is None or ch.topic not in w.topics:
            continue
        w.write(ch.topic, m.data, m.log_time, m.publish_time)
        per_topic[ch.topic] += 1
    w.close(custom)
    return dict(per_topic)
