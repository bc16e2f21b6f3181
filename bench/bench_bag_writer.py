#!/usr/bin/env python3
"""Benchmark: the bag writer's cost per message, against the mcap package's Writer (not a test).

Writes the messages of ``--ticks`` lockstep ticks (the contract's topics at
their rates: per 2 ms tick /clock, both odometries, rotor speeds and the
wrench, every fifth tick the seven 100 Hz outputs, every tenth the two 50 Hz
ground truths; the recorder's real mix and sizes) through:

- ``mcap Writer``: the ``mcap`` package's ``Writer``, configured as
  ``quad_sim.bag.writer`` used it until it got its own (the reference its
  test holds byte for byte);
- ``McapWriter``: :class:`quad_sim.bag.mcap_writer.McapWriter`, the same
  bytes;
- ``BagWriter.write``: the whole path a recorded message takes
  (:class:`quad_sim.bag.writer.BagWriter`: checks, lock, counts, a file),

alternated ``--repeats`` times in this process, in-memory streams for the
first two. Prints microseconds per message (best of the repeats, zstd
chunks of 1 MiB as recorded) and the ratio to the mcap package's writer.

Usage::

    . scripts/env.sh && python bench/bench_bag_writer.py [--ticks N] [--repeats R] [--json F]
"""

from __future__ import annotations

import argparse
import io
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchlib  # noqa: E402
from bench_recorder import _messages  # noqa: E402

TICK_NS = 2_000_000


def tick_messages(ticks: int) -> list[tuple[str, str, bytes, int]]:
    """(topic, type, CDR bytes, stamp ns) of ``ticks`` ticks, in publication order."""
    from quad_common.topics import TOPIC_TYPES
    every = {'/quad/true_mass': 10, '/quad/true_disturbance': 10}
    for name in ('/quad/mass_estimate', '/quad/disturbance_estimate',
                 '/quad/attitude_setpoint', '/quad/thrust_setpoint',
                 '/quad/position_controller/tracking_errors',
                 '/quad/position_controller/altitude_terms'):
        every[name] = 5
    out = []
    template = _messages(0)
    for tick in range(ticks):
        stamp = tick * TICK_NS
        for topic in (*template, '/quad/ground_truth/odom'):
            if tick % every.get(topic, 1):
                continue
            data = template.get(topic, template['/quad/odom'])[1]
            # The stamp is the message's first field after the 4-byte CDR header.
            data = data[:4] + (stamp // 10**9).to_bytes(4, 'little') + \
                (stamp % 10**9).to_bytes(4, 'little') + data[12:]
            out.append((topic, TOPIC_TYPES[topic], data, stamp))
    return out


def _mcap_package(messages) -> float:
    from mcap.writer import CompressionType, IndexType, Writer
    writer = Writer(io.BytesIO(), chunk_size=1024 * 1024, compression=CompressionType.ZSTD,
                    index_types=IndexType.CHUNK | IndexType.MESSAGE | IndexType.METADATA,
                    enable_crcs=True, enable_data_crcs=True)
    writer.start(profile='ros2', library='bench')
    channels = _channels(messages, writer)
    add = writer.add_message
    t0 = time.perf_counter()
    for topic, _, data, stamp in messages:
        add(channel_id=channels[topic], log_time=stamp, data=data, publish_time=stamp,
            sequence=0)
    writer.finish()
    return time.perf_counter() - t0


def _ours(messages) -> float:
    from quad_sim.bag.mcap_writer import McapWriter
    writer = McapWriter(io.BytesIO())
    writer.start(profile='ros2', library='bench')
    channels = _channels(messages, writer)
    add = writer.add_message
    t0 = time.perf_counter()
    for topic, _, data, stamp in messages:
        add(channels[topic], stamp, data, stamp, 0)
    writer.finish()
    return time.perf_counter() - t0


def _bag_writer(messages, root: Path, tag: str) -> float:
    from quad_sim.bag.writer import BagWriter
    bag = BagWriter(root / tag)
    for topic, type_name in {m[0]: m[1] for m in messages}.items():
        bag.add_topic(topic, type_name)
    write = bag.write
    t0 = time.perf_counter()
    for topic, _, data, stamp in messages:
        write(topic, data, stamp)
    bag.close()
    return time.perf_counter() - t0


def _channels(messages, writer) -> dict[str, int]:
    schema = writer.register_schema(name='s', encoding='ros2msg', data=b'')
    return {topic: writer.register_channel(topic=topic, message_encoding='cdr',
                                           schema_id=schema, metadata={})
            for topic in dict.fromkeys(m[0] for m in messages)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--ticks', type=int, default=20_000, help='lockstep ticks of messages')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--json', type=Path, help='write the figures here')
    args = parser.parse_args(argv)
    messages = tick_messages(args.ticks)
    n = len(messages)
    times: dict[str, list[float]] = {'mcap Writer': [], 'McapWriter': [], 'BagWriter.write': []}
    with tempfile.TemporaryDirectory(prefix='quad_bench_writer_') as tmp:
        for repeat in range(args.repeats):
            times['mcap Writer'].append(_mcap_package(messages))
            times['McapWriter'].append(_ours(messages))
            times['BagWriter.write'].append(_bag_writer(messages, Path(tmp), f'bag{repeat}'))
    us = {name: 1e6 * min(t) / n for name, t in times.items()}
    print(f'{n} messages of {args.ticks} lockstep ticks ({n / args.ticks:.1f} per tick), '
          f'zstd chunks of 1 MiB, best of {args.repeats}')
    print(f'{"writer":<18}{"us/message":>11}{"us/tick":>9}   all runs (us/message)')
    for name, value in us.items():
        runs = ', '.join(f'{1e6 * t / n:.2f}' for t in times[name])
        print(f'{name:<18}{value:>11.2f}{value * n / args.ticks:>9.1f}   {runs}')
    ratio = us['mcap Writer'] / us['McapWriter']
    print(f'McapWriter / mcap Writer: {ratio:.2f}x less time per message')
    benchlib.write_json(args.json, {'messages': n, 'ticks': args.ticks,
                                    'us_per_message': us, 'speedup': ratio})
    return 0


if __name__ == '__main__':
    sys.exit(main())
