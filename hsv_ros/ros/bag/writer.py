"""Write a rosbag2-compatible MCAP file (layout and durability: :mod:`hsv_ros.ros.bag`)."""
from __future__ import annotations

import os
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from importlib.util import find_spec
from pathlib import Path
from types import TracebackType
from typing import Any

from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer

from hsv_ros.provenance import HSV_ROS_VERSION
from hsv_ros.ros.bag.errors import BagError
from hsv_ros.ros.bag.metadata import QosSpec, bag_metadata, dump_yaml, qos_dicts
from hsv_ros.ros.bag.schema import DELIMITER, schema_text, type_hash

#: libmcap's default chunk size, which rosbag2's MCAP plugin keeps.
DEFAULT_CHUNK_SIZE = 768 * 1024

_CODECS = {'zstd': (CompressionType.ZSTD, 'zstandard'), 'lz4': (CompressionType.LZ4, 'lz4'),
           'none': (CompressionType.NONE, None)}
_FALLBACK = {'zstd': ('zstd', 'lz4', 'none'), 'lz4': ('lz4', 'none'), 'none': ('none',)}
#: An MCAP Message record's head: opcode 0x05, record length, channel id, sequence, log time, publish time.
_MESSAGE = struct.Struct('<BQHIQQ')
_MESSAGE_HEAD = _MESSAGE.size - 9  #: bytes of the record after its opcode and length, before the data


def _available_codec(requested: str) -> str:
    """The requested chunk compression, or the next one whose Python module is installed."""
    if requested not in _FALLBACK:
        raise BagError(f'unknown compression {requested!r} (zstd, lz4 or none)')
    return next(c for c in _FALLBACK[requested] if (module := _CODECS[c][1]) is None or find_spec(module))


@dataclass
class _Topic:
    channel_id: int
    type_name: str
    qos: list[dict[str, Any]]
    type_hash: str
    count: int = 0


class BagWriter:
    """Write one rosbag2-compatible ``.mcap`` file (a context manager; see :mod:`hsv_ros.ros.bag`).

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
        self._chunk_size = chunk_size
        # mcap 1.6's Writer.add_message makes a Message object, a record of seven writes and two seeks and
        # its index entry for every message: 6-12 us a message, the largest part of recording a lock-step
        # period. write() does the same to the same objects in one pack (the same bytes, tests/test_bag.py);
        # with another mcap (private attributes gone) it falls back to add_message.
        chunks, statistics = (getattr(self._mcap, f'_Writer__{name}', None) for name in ('chunk_builder', 'statistics'))
        self._fast = (chunks, statistics) if chunks is not None and statistics is not None and hasattr(
            chunks.record_writer, '_buffer') and hasattr(self._mcap, '_Writer__finalize_chunk') else None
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
        dicts = qos_dicts(qos)
        digest = type_hash(type_name) if topic_type_hash is None else topic_type_hash
        channel_id = self._mcap.register_channel(
            topic, 'cdr', schema_id, {'offered_qos_profiles': dump_yaml(dicts), 'topic_type_hash': digest})
        self._topics[topic] = _Topic(channel_id, type_name, dicts, digest)
        return channel_id

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message; ``publish_time_ns`` defaults to ``log_time_ns``."""
        if self._closed:
            self._check_open()
        entry = self._topics.get(topic)
        if entry is None:
            raise BagError(f'{self.path}: topic {topic} was not added (call add_topic first)')
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        if self._fast is None:
            self._mcap.add_message(entry.channel_id, log_time_ns, data, publish, entry.count)
            self._file.flush()  # a no-op unless the writer just emitted a full chunk: then it reaches the kernel now
        else:
            self._add_message(entry.channel_id, log_time_ns, data, publish, entry.count)
        entry.count += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        if log_time_ns > self._end_ns:
            self._end_ns = log_time_ns

    def _add_message(self, channel: int, log_time: int, data: bytes, publish_time: int, sequence: int) -> None:
        """What mcap 1.6's ``Writer.add_message`` does with chunking on, to the same statistics, chunk and index."""
        assert self._fast is not None
        chunks, stats = self._fast
        if stats.message_count == 0 or log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        stats.channel_message_counts[channel] += 1
        stats.message_count += 1
        if chunks.num_messages == 0 or log_time < chunks.message_start_time:
            chunks.message_start_time = log_time
        if log_time > chunks.message_end_time:
            chunks.message_end_time = log_time
        index = chunks.message_indices.get(channel)
        if index is None:
            index = chunks.message_indices[channel] = MessageIndex(channel_id=channel, records=[])
        buffer = chunks.record_writer._buffer
        index.records.append((log_time, buffer.tell()))
        chunks.num_messages += 1
        buffer.write(_MESSAGE.pack(0x05, _MESSAGE_HEAD + len(data), channel, sequence, log_time, publish_time))
        buffer.write(data)
        if buffer.tell() > self._chunk_size:
            self._mcap._Writer__finalize_chunk()  # type: ignore[attr-defined]
            self._file.flush()  # a full chunk reaches the kernel now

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
        self._mcap.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(bag_metadata(
            [(name, t.type_name, t.qos, t.type_hash, t.count) for name, t in self._topics.items()],
            self.file_name, self._start_ns, self._end_ns))})
        self._mcap.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        self._closed = True

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f'{self.path}: already closed')
