"""rosbag2-compatible MCAP files: write, read, inspect and recover them.

A file written here is what ``ros2 bag record -s mcap`` (Jazzy) writes for the
same messages, so ``ros2 bag info/play``, rosbags and the mcap tools read it:

- header profile ``ros2``; one schema per type, named ``pkg/msg/Type``, encoding
  ``ros2msg``, data = :func:`schema_text` (rosbag2_cpp's
  ``LocalMessageDefinitionSource::get_full_text``);
- one channel per topic, ``message_encoding`` ``cdr``, metadata
  ``offered_qos_profiles`` (:func:`qos_yaml`, metadata version 9: policies as
  strings) and ``topic_type_hash`` (``RIHS01_...``);
- a metadata record ``rosbag2`` with ``serialized_metadata``, the bag metadata YAML
  (version 9, ``ros_distro: jazzy``), written on :meth:`BagWriter.close`, plus any
  records the caller adds (how the run was made);
- chunk and message indexes and statistics in the summary.

Durability. Messages are collected in a chunk in memory; a full chunk is
compressed and written to the file at once (the file object is flushed after
every write call, so a completed chunk is in the kernel, not in a Python buffer).
A writer killed with SIGKILL therefore leaves a file whose completed chunks are
intact but which has no summary and no footer: readers that seek to the footer
(rosbags, :class:`BagReader`, ``ros2 bag``) refuse it. At most the chunk being
filled (``chunk_size`` bytes of messages) is lost. Metadata records are written
straight to the file when added.

Recovery. The ``mcap`` package's non-seeking reader reads such a file record by
record, but it cannot tell a cut-off record from a whole one (a short read is not
an error for it: a truncated uncompressed chunk or message comes back shorter,
and yielding in log-time order loses everything read before the error). So
:func:`recover` walks the record framing itself, keeps only records that lie
wholly in the file, checks every chunk's CRC, stops at the first record that is
cut off or corrupt, and rewrites what it read into a complete file::

    from hsv_ros.ros.bag import recover
    recover('killed.mcap', 'recovered.mcap')   # -> number of messages saved

The result holds every message of every completed chunk and every metadata
record, with a fresh summary and ``rosbag2`` record.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import re
import struct
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from importlib import metadata as importlib_metadata
from importlib.util import find_spec
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple

import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.reader import McapReader, make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from rclpy.qos import QoSProfile

MAGIC = b'\x89MCAP0\r\n'
ROS_DISTRO = 'jazzy'
METADATA_VERSION = 9
#: libmcap's default chunk size, which rosbag2's MCAP plugin keeps.
DEFAULT_CHUNK_SIZE = 768 * 1024
DELIMITER = '=' * 80


def _package_version() -> str:
    try:
        return importlib_metadata.version('hsv_ros')
    except importlib_metadata.PackageNotFoundError:
        return 'unknown'


HSV_ROS_VERSION = _package_version()


class BagError(Exception):
    """A bag that cannot be written or read; the one-line message names the file and the problem."""


# --- Message definitions ------------------------------------------------------------------------

# rosbag2_cpp's MSG_FIELD_TYPE_REGEX: the type at the start of each field line.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset({'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
                         'int32', 'uint32', 'int64', 'uint64', 'string'})


def _interface_file(type_name: str, suffix: str) -> Path:
    """``share/<pkg>/<msg>/<Type><suffix>`` of ``pkg/Type`` or ``pkg/msg/Type``."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts.insert(1, 'msg')
    if len(parts) != 3 or not all(parts):
        raise BagError(f'{type_name}: not a message type name (pkg/msg/Type)')
    package, folder, name = parts
    try:
        share = get_package_share_directory(package)
    except (PackageNotFoundError, ValueError):
        raise BagError(f'{type_name}: package {package!r} not found under AMENT_PREFIX_PATH') from None
    return Path(share, folder, name + suffix)


def _read_text(path: Path, type_name: str) -> str:
    try:
        return path.read_text()
    except OSError:
        raise BagError(f'{type_name}: no interface file {path}') from None


