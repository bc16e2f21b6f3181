"""rosbag2-compatible (Jazzy, metadata version 9) MCAP bag writer.

Writes a bag directory ``<dir>/metadata.yaml`` + ``<dir>/<dir name>_0.mcap``
that ``ros2 bag info/play``, Foxglove and the ``rosbags`` package open, laid
out like rosbag2's MCAP storage plugin writes it (docs/design.md section 6):

- profile ``ros2``; one schema per type, encoding ``ros2msg``, data = the
  concatenated ``.msg`` text (:mod:`quad_sim.bag.msgdefs`); one channel per
  topic, ``message_encoding`` ``cdr``, metadata ``offered_qos_profiles``
  (YAML string, version-9 style) and ``topic_type_hash``;
- zstd-compressed chunks with message indexes, chunk and metadata indexes in
  the summary and no attachment index (an empty attachment index group is
  what ``pymcap-cli doctor`` flags);
- on :meth:`BagWriter.close`, a ``rosbag2`` metadata record holding
  ``serialized_metadata`` and the ``metadata.yaml`` file.

Messages are written as the serialized CDR bytes given, never re-encoded,
by :class:`quad_sim.bag.mcap_writer.McapWriter` (the bytes the ``mcap``
package's Writer writes, at a fraction of its cost per message).

That writer, like the ``mcap`` package's, keeps Schema/Channel records in the open chunk and
drops a chunk that has no message, so: topics declared before the first
message are registered at once (they reach the file with the first chunk),
later ones with their first message, and a bag closed without any message is
rewritten unchunked. Every record of the summary is thus also in the data
section, which ``pymcap-cli doctor`` checks. (A topic declared after the last
flushed chunk that never gets a message is listed in ``metadata.yaml`` only.)

Crash safety: records go straight to the OS (no user-space buffer), and a
chunk is finished when it reaches ``chunk_size_bytes`` or when
``flush_interval_s`` of wall-clock time has passed since the last one, so a
recorder killed with SIGKILL leaves a file that
:func:`quad_sim.bag.reader.open_bag` with ``recover=True`` reads up to the
last complete chunk (no summary, no footer, no ``metadata.yaml``). On
SIGINT/SIGTERM the owner calls :meth:`BagWriter.close` from its ``finally``
block (not from inside a signal handler) and the bag is complete.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from mcap import __version__ as MCAP_VERSION

from quad_sim.bag.mcap_writer import COMPRESSIONS, McapWriter
from quad_sim.bag.msgdefs import get_definition, normalize_type_name

#: rosbag2 metadata version written (Jazzy).
METADATA_VERSION = 9
METADATA_FILENAME = 'metadata.yaml'
STORAGE_IDENTIFIER = 'mcap'
ROS_DISTRO = 'jazzy'
SERIALIZATION_FORMAT = 'cdr'
LIBRARY = f'quad_sim.bag/0.2.0 (mcap-python/{MCAP_VERSION} records)'

#: rmw's RMW_DURATION_INFINITE as rosbag2 records it: {sec, nsec} of INT64_MAX ns.
INFINITE_DURATION_NS = 2**63 - 1
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}


# rmw's *_to_str spellings. SYSTEM_DEFAULT resolves to what the DDS layer
# offers and the ROS graph reports for it (what rosbag2 records).
_HISTORY = ('keep_last', 'keep_all', 'unknown')
_RELIABILITY = ('reliable', 'best_effort', 'best_available', 'unknown')
_DURABILITY = ('volatile', 'transient_local', 'best_available', 'unknown')
_LIVELINESS = ('automatic', 'manual_by_topic', 'best_available', 'unknown')
_SYSTEM_DEFAULTS = {
    'history': 'keep_last', 'reliability': 'reliable',
    'durability': 'volatile', 'liveliness': 'automatic',
}


class BagExistsError(FileExistsError):
    """The target bag directory exists and is not empty."""


class BagClosedError(ValueError):
    """An operation was attempted on a closed :class:`BagWriter`."""


class UnknownTopicError(ValueError):
    """A topic is not (or not with that type) part of the bag."""


class InvalidQosError(ValueError):
    """A QoS profile has a value rosbag2 cannot record."""


class _YamlDumper(yaml.SafeDumper):
    """Block-style YAML laid out like yaml-cpp (indented sequences, ``~`` for null)."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        return super().increase_indent(flow, False)

    def ignore_aliases(self, data: Any) -> bool:
        return True  # never '&id001' anchors, even if a dict were shared


_YamlDumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar('tag:yaml.org,2002:null', '~'))


def dump_yaml(data: Any) -> str:
    """Serialize `data` as rosbag2 (yaml-cpp) does, without the trailing newline."""
    text = yaml.dump(data, Dumper=_YamlDumper, default_flow_style=False,
                     sort_keys=False, allow_unicode=True, width=2**16)
    return text.rstrip('\n')


def _duration_dict(ns: int | None) -> dict[str, int]:
    if ns is None or ns >= INFINITE_DURATION_NS:
        return dict(_INFINITE)
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def _duration_ns(value: Mapping[str, int]) -> int | None:
    sec, nsec = int(value['sec']), int(value['nsec'])
    if (sec, nsec) == (_INFINITE['sec'], _INFINITE['nsec']):
        return None
    # Foxy-era "infinite" spellings that rosbag2 also maps to infinite.
    if (sec, nsec) in ((0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF)):
        return None
    return sec * 1_000_000_000 + nsec


@dataclass(frozen=True)
class OfferedQos:
    """A publisher's offered QoS, as rosbag2 stores it (metadata version 9).

    Attributes
    ----------
    history : str
        ``'keep_last'``, ``'keep_all'`` or ``'unknown'`` (what the ROS graph
        reports for remote publishers).
    depth : int
        History depth (0 when unknown).
    reliability : str
        ``'reliable'``, ``'best_effort'``, ``'best_available'`` or ``'unknown'``.
    durability : str
        ``'volatile'``, ``'transient_local'``, ``'best_available'`` or ``'unknown'``.
    deadline_ns, lifespan_ns, liveliness_lease_duration_ns : int or None
        Durations in ns; None means infinite (also what an unspecified, zero,
        duration is offered as by the DDS layer).
    liveliness : str
        ``'automatic'``, ``'manual_by_topic'``, ``'best_available'`` or ``'unknown'``.
    avoid_ros_namespace_conventions : bool
        As in rmw.
    """

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int | None = None
    lifespan_ns: int | None = None
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int | None = None
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise :class:`InvalidQosError` unless every policy is recordable."""
        for field, allowed in (('history', _HISTORY), ('reliability', _RELIABILITY),
                               ('durability', _DURABILITY), ('liveliness', _LIVELINESS)):
            if getattr(self, field) not in allowed:
                raise InvalidQosError(
                    f'QoS {field} {getattr(self, field)!r} is not one of {allowed}')
        if not isinstance(self.depth, int) or self.depth < 0:
            raise InvalidQosError(f'QoS depth must be a non-negative int, got {self.depth!r}')
        for field in ('deadline_ns', 'lifespan_ns', 'liveliness_lease_duration_ns'):
            value = getattr(self, field)
            if value is not None and (not isinstance(value, int) or value < 0):
                raise InvalidQosError(f'QoS {field} must be None or an int >= 0, got {value!r}')

    @classmethod
    def from_rclpy(cls, profile: Any) -> OfferedQos:
        """Convert an ``rclpy.qos.QoSProfile`` (duck-typed; rclpy is not imported).

        ``SYSTEM_DEFAULT`` policies become the DDS defaults and zero
        (unspecified) durations become infinite, which is what a subscriber
        such as ``ros2 bag record`` sees offered.
        """
        def policy(name: str) -> str:
            value = getattr(profile, name).name.lower()
            return _SYSTEM_DEFAULTS[name] if value == 'system_default' else value

        def duration(name: str) -> int | None:
            ns = int(getattr(profile, name).nanoseconds)
            return None if ns == 0 or ns >= INFINITE_DURATION_NS else ns

        return cls(
            history=policy('history'),
            depth=int(profile.depth),
            reliability=policy('reliability'),
            durability=policy('durability'),
            deadline_ns=duration('deadline'),
            lifespan_ns=duration('lifespan'),
            liveliness=policy('liveliness'),
            liveliness_lease_duration_ns=duration('liveliness_lease_duration'),
            avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> OfferedQos:
        """Parse one rosbag2 QoS entry (version 9 strings or version <= 8 ints)."""
        def policy(name: str, names: tuple[str, ...]) -> str:
            value = data[name]
            if isinstance(value, int):
                # rmw enum order: SYSTEM_DEFAULT, then the policies, UNKNOWN last-ish.
                by_number = {
                    'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
                    'reliability': ('system_default', 'reliable', 'best_effort', 'unknown',
                                    'best_available'),
                    'durability': ('system_default', 'transient_local', 'volatile', 'unknown',
                                   'best_available'),
                    'liveliness': ('system_default', 'automatic', '', 'manual_by_topic',
                                   'unknown', 'best_available'),
                }[name]
                value = by_number[value] if 0 <= value < len(by_number) else 'unknown'
            value = str(value).lower()
            value = _SYSTEM_DEFAULTS[name] if value == 'system_default' else value
            return value if value in names else 'unknown'

        try:
            return cls(
                history=policy('history', _HISTORY),
                depth=int(data['depth']),
                reliability=policy('reliability', _RELIABILITY),
                durability=policy('durability', _DURABILITY),
                deadline_ns=_duration_ns(data['deadline']),
                lifespan_ns=_duration_ns(data['lifespan']),
                liveliness=policy('liveliness', _LIVELINESS),
                liveliness_lease_duration_ns=_duration_ns(data['liveliness_lease_duration']),
                avoid_ros_namespace_conventions=bool(data['avoid_ros_namespace_conventions']),
            )
        except (KeyError, TypeError) as err:
            raise InvalidQosError(f'malformed QoS entry {dict(data)!r}: {err!r}') from None

    def to_dict(self) -> dict[str, Any]:
        """A fresh rosbag2 version-9 QoS mapping (key order as rosbag2 writes it)."""
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': _duration_dict(self.deadline_ns),
            'lifespan': _duration_dict(self.lifespan_ns),
            'liveliness': self.liveliness,
            'liveliness_lease_duration': _duration_dict(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }


def as_offered_qos(qos: Any) -> tuple[OfferedQos, ...]:
    """Normalize None, an :class:`OfferedQos`, an rclpy profile or a sequence of them."""
    if qos is None:
        return (OfferedQos(),)
    if isinstance(qos, OfferedQos):
        return (qos,)
    if hasattr(qos, 'reliability') and hasattr(qos, 'history'):
        return (OfferedQos.from_rclpy(qos),)
    if isinstance(qos, Iterable) and not isinstance(qos, (str, bytes, Mapping)):
        return tuple(p for item in qos for p in as_offered_qos(item))
    raise TypeError(f'qos must be an OfferedQos, an rclpy QoSProfile or a list of them, '
                    f'got {type(qos).__name__}')


def serialize_qos_profiles(profiles: Iterable[OfferedQos]) -> str:
    """The channel-metadata string ``offered_qos_profiles`` (yaml-cpp ``Dump``)."""
    items = [p.to_dict() for p in profiles]
    return dump_yaml(items) if items else '[]'


@dataclass
class _Topic:
    name: str
    type_name: str
    type_hash: str
    qos: tuple[OfferedQos, ...]
    serialization_format: str
    channel_id: int | None = None  # None until registered with the MCAP writer
    message_count: int = 0


class _UnbufferedSink:
    """File-like sink that hands each write straight to the OS.

    No user-space buffering (the mcap package's Writer would wrap a raw file
    in a BufferedWriter) means every finished chunk is in the page cache, so it survives
    SIGKILL of this process.
    """

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def truncate(self) -> None:
        """Discard everything written (to rewrite the file from its start)."""
        os.ftruncate(self._fd, 0)
        os.lseek(self._fd, 0, os.SEEK_SET)
        self._pos = 0

    def flush(self) -> None:
        """Nothing is buffered here."""

    def close(self, sync: bool = True) -> None:
        if self._fd < 0:
            return
        try:
            if sync:
                os.fsync(self._fd)
        finally:
            os.close(self._fd)
            self._fd = -1


class BagWriter:
    """Write a rosbag2 (Jazzy) MCAP bag directory.

    Parameters
    ----------
    bag_dir : str or os.PathLike
        Bag directory to create. An existing empty directory is used; an
        existing non-empty one is refused (:class:`BagExistsError`).
    chunk_size_bytes : int, optional
        Uncompressed size at which a chunk is finished and written (default
        1 MiB). Bounds what a SIGKILL can lose.
    flush_interval_s : float or None, optional
        Also finish the open chunk once this much wall-clock time has passed
        since the last one (default 1 s; 0 = after every message; None = by
        size only). Bounds what a SIGKILL can lose in slow recordings.
    compression : {'zstd', 'lz4', 'none'}, optional
        Chunk compression (default zstd, as docs/design.md section 6 asks).
    custom_data : mapping of str to str, optional
        rosbag2 ``custom_data`` entries.
    ros_distro : str, optional
        Value of ``ros_distro`` (default ``'jazzy'``).

    Notes
    -----
    Methods are thread-safe (one lock). Do not call them from a signal
    handler: let the handler stop the loop and close in ``finally``, as
    rclpy's SIGINT/SIGTERM handling does.

    Examples
    --------
    >>> from rclpy.serialization import serialize_message  # doctest: +SKIP
    >>> with BagWriter('runs/demo/bag') as bag:  # doctest: +SKIP
    ...     bag.add_topic('/quad/odom', 'nav_msgs/msg/Odometry')
    ...     bag.write('/quad/odom', serialize_message(odom), log_time_ns=2_000_000)
    """

    def __init__(self, bag_dir: str | os.PathLike[str], *,
                 chunk_size_bytes: int = 1024 * 1024,
                 flush_interval_s: float | None = 1.0,
                 compression: str = 'zstd',
                 custom_data: Mapping[str, str] | None = None,
                 ros_distro: str = ROS_DISTRO) -> None:
        if not isinstance(chunk_size_bytes, int) or chunk_size_bytes <= 0:
            raise ValueError(f'chunk_size_bytes must be a positive int, got {chunk_size_bytes!r}')
        if flush_interval_s is not None and not flush_interval_s >= 0:
            raise ValueError(f'flush_interval_s must be None or >= 0, got {flush_interval_s!r}')
        if compression not in COMPRESSIONS:
            raise ValueError(f'compression must be one of {sorted(COMPRESSIONS)}, '
                             f'got {compression!r}')
        self.bag_dir = Path(bag_dir)
        self.custom_data = dict(custom_data) if custom_data else None
        self.ros_distro = ros_distro
        self._flush_interval_s = flush_interval_s
        self._prepare_directory()
        self.mcap_path = self.bag_dir / f'{self.bag_dir.name}_0.mcap'
        self._lock = threading.Lock()
        self._topics: dict[str, _Topic] = {}
        self._schema_ids: dict[str, int] = {}
        self._closed = False
        self._compression = compression
        self._sink = _UnbufferedSink(self.mcap_path)
        self._writer = self._new_writer(chunk_size_bytes=chunk_size_bytes)
        self._last_flush = time.monotonic()

    def _new_writer(self, chunk_size_bytes: int | None) -> McapWriter:
        """Start an MCAP writer on the sink; ``None`` = unchunked (empty bags)."""
        writer = McapWriter(
            self._sink, chunk_size=chunk_size_bytes, compression=self._compression,
            # An empty summary group still gets a summary offset, which
            # `pymcap-cli doctor` reports; an empty bag may have no topics.
            repeat_definitions=chunk_size_bytes is not None or bool(self._topics))
        writer.start(profile='ros2', library=LIBRARY)
        return writer

    def _prepare_directory(self) -> None:
        if self.bag_dir.exists():
            if not self.bag_dir.is_dir():
                raise BagExistsError(f'cannot create bag directory {self.bag_dir}: '
                                     'a file with that name exists')
            entries = sorted(p.name for p in self.bag_dir.iterdir())
            if entries:
                shown = ', '.join(entries[:5]) + (', ...' if len(entries) > 5 else '')
                raise BagExistsError(
                    f'refusing to overwrite bag directory {self.bag_dir}: it is not empty '
                    f'({shown}); choose a new directory or remove it')
        else:
            self.bag_dir.mkdir(parents=True)

    # -- topics ----------------------------------------------------------------

    def add_topic(self, name: str, type_name: str, qos: Any = None, *,
                  serialization_format: str = SERIALIZATION_FORMAT) -> None:
        """Declare a topic before writing to it.

        Parameters
        ----------
        name : str
            Fully qualified topic name (``/quad/odom``).
        type_name : str
            ``pkg/msg/Type`` (``pkg/Type`` is accepted and normalized).
        qos : OfferedQos, rclpy QoSProfile, sequence of them, or None
            QoS the publisher(s) offer; default: reliable, volatile, keep_last 10.
        serialization_format : str, optional
            Channel message encoding, ``'cdr'``.

        Raises
        ------
        ValueError
            If the name is not absolute.
        UnknownTopicError
            If the topic was already added with another type.
        quad_sim.bag.msgdefs.MessageDefinitionNotFoundError
            If the type's ``.msg``/``.json`` files are not installed.
        """
        if not isinstance(name, str) or not name.startswith('/') or len(name) < 2:
            raise ValueError(f'topic name must be fully qualified (start with "/"), got {name!r}')
        type_name = normalize_type_name(type_name)
        profiles = as_offered_qos(qos)
        with self._lock:
            self._check_open()
            existing = self._topics.get(name)
            if existing is not None:
                if existing.type_name != type_name:
                    raise UnknownTopicError(
                        f'topic {name} already added with type {existing.type_name}, '
                        f'not {type_name}')
                return  # same topic again: nothing to do (rosbag2 only warns)
            definition = get_definition(type_name)
            topic = _Topic(name, type_name, definition.type_hash, profiles, serialization_format)
            self._topics[name] = topic
            if self._writer.message_count == 0:
                self._register(topic)
            # Later topics are registered with their first message (see _register).

    def _register(self, topic: _Topic) -> None:
        """Add the topic's schema and channel to the MCAP writer.

        The Python writer buffers Schema/Channel records in the open chunk and
        drops a chunk without messages, so a record must travel with a message
        to reach the data section: topics declared before the first message
        ride in the first chunk, later ones in the chunk of their own first
        message.
        """
        schema_id = self._schema_ids.get(topic.type_name)
        if schema_id is None:
            definition = get_definition(topic.type_name)
            schema_id = self._writer.register_schema(
                name=topic.type_name, encoding=definition.encoding,
                data=definition.text.encode('utf-8'))
            self._schema_ids[topic.type_name] = schema_id
        topic.channel_id = self._writer.register_channel(
            topic=topic.name, message_encoding=topic.serialization_format, schema_id=schema_id,
            metadata={
                'offered_qos_profiles': serialize_qos_profiles(topic.qos),
                'topic_type_hash': topic.type_hash,
            })

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> ``pkg/msg/Type`` of the declared topics."""
        return {t.name: t.type_name for t in self._topics.values()}

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._writer.message_count

    # -- messages --------------------------------------------------------------

    def write(self, topic: str, data: bytes | bytearray | memoryview, log_time_ns: int,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Append one serialized message.

        Parameters
        ----------
        topic : str
            A topic declared with :meth:`add_topic`.
        data : bytes-like
            The CDR bytes exactly as published (``serialize_message`` output or
            a ``raw=True`` subscription's payload). Written unchanged.
        log_time_ns : int
            Receive time in ns (sim time when recording sim time); replay
            schedules by it.
        publish_time_ns : int, optional
            Send time in ns; defaults to `log_time_ns`.
        sequence : int, optional
            Publisher sequence number (0 if unknown).

        Raises
        ------
        UnknownTopicError
            If the topic was not added.
        TypeError
            If `data` is not bytes-like (e.g. a message object).
        ValueError
            If a time is negative or does not fit in uint64.
        BagClosedError
            After :meth:`close`.
        """
        if type(data) is not bytes:
            if not isinstance(data, (bytes, bytearray, memoryview)):
                raise TypeError(f'data for {topic} must be serialized bytes, got '
                                f'{type(data).__name__}; use '
                                'rclpy.serialization.serialize_message')
            data = bytes(data)
        publish_time_ns = log_time_ns if publish_time_ns is None else publish_time_ns
        # The common case in one test per time; the loop only to say which is wrong.
        if not (type(log_time_ns) is int and type(publish_time_ns) is int
                and 0 <= log_time_ns < 2**64 and 0 <= publish_time_ns < 2**64):
            for label, value in (('log_time_ns', log_time_ns),
                                 ('publish_time_ns', publish_time_ns)):
                if not isinstance(value, int) or not 0 <= value < 2**64:
                    raise ValueError(f'{label} for {topic} must be an int in [0, 2**64), '
                                     f'got {value!r}')
        with self._lock:
            self._check_open()
            entry = self._topics.get(topic)
            if entry is None:
                raise UnknownTopicError(f'topic {topic} was not added to {self.bag_dir}; '
                                        'call add_topic() first')
            if entry.channel_id is None:
                self._register(entry)
            self._writer.add_message(entry.channel_id, log_time_ns, data, publish_time_ns,
                                     sequence & 0xFFFFFFFF)
            entry.message_count += 1
            if self._flush_interval_s is not None:
                now = time.monotonic()
                if now - self._last_flush >= self._flush_interval_s:
                    self._writer.flush()
                    self._last_flush = now

    def flush(self) -> None:
        """Finish the open chunk now, so that everything written so far is on disk."""
        with self._lock:
            self._check_open()
            self._writer.flush()
            self._last_flush = time.monotonic()

    # -- closing ---------------------------------------------------------------

    def metadata(self) -> dict[str, Any]:
        """The rosbag2 ``BagMetadata`` mapping (version 9) for what was written so far.

        Every nested mapping is a fresh object, so YAML output has no anchors.
        """
        time_range = self._writer.time_range_ns
        if time_range is None:
            # rosbag2 leaves starting_time at time_point::max() when nothing was recorded.
            start_ns, duration_ns = INFINITE_DURATION_NS, 0
        else:
            start_ns, duration_ns = time_range[0], time_range[1] - time_range[0]
        message_count = self._writer.message_count
        file_name = self.mcap_path.name
        return {
            'version': METADATA_VERSION,
            'storage_identifier': STORAGE_IDENTIFIER,
            'duration': {'nanoseconds': duration_ns},
            'starting_time': {'nanoseconds_since_epoch': start_ns},
            'message_count': message_count,
            'topics_with_message_count': [
                {
                    'topic_metadata': {
                        'name': t.name,
                        'type': t.type_name,
                        'serialization_format': t.serialization_format,
                        'offered_qos_profiles': [p.to_dict() for p in t.qos],
                        'type_description_hash': t.type_hash,
                    },
                    'message_count': t.message_count,
                }
                for t in self._topics.values()
            ],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [file_name],
            'files': [
                {
                    'path': file_name,
                    'starting_time': {'nanoseconds_since_epoch': start_ns},
                    'duration': {'nanoseconds': duration_ns},
                    'message_count': message_count,
                },
            ],
            'custom_data': dict(self.custom_data) if self.custom_data else None,
            'ros_distro': self.ros_distro,
        }

    def close(self) -> None:
        """Finish the MCAP file and write ``metadata.yaml``. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                metadata = self.metadata()
                if self._writer.message_count == 0:
                    # Nothing flushed the definitions out of the open chunk: write
                    # the file again, unchunked, so that they reach the data section.
                    self._sink.truncate()
                    self._writer = self._new_writer(chunk_size_bytes=None)
                    for topic in self._topics.values():
                        topic.channel_id = None
                    self._schema_ids.clear()
                    for topic in self._topics.values():
                        self._register(topic)
                elif self._writer.open_chunk_messages:
                    # Topics declared after the last flush that never got a message
                    # ride in the final chunk; with no open chunk they appear in
                    # metadata.yaml only (a channel must not be in the summary alone).
                    for topic in self._topics.values():
                        if topic.channel_id is None:
                            self._register(topic)
                # Finish the last chunk first so the rosbag2 record follows all data.
                self._writer.flush()
                self._writer.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(metadata)})
                self._writer.finish()
            finally:
                self._sink.close()
            text = dump_yaml({'rosbag2_bagfile_information': metadata}) + '\n'
            tmp = self.bag_dir / (METADATA_FILENAME + '.tmp')
            tmp.write_text(text, encoding='utf-8')
            os.replace(tmp, self.bag_dir / METADATA_FILENAME)

    @property
    def closed(self) -> bool:
        """True once :meth:`close` ran."""
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise BagClosedError(f'bag {self.bag_dir} is closed')

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
