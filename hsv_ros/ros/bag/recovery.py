"""Recover the complete chunks of an MCAP file whose writer was killed (see :mod:`hsv_ros.ros.bag`)."""
from __future__ import annotations

import contextlib
import io
import os
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from hsv_ros.ros.bag.errors import MAGIC, BagError
from hsv_ros.ros.bag.writer import BagWriter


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
    out: list[Any] = []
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
