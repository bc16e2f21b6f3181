"""quad_sim.bag.mcap_writer writes the bytes the mcap package's own Writer writes.

The reference is ``mcap.writer.Writer`` configured as the bag writer used it
before (CRCs and data CRCs, statistics, summary offsets, chunk, message and
metadata indexes, no attachment index); both writers get the same calls and
their files must be equal byte for byte, then read back by the mcap reader.
"""

import io
import random

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from quad_sim.bag.mcap_writer import McapWriter

COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
               'none': CompressionType.NONE}


class _Pair:
    """The same calls on our writer and on the mcap package's."""

    def __init__(self, chunk_size, compression='zstd', repeat_definitions=True):
        self.ours_stream, self.theirs_stream = io.BytesIO(), io.BytesIO()
        self.ours = McapWriter(self.ours_stream, chunk_size=chunk_size, compression=compression,
                               repeat_definitions=repeat_definitions)
        chunked = chunk_size is not None
        self.theirs = Writer(
            self.theirs_stream, chunk_size=chunk_size or 1, compression=COMPRESSION[compression],
            index_types=(IndexType.CHUNK | IndexType.MESSAGE | IndexType.METADATA
                         if chunked else IndexType.METADATA),
            repeat_channels=repeat_definitions, repeat_schemas=repeat_definitions,
            use_chunking=chunked, use_statistics=True, use_summary_offsets=True,
            enable_crcs=True, enable_data_crcs=True)

    def __getattr__(self, name):
        def both(*args, **kwargs):
            results = (getattr(self.ours, name)(*args, **kwargs),
                       getattr(self.theirs, name)(*args, **kwargs))
            assert results[0] == results[1], (name, results)
            return results[0]
        return both

    def files(self):
        return self.ours_stream.getvalue(), self.theirs_stream.getvalue()


def _define(pair, topics):
    schema = pair.register_schema(name='geometry_msgs/msg/Vector3', encoding='ros2msg',
                                  data=b'float64 x\nfloat64 y\nfloat64 z\n')
    return [pair.register_channel(topic=t, message_encoding='cdr', schema_id=schema,
                                  metadata={'offered_qos_profiles': '- history: keep_last',
                                            'topic_type_hash': 'RIHS01_00'})
            for t in topics]


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_many_messages_over_several_chunks_and_flushes_give_the_same_file(compression):
    rng = random.Random(7)
    pair = _Pair(chunk_size=4096, compression=compression)
    pair.start(profile='ros2', library='test')
    channels = _define(pair, ['/a', '/b', '/c'])
    late = None
    for i in range(3000):
        if i == 1500:
            # A topic registered mid-run rides in the chunk of its first message.
            (late,) = _define(pair, ['/late'])
        channel = rng.choice(channels + ([late] if late else []))
        # Out-of-order log times move a chunk's and the file's start and end.
        log_time = max(0, i * 2_000_000 + rng.randint(-5_000_000, 5_000_000))
        data = rng.randbytes(rng.randint(0, 700))
        pair.add_message(channel_id=channel, log_time=log_time, data=data,
                         publish_time=log_time + 1, sequence=i & 0xFFFFFFFF)
        if i % 777 == 0:
            pair.flush()
    pair.flush()
    pair.add_metadata('rosbag2', {'serialized_metadata': 'version: 9\n'})
    pair.finish()
    ours, theirs = pair.files()
    assert ours == theirs
    reader = make_reader(io.BytesIO(ours))
    summary = reader.get_summary()
    assert summary.statistics.message_count == 3000
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 10
    assert sum(1 for _ in reader.iter_messages()) == 3000


def test_one_message_and_no_flush_give_the_same_file():
    pair = _Pair(chunk_size=1024 * 1024)
    pair.start(profile='ros2', library='quad_sim.bag')
    (channel,) = _define(pair, ['/quad/odom'])
    pair.add_message(channel_id=channel, log_time=0, data=b'\x00\x01\x00\x00', publish_time=0)
    pair.add_metadata('rosbag2', {'serialized_metadata': 'x'})
    pair.finish()
    ours, theirs = pair.files()
    assert ours == theirs


def test_an_unchunked_file_without_messages_gives_the_same_file():
    """What the bag writer writes for a bag closed before its first message."""
    pair = _Pair(chunk_size=None, repeat_definitions=True)
    pair.start(profile='ros2', library='quad_sim.bag')
    _define(pair, ['/quad/odom', '/clock'])
    pair.add_metadata('rosbag2', {'serialized_metadata': 'message_count: 0\n'})
    pair.finish()
    ours, theirs = pair.files()
    assert ours == theirs
    summary = make_reader(io.BytesIO(ours)).get_summary()
    assert len(summary.channels) == 2 and summary.statistics.message_count == 0


def test_an_unchunked_file_without_topics_gives_the_same_file():
    pair = _Pair(chunk_size=None, repeat_definitions=False)
    pair.start(profile='ros2', library='quad_sim.bag')
    pair.add_metadata('rosbag2', {'serialized_metadata': ''})
    pair.finish()
    ours, theirs = pair.files()
    assert ours == theirs


def test_the_open_chunk_counts_its_messages_until_it_is_written():
    writer = McapWriter(io.BytesIO(), chunk_size=1000)
    writer.start(profile='ros2', library='test')
    schema = writer.register_schema('s', 'ros2msg', b'')
    channel = writer.register_channel('/a', 'cdr', schema, {})
    writer.add_message(channel, 1, b'x' * 10, 1)
    writer.add_message(channel, 2, b'x' * 10, 2)
    assert writer.open_chunk_messages == 2
    writer.add_message(channel, 3, b'x' * 1000, 3)   # over the chunk size: written
    assert writer.open_chunk_messages == 0
    writer.add_message(channel, 0, b'x', 4)      # earlier than all: in the open chunk
    assert writer.message_count == 4 and writer.time_range_ns == (0, 3)
    writer.flush()
    assert writer.open_chunk_messages == 0
    assert writer.message_count == 4 and writer.time_range_ns == (0, 3)


def test_an_unchunked_file_refuses_messages():
    writer = McapWriter(io.BytesIO(), chunk_size=None)
    writer.start(profile='ros2', library='test')
    assert writer.message_count == 0 and writer.time_range_ns is None
    with pytest.raises(ValueError, match='unchunked file takes no messages'):
        writer.add_message(1, 0, b'x', 0)


def test_an_unknown_compression_is_refused():
    with pytest.raises(ValueError, match='compression must be one of'):
        McapWriter(io.BytesIO(), compression='gzip')