def _msg_dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a .msg text, package-qualified, sorted (rosbag2 keeps a std::set)."""
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        found.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(found)


@cache
def schema_text(type_name: str) -> str:
    """The ``ros2msg`` definition of a type, concatenated exactly as rosbag2 (Jazzy) stores it.

    The type's .msg text comes first; then, depth first and each type once, a
    newline, a line of 80 ``=``, a line ``MSG: <type as written in the field>``
    (``std_msgs/Header``, no ``/msg/``) and that type's text.

    :raises BagError: unknown package or missing .msg file.
    """
    seen: set[str] = set()

    def expand(name: str) -> str:
        text = _read_text(_interface_file(name, '.msg'), name)
        out = text
        for dependency in _msg_dependencies(text, name.split('/')[0]):
            if dependency not in seen:
                seen.add(dependency)
                out += f'\n{DELIMITER}\nMSG: {dependency}\n' + expand(dependency)
        return out

    return expand(type_name)


@cache
def type_hash(type_name: str) -> str:
    """The type's ``RIHS01_...`` hash, read from ``share/<pkg>/msg/<Type>.json``."""
    path = _interface_file(type_name, '.json')
    try:
        hashes = json.loads(_read_text(path, type_name))['type_hashes']
        full = hashes[0]['type_name']
        return next(h['hash_string'] for h in hashes if h['type_name'] == full)
    except (ValueError, KeyError, IndexError, StopIteration):
        raise BagError(f'{type_name}: no type hash in {path}') from None


# --- Message bytes ------------------------------------------------------------------------------

# --- YAML the way yaml-cpp (rosbag2) emits it ---------------------------------------------------

_PLAIN_UNSAFE = re.compile(r'[:#{}\[\],&*!|>\'"%@`\s]|^[-?]')


def _scalar(value: Any) -> str:
    if value is None:
        return '~'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    text = str(value)
    if text and not _PLAIN_UNSAFE.search(text) and yaml.safe_load(text) == text:
        return text
    return json.dumps(text)


def _block(value: dict[str, Any] | list[Any], indent: int) -> list[str]:
    """Block-style lines of a non-empty mapping or sequence; sequences in mappings indented (yaml-cpp)."""
    pad = ' ' * indent
    lines: list[str] = []
    items = value.items() if isinstance(value, dict) else ((None, v) for v in value)
    for key, item in items:
        nested = isinstance(item, (dict, list)) and bool(item)
        if key is not None:
            if nested:
                lines += [f'{pad}{_scalar(key)}:', *_block(item, indent + 2)]
            else:
                lines.append(f'{pad}{_scalar(key)}: {_empty(item)}')
        elif nested:
            sub = _block(item, indent + 2)
            lines += [f'{pad}- {sub[0].lstrip()}', *sub[1:]]
        else:
            lines.append(f'{pad}- {_empty(item)}')
    return lines


def _empty(item: Any) -> str:
    if isinstance(item, dict):
        return '{}'
    if isinstance(item, list):
        return '[]'
    return _scalar(item)


def dump_yaml(value: dict[str, Any] | list[Any]) -> str:
    """``YAML::Dump`` of a mapping or sequence, without the trailing newline, as rosbag2 stores it."""
    return '\n'.join(_block(value, 0)) if value else _empty(value)


# --- QoS ----------------------------------------------------------------------------------------

