"""A chunked MCAP writer whose per-message cost is one struct pack and two appends.

:class:`McapWriter` writes the same bytes as the ``mcap`` package's
``mcap.writer.Writer`` with CRCs, data-section CRC, statistics, summary
offsets, repeated schemas and channels, chunk, message and metadata indexes
(no attachment index), for the calls the bag writer makes
(test_mcap_writer.py holds the two byte for byte). Why a second one: that
``Writer`` builds a record object per message and writes it field by field
(6.3 us per message here, measured by ``bench/bench_recorder.py``), and a run's
recorder writes about 3,200 messages per second of simulated time, in the
composed container on the thread that also ticks the simulator and the
controllers. Here a message is one packed header and its bytes appended to
the open chunk, and the message index of a chunk is packed at once when the
chunk is finished. The rare records (header, schema, channel, chunk,
indexes, statistics, metadata, footer) are written with the ``mcap``
package's own record classes, so their layout is its.

The MCAP format: https://mcap.dev/spec (records, chunking, summary section).
"""

from __future__ import annotations

import struct
import sys
import zlib
from array import array
from typing import Any, Optional

import lz4.frame
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)

MAGIC = b'\x89MCAP0\r\n'
#: A Message record's opcode, record length, channel id, sequence, log time, publish time.
_MESSAGE_HEADER = struct.Struct('<BQHIQQ')
#: Bytes of a Message record after its opcode and length, before its data.
_MESSAGE_FIELDS_BYTES = 2 + 4 + 8 + 8
_FOOTER_CRC_PREFIX = struct.Struct('<BQQQ')
_MESSAGE_INDEX_HEADER = struct.Struct('<BQHI')

COMPRESSIONS = ('zstd', 'lz4', 'none')


def _compress(name: str, data: bytes) -> bytes:
    if name == 'zstd':
        return zstandard.compress(data)
    if name == 'lz4':
        return lz4.frame.compress(data)
    return data


