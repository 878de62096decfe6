"""Read a complete rosbag2-compatible MCAP file."""
from __future__ import annotations

import io
import itertools
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import McapReader, make_reader
from mcap.records import Chunk
from mcap.stream_reader import get_chunk_data_stream

from hsv_ros.ros.bag.errors import MAGIC, BagError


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

    Opening it checks every chunk: it must decompress and match its CRC (a flipped byte
    is found here, before anything is listed, published or drawn).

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
            self._reader: McapReader = make_reader(self._file, validate_crcs=True)
            header = self._reader.get_header()
            summary = self._reader.get_summary()
            records = list(self._reader.iter_metadata())
        except _READ_ERRORS as exc:
            raise BagError(f'{self.path}: corrupt MCAP file ({exc})') from None
        if summary is None or summary.statistics is None:
            raise BagError(f'{self.path}: MCAP file without summary statistics; '
                           'hsv_ros.ros.bag.recover() rewrites it with one')
        self._check_chunks(summary.chunk_indexes)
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

    def _check_chunks(self, indexes: Iterable[Any]) -> None:
        """Every chunk decompresses and matches its CRC.

        :raises BagError: naming the first chunk that does not, by its offset in the file.
        """
        for index in indexes:
            try:
                self._file.seek(index.chunk_start_offset + 1 + 8)  # past the opcode and the record length
                get_chunk_data_stream(Chunk.read(ReadDataStream(self._file)), validate_crc=True)
            except Exception as exc:  # zstd, lz4 and mcap each raise their own
                raise BagError(f'{self.path}: corrupt chunk at byte {index.chunk_start_offset} '
                               f'({type(exc).__name__}: {exc})') from None
        self._file.seek(0)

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

    def messages(self, topics: Iterable[str] | None = None, log_time_order: bool = True) -> Iterator[BagMessage]:
        """Messages in log-time order (file order among equal times), optionally of some topics only.

        :param log_time_order: ``False``: in file order (the ``mcap`` reader then takes half the time
            a message; :func:`in_log_time_order` sorts such a list the same way).
        :raises BagError: a chunk that cannot be read.
        """
        try:
            for schema, channel, message in self._reader.iter_messages(
                    topics=None if topics is None else list(topics), log_time_order=log_time_order):
                yield BagMessage(channel.topic, schema.name if schema else '', message.log_time,
                                 message.publish_time, message.data)
        except _READ_ERRORS as exc:
            raise BagError(f'{self.path}: corrupt MCAP file ({exc})') from None


def in_log_time_order(messages: list[BagMessage]) -> list[BagMessage]:
    """``messages`` read in file order, in log-time order, file order among equal times (a stable sort;
    none when the file is in order already, as a recorder writes it)."""
    if all(a.log_time_ns <= b.log_time_ns for a, b in itertools.pairwise(messages)):
        return messages
    return sorted(messages, key=lambda m: m.log_time_ns)