def _rmw_time(duration: Any) -> dict[str, int]:
    ns = duration.nanoseconds
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def qos_dict(profile: QoSProfile) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 (metadata version 9) encodes it: policies as rmw strings."""
    return {
        'history': profile.history.name.lower(),
        'depth': int(profile.depth),
        'reliability': profile.reliability.name.lower(),
        'durability': profile.durability.name.lower(),
        'deadline': _rmw_time(profile.deadline),
        'lifespan': _rmw_time(profile.lifespan),
        'liveliness': profile.liveliness.name.lower(),
        'liveliness_lease_duration': _rmw_time(profile.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


def qos_yaml(profiles: Iterable[QoSProfile]) -> str:
    """The ``offered_qos_profiles`` text rosbag2 Jazzy writes (``serialize_rclcpp_qos_vector``)."""
    return dump_yaml([qos_dict(p) for p in profiles])


QosSpec = QoSProfile | Sequence[QoSProfile] | str | None


def _qos_dicts(qos: QosSpec) -> list[dict[str, Any]]:
    if qos is None:
        return []
    if isinstance(qos, QoSProfile):
        return [qos_dict(qos)]
    if isinstance(qos, str):
        try:
            loaded = yaml.safe_load(qos) if qos.strip() else []
        except yaml.YAMLError as exc:
            raise BagError(f'offered_qos_profiles is not YAML: {exc}') from None
        if not isinstance(loaded, list):
            raise BagError('offered_qos_profiles must be a YAML list')
        return loaded
    return [qos_dict(p) for p in qos]


# --- Writing ------------------------------------------------------------------------------------

_CODECS = {'zstd': (CompressionType.ZSTD, 'zstandard'), 'lz4': (CompressionType.LZ4, 'lz4'),
           'none': (CompressionType.NONE, None)}
_FALLBACK = {'zstd': ('zstd', 'lz4', 'none'), 'lz4': ('lz4', 'none'), 'none': ('none',)}


def _available_codec(requested: str) -> str:
    """The requested chunk compression, or the next one whose Python module is installed."""
    if requested not in _FALLBACK:
        raise BagError(f'unknown compression {requested!r} (zstd, lz4 or none)')
    return next(c for c in _FALLBACK[requested] if _CODECS[c][1] is None or find_spec(_CODECS[c][1]))


@dataclass
class _Topic:
    channel_id: int
    type_name: str
    qos: list[dict[str, Any]]
    type_hash: str
    count: int = 0


class BagWriter:
    """Write one rosbag2-compatible ``.mcap`` file (a context manager; see the module docstring).

    :param path: the file to create (overwritten if it exists).
    :param compression: chunk compression ``zstd``, ``lz4`` or ``none``; a codec whose
        module is missing falls back to the next (zstd -> lz4 -> none), see :attr:`compression`.
    :param chunk_size: bytes of messages per chunk; also what a killed writer loses at most.
    :param library: the header's library string.
    :param file_name: the name the ``rosbag2`` record gives the file; default the path's
        name (set it when writing to a temporary path that is renamed afterwards).
    :raises BagError: the file cannot be created or the compression is unknown.
    """

    def __init__(self, path: str | os.PathLike[str], compression: str = 'zstd',
                 chunk_size: int = DEFAULT_CHUNK_SIZE, library: str = f'hsv_ros {HSV_ROS_VERSION}',
                 file_name: str | None = None) -> None:
        self.path = Path(path)
        self.file_name = self.path.name if file_name is None else file_name
        self.compression = _available_codec(compression)
        try:
            self._file = self.path.open('wb')
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create: {exc.strerror}') from None
        self._mcap = Writer(self._file, chunk_size=chunk_size, compression=_CODECS[self.compression][0])
        self._mcap.start(profile='ros2', library=library)
        self._file.flush()
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        self._closed = False

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {name: t.count for name, t in self._topics.items()}

    def add_topic(self, topic: str, type_name: str, qos: QosSpec = None, topic_type_hash: str | None = None,
                  definition: str | None = None) -> int:
        """Declare a topic (once; again returns the same channel) and return its channel id.

        :param qos: the publishers' offered QoS: profile(s), or ``offered_qos_profiles`` text from another bag.
        :param topic_type_hash: ``RIHS01_...``; default: from the local type's .json file.
        :param definition: schema text; default :func:`schema_text` (a text starting with
            the delimiter and ``IDL:`` is stored as ``ros2idl``).
        """
        self._check_open()
        if topic in self._topics:
            return self._topics[topic].channel_id
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            text = schema_text(type_name) if definition is None else definition
            encoding = 'ros2idl' if text.startswith(f'{DELIMITER}\nIDL: ') else 'ros2msg'
            schema_id = self._schemas[type_name] = self._mcap.register_schema(type_name, encoding, text.encode())
        dicts = _qos_dicts(qos)
        digest = type_hash(type_name) if topic_type_hash is None else topic_type_hash
        channel_id = self._mcap.register_channel(
            topic, 'cdr', schema_id, {'offered_qos_profiles': dump_yaml(dicts), 'topic_type_hash': digest})
        self._topics[topic] = _Topic(channel_id, type_name, dicts, digest)
        return channel_id

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message; ``publish_time_ns`` defaults to ``log_time_ns``."""
        self._check_open()
        entry = self._topics.get(topic)
        if entry is None:
            raise BagError(f'{self.path}: topic {topic} was not added (call add_topic first)')
        self._mcap.add_message(entry.channel_id, log_time_ns, data,
                               log_time_ns if publish_time_ns is None else publish_time_ns, entry.count)
        entry.count += 1
        self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns, log_time_ns)
        self._end_ns = max(self._end_ns, log_time_ns)
        # A no-op unless the writer just emitted a full chunk: then it reaches the kernel now.
        self._file.flush()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a metadata record (string keys and values); it is on disk when this returns."""
        self._check_open()
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
            raise TypeError(f'metadata {name!r}: keys and values must be strings')
        self._mcap.add_metadata(name, dict(data))
        self._file.flush()

    def close(self) -> None:
        """Write the ``rosbag2`` record, the last chunk and the summary; then fsync. Idempotent."""
        if self._closed:
            return
        self._mcap.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(self._bag_metadata())})
        self._mcap.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        self._closed = True

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f'{self.path}: already closed')

    def _bag_metadata(self) -> dict[str, Any]:
        """rosbag2_storage's ``BagMetadata`` (version 9) as ``YAML::convert`` encodes it.

        ``compression_format``/``compression_mode`` stay empty as in rosbag2's MCAP
        plugin: they name rosbag2's own file/message compression, which ``ros2 bag
        play`` would try to undo; MCAP chunk compression is recorded in each chunk.
        """
        start = self._start_ns or 0
        duration = {'nanoseconds': self._end_ns - start if self._start_ns is not None else 0}
        starting_time = {'nanoseconds_since_epoch': start}
        total = sum(t.count for t in self._topics.values())
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': duration,
            'starting_time': starting_time,
            'message_count': total,
            'topics_with_message_count': [
                {'topic_metadata': {'name': name, 'type': t.type_name, 'serialization_format': 'cdr',
                                    'offered_qos_profiles': t.qos, 'type_description_hash': t.type_hash},
                 'message_count': t.count}
                for name, t in self._topics.items()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.file_name],
            'files': [{'path': self.file_name, 'starting_time': starting_time, 'duration': duration,
                       'message_count': total}],
            'custom_data': None,
            'ros_distro': ROS_DISTRO,
        }


# --- Reading ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag as ``ros2 bag info`` lists it, plus its channel metadata."""

    topic: str
    type_name: str
    count: int
    serialization_format: str
    offered_qos_profiles: str
    type_hash: str