class McapWriter:
    """Write an MCAP file to ``stream`` (any object with ``write``, ``tell`` and ``flush``).

    Parameters
    ----------
    stream
        Where the records go, in order; nothing is read back.
    chunk_size : int or None
        A chunk is finished once its uncompressed records exceed this many
        bytes; ``None`` writes no chunks and takes no messages (schemas and
        channels straight into the data section, only metadata indexed: the
        bag writer's file for a bag without messages).
    compression : str
        ``zstd``, ``lz4`` or ``none``, per chunk.
    repeat_definitions : bool
        Repeat the schemas and channels in the summary section.

    As the ``mcap`` package's writer: a schema or channel registered while
    no message is in the open chunk waits there for one (a chunk without a
    message is never written), and :meth:`flush` finishes the open chunk.
    """

    def __init__(self, stream: Any, *, chunk_size: Optional[int] = 1024 * 1024,
                 compression: str = 'zstd', repeat_definitions: bool = True) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f'compression must be one of {COMPRESSIONS}, got {compression!r}')
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression = compression
        self._repeat_definitions = repeat_definitions
        self._records = RecordBuilder()         # records not yet on the stream
        self._data_crc = 0
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._chunk_count = 0
        self._metadata_count = 0
        # Statistics of the finished chunks (folded in per chunk, not per message):
        # per channel in the order of its first message, as the mcap writer.
        self._message_count = 0
        self._start_ns = 0
        self._end_ns = 0
        self._channel_counts: dict[int, int] = {}
        # The open chunk: its records, and per channel (log time, offset) pairs, flat.
        self._chunk = bytearray()
        self._chunk_messages = 0
        self._chunk_start_ns = 0
        self._chunk_end_ns = 0
        self._chunk_index: dict[int, list[int]] = {}

    # -- the data section ------------------------------------------------------

    def start(self, profile: str, library: str) -> None:
        """The magic and the Header record."""
        self._stream.write(MAGIC)
        self._data_crc = zlib.crc32(MAGIC)
        Header(profile, library).write(self._records)
        self._flush_records()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Add a schema; its id (1, 2, ...)."""
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._write_definition(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str]) -> int:
        """Add a channel; its id (1, 2, ...)."""
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id,
                          metadata=metadata)
        self._channels.append(channel)
        self._write_definition(channel)
        return channel.id

    def _write_definition(self, record: Schema | Channel) -> None:
        if self._chunk_size is None:
            record.write(self._records)
            return
        builder = RecordBuilder()
        record.write(builder)
        self._chunk += builder.end()
        self._finish_chunk_if_full()

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        """Append one Message record (times in ns, ``sequence`` a uint32)."""
        if self._chunk_size is None:
            raise ValueError('an unchunked file takes no messages (chunk_size is None)')
        header = _MESSAGE_HEADER.pack(Opcode.MESSAGE, _MESSAGE_FIELDS_BYTES + len(data),
                                      channel_id, sequence, log_time, publish_time)
        chunk = self._chunk
        if self._chunk_messages:
            if log_time < self._chunk_start_ns:
                self._chunk_start_ns = log_time
        else:
            self._chunk_start_ns = log_time
        if log_time > self._chunk_end_ns:
            self._chunk_end_ns = log_time
        self._chunk_messages += 1
        index = self._chunk_index.get(channel_id)
        if index is None:
            index = self._chunk_index[channel_id] = []
        index.append(log_time)
        index.append(len(chunk))
        chunk += header
        chunk += data
        if len(chunk) > self._chunk_size:
            self._finish_chunk()

    @property
    def open_chunk_messages(self) -> int:
        """Messages in the chunk not yet written to the stream."""
        return self._chunk_messages

    @property
    def message_count(self) -> int:
        """Messages added so far."""
        return self._message_count + self._chunk_messages

    @property
    def time_range_ns(self) -> Optional[tuple[int, int]]:
        """(earliest, latest) log time of the messages added so far; None before the first."""
        ranges = [(self._start_ns, self._end_ns)] if self._message_count else []
        if self._chunk_messages:
            ranges.append((self._chunk_start_ns, self._chunk_end_ns))
        if not ranges:
            return None
        return min(r[0] for r in ranges), max(r[1] for r in ranges)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A Metadata record (after the open records), indexed in the summary."""
        self._flush_records()
        offset = self._stream.tell()
        self._metadata_count += 1
        Metadata(name=name, metadata=data).write(self._records)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._records.count,
                                                    name=name))
        self._flush_records()

    def flush(self) -> None:
        """Finish the open chunk (if it holds a message) and hand everything to the stream."""
        self._finish_chunk()
        self._flush_records()
        self._stream.flush()

    def _flush_records(self) -> None:
        data = self._records.end()
        self._data_crc = zlib.crc32(data, self._data_crc)
        self._stream.write(data)

    def _finish_chunk_if_full(self) -> None:
        if len(self._chunk) > self._chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        """Write the open chunk, then its message indexes (per channel, by first message)."""
        if not self._chunk_messages:
            return
        self._chunk_count += 1
        data = bytes(self._chunk)
        compressed = _compress(self._compression, data)
        chunk = Chunk(compression='' if self._compression == 'none' else self._compression,
                      data=compressed, message_start_time=self._chunk_start_ns,
                      message_end_time=self._chunk_end_ns,
                      uncompressed_crc=zlib.crc32(data), uncompressed_size=len(data))
        self._flush_records()
        chunk_offset = self._stream.tell()
        chunk.write(self._records)
        chunk_length = self._records.count
        self._flush_records()
        index_offset = self._stream.tell()
        offsets = {}
        parts = []
        position = 0
        for channel_id, pairs in self._chunk_index.items():
            offsets[channel_id] = index_offset + position
            packed = array('Q', pairs)
            if sys.byteorder != 'little':
                packed.byteswap()
            records = packed.tobytes()
            parts.append(_MESSAGE_INDEX_HEADER.pack(Opcode.MESSAGE_INDEX, 6 + len(records),
                                                    channel_id, len(records)))
            parts.append(records)
            position += _MESSAGE_INDEX_HEADER.size + len(records)
        self._records.write(b''.join(parts))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.message_start_time,
            message_end_time=chunk.message_end_time, chunk_start_offset=chunk_offset,
            chunk_length=chunk_length, message_index_offsets=offsets,
            message_index_length=self._records.count, compression=chunk.compression,
            compressed_size=len(compressed), uncompressed_size=len(data)))
        self._flush_records()
        self._start_ns, self._end_ns = self.time_range_ns
        self._message_count += self._chunk_messages
        counts = self._channel_counts
        for channel_id, pairs in self._chunk_index.items():
            counts[channel_id] = counts.get(channel_id, 0) + len(pairs) // 2
        self._chunk = bytearray()
        self._chunk_messages = 0
        self._chunk_start_ns = self._chunk_end_ns = 0
        self._chunk_index = {}

    # -- the summary -----------------------------------------------------------

    def finish(self) -> None:
        """Finish the open chunk, then DataEnd, the summary section, the footer, the magic."""
        self._finish_chunk()
        DataEnd(self._data_crc).write(self._records)
        self._flush_records()
        summary_start = self._stream.tell()
        summary = RecordBuilder()
        offsets = []

        def group(opcode: Opcode, records) -> None:
            begin = summary.count
            for record in records:
                record.write(summary)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=summary.count - begin))

        if self._repeat_definitions:
            group(Opcode.SCHEMA, self._schemas)
            group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=0, channel_count=len(self._channels),
            channel_message_counts=self._channel_counts, chunk_count=self._chunk_count,
            message_count=self._message_count, message_end_time=self._end_ns,
            message_start_time=self._start_ns, metadata_count=self._metadata_count,
            schema_count=len(self._schemas))])
        if self._chunk_size is not None:
            group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        summary_data = summary.end()
        footer_start = 0 if not summary_data else summary_start
        summary_crc = zlib.crc32(_FOOTER_CRC_PREFIX.pack(Opcode.FOOTER, 8 + 8 + 4, footer_start,
                                                         summary_offset_start),
                                 zlib.crc32(summary_data))
        self._stream.write(summary_data)
        Footer(summary_start=footer_start, summary_offset_start=summary_offset_start,
               summary_crc=summary_crc).write(self._records)
        self._flush_records()
        self._stream.write(MAGIC)