class BagMessage(NamedTuple):
    """One recorded message, still serialized."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


_READ_ERRORS = (McapError, struct.error, ValueError, KeyError, EOFError, UnicodeDecodeError, OSError)


class BagReader:
    """Read a complete MCAP file (a context manager).

    :raises BagError: missing file, not MCAP, truncated (use :func:`recover`) or corrupt.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        try:
            self._file = self.path.open('rb')
        except FileNotFoundError:
            raise BagError(f'{self.path}: no such file') from None
        except OSError as exc:
            raise BagError(f'{self.path}: cannot open: {exc.strerror}') from None
        try:
            self._load()
        except BaseException:
            self._file.close()
            raise

    def _load(self) -> None:
        head = self._file.read(len(MAGIC))
        if head != MAGIC:
            raise BagError(f'{self.path}: not an MCAP file' + ('' if head else ' (empty)'))
        self.size = self._file.seek(0, io.SEEK_END)
        self._file.seek(-len(MAGIC), io.SEEK_END)
        if self.size < 2 * len(MAGIC) or self._file.read(len(MAGIC)) != MAGIC:
            raise BagError(f'{self.path}: truncated MCAP file (the writer did not finish); '
                           'hsv_ros.ros.bag.recover() salvages its complete chunks')
        self._file.seek(0)
        try:
            self._reader: McapReader = make_reader(self._file)
            header = self._reader.get_header()
            summary = self._reader.get_summary()
            records = list(self._reader.iter_metadata())
        except _READ_ERRORS as exc:
            raise BagError(f'{self.path}: corrupt MCAP file ({exc})') from None
        if summary is None or summary.statistics is None:
            raise BagError(f'{self.path}: MCAP file without summary statistics; '
                           'hsv_ros.ros.bag.recover() rewrites it with one')
        self.profile: str = header.profile
        self.library: str = header.library
        stats = summary.statistics
        self.message_count: int = stats.message_count
        self.start_ns: int = stats.message_start_time
        self.end_ns: int = stats.message_end_time
        self.compression: set[str] = {c.compression for c in summary.chunk_indexes}
        self.topics: dict[str, TopicInfo] = {}
        for channel in sorted(summary.channels.values(), key=lambda c: c.id):
            schema = summary.schemas.get(channel.schema_id)
            self.topics[channel.topic] = TopicInfo(
                channel.topic, schema.name if schema else '', stats.channel_message_counts.get(channel.id, 0),
                channel.message_encoding, channel.metadata.get('offered_qos_profiles', ''),
                channel.metadata.get('topic_type_hash', ''))
        #: Metadata records by name (a later record of the same name wins).
        self.metadata: dict[str, dict[str, str]] = {r.name: dict(r.metadata) for r in records}

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        self._file.close()

    @property
    def bag_metadata(self) -> dict[str, Any] | None:
        """The ``rosbag2`` record's ``serialized_metadata``, parsed; None if the file has none."""
        text = self.metadata.get('rosbag2', {}).get('serialized_metadata')
        return yaml.safe_load(text) if text else None

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order (file order among equal times), optionally of some topics only.

        :raises BagError: a chunk that cannot be read.
        """
        try:
            for schema, channel, message in self._reader.iter_messages(
                    topics=None if topics is None else list(topics), log_time_order=True):
                yield BagMessage(channel.topic, schema.name if schema else '', message.log_time,
                                 message.publish_time, message.data)
        except _READ_ERRORS as exc:
            raise BagError(f'{self.path}: corrupt MCAP file ({exc})') from None


# --- Inspection ---------------------------------------------------------------------------------

def _file_size(size: int) -> str:
    """rosbag2's ``format_file_size``: B, KiB, MiB, ... with one decimal above bytes."""
    units = ('B', 'KiB', 'MiB', 'GiB', 'TiB')
    value, index = float(size), 0
    while value >= 1024 and index < len(units) - 1:
        value /= 1024
        index += 1
    return f'{value:.0f} {units[0]}' if index == 0 else f'{value:.1f} {units[index]}'


def _time_point(ns: int) -> str:
    """``Mon dd YYYY HH:MM:SS.mmm (seconds.mmm)`` in local time, like ``ros2 bag info``."""
    seconds, millis = divmod(ns // 1_000_000, 1000)
    stamp = time.strftime('%b %e %Y %H:%M:%S', time.localtime(seconds))
    return f'{stamp}.{millis:03d} ({seconds}.{millis:03d})'


def info_text(path: str | os.PathLike[str]) -> str:
    """What ``ros2 bag info`` prints for the file, followed by its metadata records (``name: key=value``).

    :raises BagError: as :class:`BagReader`.
    """
    indent = ' ' * 19
    with BagReader(path) as bag:
        distro = (bag.bag_metadata or {}).get('ros_distro') or 'unknown'
        lines = [
            '',
            f'Files:             {bag.path.name}',
            f'Bag size:          {_file_size(bag.size)}',
            'Storage id:        mcap',
            f'ROS Distro:        {distro}',
            f'Duration:          {(bag.end_ns - bag.start_ns) / 1e9:.3f}s',
            f'Start:             {_time_point(bag.start_ns)}',
            f'End:               {_time_point(bag.end_ns)}',
            f'Messages:          {bag.message_count}',
        ]
        topic_lines = [f'Topic: {t.topic} | Type: {t.type_name} | Count: {t.count} | '
                       f'Serialization Format: {t.serialization_format}' for t in bag.topics.values()]
        meta_lines = [f'{name}: {key}={value}' for name, record in bag.metadata.items() if name != 'rosbag2'
                      for key, value in record.items()]
    for title, items in (('Topic information: ', topic_lines), ('Metadata:          ', meta_lines)):
        lines.append(title + (items[0] if items else ''))
        lines += [indent + item for item in items[1:]]
    return '\n'.join(lines) + '\n'


# --- Recovery -----------------------------------------------------------------------------------

def _whole_records(stream: io.BufferedReader, size: int) -> Iterator[bytes]:
    """Each record (opcode, length, body) of the data section that lies wholly in the file.

    Stops at the data end (the summary repeats what came before) and at the first
    record that is cut off.
    """
    while True:
        head = stream.read(9)
        if len(head) < 9:
            return
        opcode, length = struct.unpack('<BQ', head)
        if opcode in (Opcode.DATA_END, Opcode.FOOTER) or stream.tell() + length > size:
            return
        yield head + stream.read(length)


def _parse(record: bytes) -> list[Any]:
    """The records one whole record holds (a chunk holds several); CRCs are checked."""
    reader = StreamReader(io.BytesIO(record), skip_magic=True, validate_crcs=True)
    out = []
    with contextlib.suppress(EndOfFile):
        out.extend(reader.records)
    return out


def recover(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> int:
    """Rewrite the readable part of a (possibly truncated) MCAP file into a complete file.

    Keeps every message of every whole, CRC-valid chunk and every metadata record
    (except ``rosbag2``, which is written afresh); stops at the first cut-off or
    corrupt record. ``dst`` may equal ``src``: the result replaces it atomically.

    :return: the number of messages recovered.
    :raises BagError: ``src`` missing or not an MCAP file, or ``dst`` not writable.
    """
    src = Path(src)
    dst = Path(dst)
    try:
        stream = src.open('rb')
    except OSError as exc:
        raise BagError(f'{src}: cannot open: {exc.strerror}') from None
    tmp = dst.with_name(dst.name + '.recovering')
    with stream:
        if stream.read(len(MAGIC)) != MAGIC:
            raise BagError(f'{src}: not an MCAP file')
        size = os.fstat(stream.fileno()).st_size
        schemas: dict[int, Schema] = {}
        channels: dict[int, str] = {}
        with BagWriter(tmp, compression='zstd', file_name=dst.name) as out:
            for whole in _whole_records(stream, size):
                try:
                    parsed = _parse(whole)
                except Exception:
                    break
                for record in parsed:
                    _recover_record(record, out, schemas, channels)
            recovered = sum(out.counts.values())
    os.replace(tmp, dst)
    return recovered


def _recover_record(record: Any, out: BagWriter, schemas: dict[int, Schema], channels: dict[int, str]) -> None:
    if isinstance(record, Schema):
        schemas[record.id] = record
    elif isinstance(record, Channel):
        schema = schemas.get(record.schema_id)
        if schema is not None:
            out.add_topic(record.topic, schema.name, record.metadata.get('offered_qos_profiles', ''),
                          record.metadata.get('topic_type_hash', ''), schema.data.decode())
            channels[record.id] = record.topic
    elif isinstance(record, Message):
        topic = channels.get(record.channel_id)
        if topic is not None:
            out.write(topic, record.data, record.log_time, record.publish_time)
    elif isinstance(record, Metadata) and record.name != 'rosbag2':
        out.add_metadata(record.name, record.metadata)
