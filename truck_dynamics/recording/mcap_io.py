"""MCAP files in the rosbag2 layout: a non-blocking recorder, a reader and a summary.

The files written here carry what ``rosbag2_storage_mcap`` (ROS 2 Jazzy) writes, so
Foxglove, rerun and ``ros2 bag`` open them:

* header profile ``ros2`` and a library string;
* one schema per message type, encoding ``ros2msg``, named like
  ``sensor_msgs/msg/JointState``, whose data is the full ``.msg`` text of the type
  followed by each dependency after a ``=====...`` / ``MSG: pkg/Name`` separator,
  depth first and in sorted order, exactly as ``rosbag2_cpp``'s
  ``LocalMessageDefinitionSource`` builds it from the installed ``.msg`` files;
* one channel per topic, message encoding ``cdr``, with channel metadata
  ``offered_qos_profiles`` (the YAML rosbag2 Jazzy writes, policies as strings) and
  ``topic_type_hash`` (``RIHS01_...``, read from the installed ``<Name>.json`` type
  description);
* a ``rosbag2`` metadata record with ``ROS_DISTRO``.

The recorder never blocks the caller: :meth:`McapRecorder.write` appends to a queue and
returns; a background thread serialises (``rclpy.serialization.serialize_message``),
writes, and every ``flush_period`` seconds closes the open chunk and flushes the file,
so a writer killed with ``SIGKILL`` loses at most about ``flush_period`` seconds of
data. :func:`read_messages` and :func:`summarize` read complete files through the
summary section and truncated files (writer killed) by a linear scan that stops at the
last complete record.

``rclpy`` and the message packages are imported lazily, only where a message has to be
built, serialised or deserialised.
"""
from __future__ import annotations

import atexit
import collections
import dataclasses
import functools
import importlib
import json
import logging
import os
import re
import struct
import sys
import threading
import time
from typing import Any, Dict, Iterable, Iterator, List, Mapping, NamedTuple, Optional, Tuple, Union

_LOG = logging.getLogger(__name__)

MCAP_MAGIC = b"\x89MCAP0\r\n"
_OPCODE_FOOTER = 0x02
_FOOTER_RECORD_SIZE = 1 + 8 + 20  # opcode, length, summary_start, summary_offset_start, crc
_DEFINITION_SEPARATOR = "=" * 80 + "\n"

PROFILE_ROS2 = "ros2"
SCHEMA_ENCODING_ROS2MSG = "ros2msg"
MESSAGE_ENCODING_CDR = "cdr"
PARAMETER_EVENTS_TOPIC = "/parameter_events"
PARAMETER_EVENT_TYPE = "rcl_interfaces/msg/ParameterEvent"

__all__ = [
    "MCAP_MAGIC",
    "PARAMETER_EVENTS_TOPIC",
    "PARAMETER_EVENT_TYPE",
    "McapFormatError",
    "McapRecord",
    "McapRecorder",
    "McapSummary",
    "RecorderStats",
    "TopicSummary",
    "message_definition",
    "parameter_event_msg",
    "qos_profiles_yaml",
    "read_messages",
    "repair",
    "summarize",
    "to_rclpy_message",
    "type_hash",
]


class McapFormatError(ValueError):
    """A file cannot be read as an MCAP recording of ROS 2 messages.

    Raised for an empty file, a file that is not MCAP, corrupt data, or a channel whose
    schema / message encoding cannot be decoded (only ``ros2msg`` + ``cdr`` can).

    Parameters
    ----------
    path : str
        The file concerned; it is part of the message.
    problem : str
        What is wrong.
    """

    def __init__(self, path: Union[str, os.PathLike], problem: str):
        self.path = os.fspath(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


# --------------------------------------------------------------------------------------
# Type names, message definitions, type hashes
# --------------------------------------------------------------------------------------

_NAME = r"[A-Za-z][A-Za-z0-9_]*"
_TYPE_RE = re.compile(rf"^({_NAME})/(?:({_NAME})/)?({_NAME})$")
# The regular expression rosbag2_cpp uses to find field types in a .msg text.
_MSG_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})
_MAX_DEFINITION_DEPTH = 50


def _split_type(type_name: str) -> Tuple[str, str, str]:
    """Split ``pkg/msg/Name`` or ``pkg/Name`` into ``(pkg, "msg", Name)``."""
    match = _TYPE_RE.match(type_name)
    if match is None:
        raise ValueError(
            f"invalid ROS type name {type_name!r}: expected 'package/msg/Name' or 'package/Name'")
    pkg, ns, name = match.groups()
    return pkg, ns or "msg", name


def _full_type_name(type_name: str) -> str:
    pkg, ns, name = _split_type(type_name)
    return f"{pkg}/{ns}/{name}"


@functools.lru_cache(maxsize=None)
def _share_dir(package: str) -> str:
    """The installed ``share/<package>`` folder (ament index first, then the prefixes)."""
    candidates: List[str] = []
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:  # pragma: no cover - ament_index_python comes with rclpy
        get_package_share_directory = None
    if get_package_share_directory is not None:
        try:
            candidates.append(get_package_share_directory(package))
        except Exception:  # noqa: BLE001 - not found, or AMENT_PREFIX_PATH unset
            pass
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes += [sys.prefix, sys.base_prefix]
    candidates += [os.path.join(p, "share", package) for p in prefixes]
    for candidate in candidates:
        if os.path.isdir(candidate):
            return candidate
    raise LookupError(
        f"ROS package {package!r} is not installed: no share directory in {candidates}")


@functools.lru_cache(maxsize=None)
def _load_msg_spec(type_name: str) -> Tuple[str, Tuple[str, ...]]:
    """Text of an installed ``.msg`` file and the types it depends on (rosbag2's rules)."""
    pkg, ns, name = _split_type(type_name)
    path = os.path.join(_share_dir(pkg), ns, name + ".msg")
    try:
        with open(path, "rb") as fh:
            text = fh.read().decode("utf-8")
    except FileNotFoundError:
        raise LookupError(f"no message definition for {type_name!r}: {path} does not exist") from None
    deps = set()
    for match in _MSG_FIELD_TYPE_RE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVE_TYPES:
            continue
        deps.add(field_type if "/" in field_type else f"{pkg}/{field_type}")
    return text, tuple(sorted(deps))


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """Full ``ros2msg`` schema text of a message type, as rosbag2 stores it.

    Parameters
    ----------
    type_name : str
        ``"sensor_msgs/msg/JointState"`` (or ``"sensor_msgs/JointState"``).

    Returns
    -------
    str
        The type's ``.msg`` text, then for every (transitive) dependency, depth first
        and in sorted order, ``"\\n" + "=" * 80 + "\\nMSG: pkg/Name\\n"`` and its text.

    Raises
    ------
    LookupError
        If the package or a ``.msg`` file is not installed.
    ValueError
        For a malformed type name.
    """
    seen = set()

    def append_recursive(name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f"reached maximum recursion depth resolving {type_name!r}")
        text, deps = _load_msg_spec(name)
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                text += "\n" + _DEFINITION_SEPARATOR + f"MSG: {dep}\n" + append_recursive(dep, depth - 1)
        return text

    return append_recursive(type_name, _MAX_DEFINITION_DEPTH)


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """RIHS01 type hash of an installed message type (``""`` when unavailable).

    Read from the ``"type_hashes"`` list of ``share/<pkg>/msg/<Name>.json``, the type
    description the Jazzy interface generators install.

    Parameters
    ----------
    type_name : str
        ``"sensor_msgs/msg/JointState"``.

    Returns
    -------
    str
        ``"RIHS01_<64 hex digits>"``, or ``""`` if no type description is installed.
    """
    full = _full_type_name(type_name)
    pkg, ns, name = _split_type(type_name)
    try:
        path = os.path.join(_share_dir(pkg), ns, name + ".json")
        with open(path, encoding="utf-8") as fh:
            description = json.load(fh)
    except (LookupError, OSError, ValueError):
        return ""
    for entry in description.get("type_hashes", []):
        if entry.get("type_name") == full:
            return str(entry.get("hash_string", ""))
    return ""


def _import_msg_class(type_name: str):
    pkg, ns, name = _split_type(type_name)
    module = importlib.import_module(f"{pkg}.{ns}")
    return getattr(module, name)


# --------------------------------------------------------------------------------------
# QoS profile YAML (rosbag2 Jazzy, metadata version 9: policies as strings)
# --------------------------------------------------------------------------------------

_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown", 4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown", 4: "best_available"}
_LIVELINESS = {0: "system_default", 1: "automatic", 3: "manual_by_topic", 4: "unknown", 5: "best_available"}

# rclpy's QoSProfile(depth=10), the usual publisher profile.
_DEFAULT_QOS = {
    "history": "keep_last", "depth": 10, "reliability": "reliable", "durability": "volatile",
    "deadline": 0, "lifespan": 0, "liveliness": "system_default",
    "liveliness_lease_duration": 0, "avoid_ros_namespace_conventions": False,
}
# rclpy.qos.qos_profile_parameter_events
_PARAMETER_EVENTS_QOS = dict(_DEFAULT_QOS, depth=1000)


def _policy_name(value: Any, table: Mapping[int, str]) -> str:
    if isinstance(value, str):
        return value.lower()
    name = getattr(value, "name", None)  # rclpy QoS*Policy enums
    if isinstance(name, str):
        return name.lower()
    return table.get(int(value), "unknown")


def _sec_nsec(value: Any) -> Tuple[int, int]:
    if value is None:
        return 0, 0
    if isinstance(value, Mapping):
        return int(value["sec"]), int(value["nsec"])
    ns = getattr(value, "nanoseconds", None)  # rclpy Duration (Infinite -> RMW_DURATION_INFINITE)
    if ns is None:
        ns = int(value)
    return divmod(int(ns), 1_000_000_000)


def _qos_fields(profile: Any) -> Dict[str, Any]:
    if profile is None:
        profile = _DEFAULT_QOS
    get = (lambda k: profile.get(k, _DEFAULT_QOS[k])) if isinstance(profile, Mapping) \
        else (lambda k: getattr(profile, k))
    return {
        "history": _policy_name(get("history"), _HISTORY),
        "depth": int(get("depth")),
        "reliability": _policy_name(get("reliability"), _RELIABILITY),
        "durability": _policy_name(get("durability"), _DURABILITY),
        "deadline": _sec_nsec(get("deadline")),
        "lifespan": _sec_nsec(get("lifespan")),
        "liveliness": _policy_name(get("liveliness"), _LIVELINESS),
        "liveliness_lease_duration": _sec_nsec(get("liveliness_lease_duration")),
        "avoid_ros_namespace_conventions": bool(get("avoid_ros_namespace_conventions")),
    }


def qos_profiles_yaml(profiles: Any = None) -> str:
    """The ``offered_qos_profiles`` text rosbag2 Jazzy writes for a list of QoS profiles.

    Parameters
    ----------
    profiles : rclpy.qos.QoSProfile, mapping, or a sequence of them, optional
        Offered profiles, e.g. from ``node.get_publishers_info_by_topic(...)[i].qos_profile``.
        A mapping may give any of the rmw fields (missing ones take the defaults of
        ``QoSProfile(depth=10)``). ``None`` means one ``QoSProfile(depth=10)``.

    Returns
    -------
    str
        A YAML sequence (``yaml-cpp`` layout, no trailing newline), for example
        ``"- history: keep_last\\n  depth: 10\\n  reliability: reliable\\n..."``.
        Durations are ``{sec, nsec}``; ``rclpy.duration.Infinite`` becomes
        ``sec: 9223372036, nsec: 854775807`` (``RMW_DURATION_INFINITE``).
    """
    if profiles is None:
        profiles = [None]
    elif isinstance(profiles, Mapping) or not isinstance(profiles, (list, tuple)):
        profiles = [profiles]
    if not profiles:
        return "[]"
    lines: List[str] = []
    for profile in profiles:
        f = _qos_fields(profile)
        lines.append(f"- history: {f['history']}")
        lines.append(f"  depth: {f['depth']}")
        lines.append(f"  reliability: {f['reliability']}")
        lines.append(f"  durability: {f['durability']}")
        for key in ("deadline", "lifespan"):
            lines += [f"  {key}:", f"    sec: {f[key][0]}", f"    nsec: {f[key][1]}"]
        lines.append(f"  liveliness: {f['liveliness']}")
        sec, nsec = f["liveliness_lease_duration"]
        lines += ["  liveliness_lease_duration:", f"    sec: {sec}", f"    nsec: {nsec}"]
        lines.append(f"  avoid_ros_namespace_conventions: {'true' if f['avoid_ros_namespace_conventions'] else 'false'}")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------
# Parameter events
# --------------------------------------------------------------------------------------

def _parameter_value(value: Any):
    from rcl_interfaces.msg import ParameterType as T
    from rcl_interfaces.msg import ParameterValue

    if hasattr(value, "tolist") and not isinstance(value, (bytes, bytearray)):
        value = value.tolist()  # numpy scalars and arrays
    if value is None:
        return ParameterValue(type=T.PARAMETER_NOT_SET)
    if isinstance(value, bool):
        return ParameterValue(type=T.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=T.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, float):
        return ParameterValue(type=T.PARAMETER_DOUBLE, double_value=value)
    if isinstance(value, str):
        return ParameterValue(type=T.PARAMETER_STRING, string_value=value)
    if isinstance(value, (bytes, bytearray)):
        return ParameterValue(type=T.PARAMETER_BYTE_ARRAY, byte_array_value=[bytes([b]) for b in value])
    if isinstance(value, (list, tuple)):
        items = list(value)
        if not items:  # rclpy infers BYTE_ARRAY for an empty list; do the same
            return ParameterValue(type=T.PARAMETER_BYTE_ARRAY, byte_array_value=[])
        if all(isinstance(v, bool) for v in items):
            return ParameterValue(type=T.PARAMETER_BOOL_ARRAY, bool_array_value=items)
        if all(isinstance(v, int) and not isinstance(v, bool) for v in items):
            return ParameterValue(type=T.PARAMETER_INTEGER_ARRAY, integer_array_value=items)
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
            return ParameterValue(type=T.PARAMETER_DOUBLE_ARRAY, double_array_value=[float(v) for v in items])
        if all(isinstance(v, str) for v in items):
            return ParameterValue(type=T.PARAMETER_STRING_ARRAY, string_array_value=items)
        if all(isinstance(v, bytes) and len(v) == 1 for v in items):
            return ParameterValue(type=T.PARAMETER_BYTE_ARRAY, byte_array_value=items)
    raise TypeError(f"cannot represent {value!r} ({type(value).__name__}) as a ROS parameter value")


def _parameter_msg(name: str, value: Any):
    from rcl_interfaces.msg import Parameter, ParameterValue

    if isinstance(value, Parameter):
        return value
    if hasattr(value, "to_parameter_msg"):  # rclpy.parameter.Parameter
        return value.to_parameter_msg()
    pv = value if isinstance(value, ParameterValue) else _parameter_value(value)
    return Parameter(name=str(name), value=pv)


def parameter_event_msg(node_name: str, changed: Mapping[str, Any], stamp_ns: int, *,
                        new: Optional[Mapping[str, Any]] = None,
                        deleted: Iterable[str] = ()):
    """Build the ``rcl_interfaces/msg/ParameterEvent`` a node publishes on a change.

    Parameters
    ----------
    node_name : str
        Fully qualified node name (a leading ``/`` is added when missing).
    changed : mapping
        ``{name: value}`` of accepted changes. Values are Python/numpy scalars or lists
        (typed as rclpy would), ``rcl_interfaces`` ``ParameterValue``/``Parameter`` or
        ``rclpy.parameter.Parameter``.
    stamp_ns : int
        Event time in nanoseconds (becomes ``stamp``).
    new : mapping, optional
        Newly declared parameters.
    deleted : iterable of str, optional
        Names of undeclared parameters.

    Returns
    -------
    rcl_interfaces.msg.ParameterEvent
    """
    from builtin_interfaces.msg import Time
    from rcl_interfaces.msg import ParameterEvent

    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    event = ParameterEvent()
    event.stamp = Time(sec=sec, nanosec=nanosec)
    event.node = node_name if node_name.startswith("/") else "/" + node_name
    event.new_parameters = [_parameter_msg(k, v) for k, v in (new or {}).items()]
    event.changed_parameters = [_parameter_msg(k, v) for k, v in changed.items()]
    event.deleted_parameters = [_parameter_msg(k, None) for k in deleted]
    return event


# --------------------------------------------------------------------------------------
# Recorder
# --------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class RecorderStats:
    """Snapshot of a :class:`McapRecorder`'s counters.

    Attributes
    ----------
    messages_enqueued : int
        Accepted by ``write*`` (queued).
    messages_written : int
        Serialised and handed to the MCAP writer.
    bytes_written : int
        Sum of the serialised message sizes written.
    file_bytes : int
        Bytes of the file flushed to the OS so far.
    dropped : int
        Not written: rejected because the queue was full or the recorder was closing /
        closed, or lost on the writer thread (serialisation error, file become
        unwritable). Every ``write*`` call ends up in ``messages_written`` or here.
    queue_depth : int
        Messages waiting for the background thread.
    flushes : int
        Forced chunk closes + file flushes done.
    errors : int
        Errors in the background thread (serialisation, I/O); see ``last_error``.
    last_error : str or None
        Text of the last error.
    closed : bool
        ``close()`` has finished.
    """

    messages_enqueued: int
    messages_written: int
    bytes_written: int
    file_bytes: int
    dropped: int
    queue_depth: int
    flushes: int
    errors: int
    last_error: Optional[str]
    closed: bool


class _Topic:
    __slots__ = ("topic", "type_name", "channel_id", "msg_cls", "sequence")

    def __init__(self, topic, type_name, channel_id, msg_cls):
        self.topic = topic
        self.type_name = type_name
        self.channel_id = channel_id
        self.msg_cls = msg_cls
        self.sequence = 0


_COMPRESSION = {"none": "NONE", "": "NONE", "zstd": "ZSTD", "lz4": "LZ4"}


class McapRecorder:
    """Record ROS 2 messages to an MCAP file without blocking the caller.

    ``write*`` only append to an in-memory queue; a background thread serialises and
    writes. Every ``flush_period`` seconds (when something was written) the thread
    closes the open chunk, writes it with its message indexes and flushes the file
    (``Writer.flush()`` of mcap >= 1.6, optionally ``os.fsync``), so that after a
    ``kill -9`` everything older than about ``flush_period`` is recoverable with
    :func:`read_messages`. Chunks are also closed whenever they exceed ``chunk_size``.

    Parameters
    ----------
    path : str or os.PathLike
        Output ``.mcap`` file (overwritten; its folder is created).
    chunk_size : int, optional
        Chunk size in bytes (default 32 KiB; rosbag2 uses 768 KiB).
    flush_period : float, optional
        Longest time in seconds between forced chunk closes / file flushes.
    profile : str, optional
        MCAP header profile, ``"ros2"``.
    compression : {"none", "zstd", "lz4"}, optional
        Chunk compression; rosbag2's default is none.
    fsync : bool, optional
        Also ``os.fsync`` at each flush (survives power loss, not only process death).
    max_queue : int, optional
        Queue bound; messages beyond it are dropped and counted in ``stats.dropped``.
    library : str, optional
        Header library string (default ``"truck_dynamics/<ver>; mcap-python/<ver>"``).
    ros_distro : str, optional
        Value of ``ROS_DISTRO`` in the ``rosbag2`` metadata record (default: the
        environment's ``ROS_DISTRO`` or ``"jazzy"``).

    Notes
    -----
    A message object handed to :meth:`write` is serialised later on the background
    thread: do not modify it afterwards (build a new one per call, or serialise it
    yourself and use :meth:`write_serialized`).

    Examples
    --------
    >>> with McapRecorder("run.mcap") as rec:                      # doctest: +SKIP
    ...     rec.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    ...     rec.write("/joint_states", msg, time.time_ns())
    """

    def __init__(self, path: Union[str, os.PathLike], *, chunk_size: int = 32 * 1024,
                 flush_period: float = 0.5, profile: str = PROFILE_ROS2,
                 compression: str = "none", fsync: bool = False, max_queue: int = 100_000,
                 library: Optional[str] = None, ros_distro: Optional[str] = None):
        from mcap.writer import CompressionType, Writer
        from mcap.writer import __version__ as mcap_version

        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be positive, got {chunk_size}")
        if not flush_period > 0:
            raise ValueError(f"flush_period must be positive, got {flush_period}")
        if max_queue < 1:
            raise ValueError(f"max_queue must be at least 1, got {max_queue}")
        try:
            compression_type = getattr(CompressionType, _COMPRESSION[compression.lower()])
        except KeyError:
            raise ValueError(f"unknown compression {compression!r}: use 'none', 'zstd' or 'lz4'") from None

        self.path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(self.path))
        os.makedirs(folder, exist_ok=True)
        if library is None:
            try:
                from truck_dynamics import __version__ as own_version
            except Exception:  # noqa: BLE001
                own_version = "unknown"
            library = f"truck_dynamics/{own_version}; mcap-python/{mcap_version}"

        self._chunk_size = int(chunk_size)
        self._flush_period = float(flush_period)
        self._fsync = bool(fsync)
        self._max_queue = int(max_queue)

        self._fh = open(self.path, "wb")
        self._writer = Writer(self._fh, chunk_size=self._chunk_size, compression=compression_type)
        self._writer.start(profile=profile, library=library)
        if profile == PROFILE_ROS2:
            self._writer.add_metadata(
                "rosbag2", {"ROS_DISTRO": ros_distro or os.environ.get("ROS_DISTRO") or "jazzy"})
        self._fh.flush()

        self._lock = threading.Lock()        # guards self._writer and self._fh
        self._close_lock = threading.Lock()
        self._queue: collections.deque = collections.deque()
        self._topics: Dict[str, _Topic] = {}
        self._schema_ids: Dict[str, int] = {}
        self._serialize = None
        self._enqueued = 0
        self._written = 0
        self._bytes = 0
        self._file_bytes = self._fh.tell()
        self._dropped = 0
        self._flushes = 0
        self._errors = 0
        self._last_error: Optional[str] = None
        self._dirty = False
        self._broken = False
        self._closing = False
        self._closed = False
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._run, name=f"McapRecorder[{os.path.basename(self.path)}]", daemon=True)
        self._thread.start()
        atexit.register(self.close)

    # -- public API -------------------------------------------------------------------

    def add_topic(self, topic: str, type_name: str, qos: Any = None, *,
                  metadata: Optional[Mapping[str, str]] = None) -> int:
        """Register a topic (schema + channel); call before writing to it.

        Reads the installed ``.msg``/``.json`` files, so call it at set-up, not in the
        real-time loop. Adding the same topic again with the same type returns the
        existing channel id.

        Parameters
        ----------
        topic : str
            Topic name, e.g. ``"/joint_states"``.
        type_name : str
            ``"sensor_msgs/msg/JointState"`` (``"sensor_msgs/JointState"`` is accepted).
        qos : rclpy.qos.QoSProfile, mapping, str or sequence, optional
            Offered QoS profile(s) stored as ``offered_qos_profiles`` (see
            :func:`qos_profiles_yaml`); a ``str`` is stored verbatim. Default: one
            ``QoSProfile(depth=10)``.
        metadata : mapping, optional
            Extra channel metadata.

        Returns
        -------
        int
            The MCAP channel id.

        Raises
        ------
        LookupError
            If the type's package or ``.msg`` file is not installed.
        ValueError
            If the topic exists with another type, or the type name is malformed.
        RuntimeError
            If the recorder is closed.
        """
        if self._closing:
            raise RuntimeError(f"{self.path}: recorder is closed")
        full = _full_type_name(type_name)
        existing = self._topics.get(topic)
        if existing is not None:
            if existing.type_name != full:
                raise ValueError(f"topic {topic!r} already recorded as {existing.type_name}, not {full}")
            return existing.channel_id
        definition = message_definition(full)
        chan_meta = {
            "offered_qos_profiles": qos if isinstance(qos, str) else qos_profiles_yaml(qos),
            "topic_type_hash": type_hash(full),
        }
        chan_meta.update({str(k): str(v) for k, v in (metadata or {}).items()})
        try:
            msg_cls = _import_msg_class(full)
        except Exception:  # noqa: BLE001 - no Python bindings: write_serialized only
            msg_cls = None
        if msg_cls is not None:
            # Import rclpy's serialiser and load the type support now, at set-up: done
            # lazily on the writer thread it holds the GIL (and the import lock) for
            # tens of ms and delays the caller's loop.
            if self._serialize is None:
                from rclpy.serialization import serialize_message
                self._serialize = serialize_message
            self._serialize(msg_cls())
        with self._lock:
            schema_id = self._schema_ids.get(full)
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    name=full, encoding=SCHEMA_ENCODING_ROS2MSG, data=definition.encode("utf-8"))
                self._schema_ids[full] = schema_id
            channel_id = self._writer.register_channel(
                topic=topic, message_encoding=MESSAGE_ENCODING_CDR, schema_id=schema_id,
                metadata=chan_meta)
        self._topics[topic] = _Topic(topic, full, channel_id, msg_cls)
        return channel_id

    @property
    def topics(self) -> Dict[str, str]:
        """``{topic: type_name}`` of the registered topics."""
        return {t.topic: t.type_name for t in self._topics.values()}

    def write(self, topic: str, msg: Any, log_time_ns: Optional[int] = None,
              publish_time_ns: Optional[int] = None) -> bool:
        """Queue a ROS message object; returns at once (serialised in the background).

        Parameters
        ----------
        topic : str
            A topic registered with :meth:`add_topic`.
        msg : ROS message
            Instance of the topic's type. Not to be modified after the call.
        log_time_ns : int, optional
            Record time in ns (default ``time.time_ns()``).
        publish_time_ns : int, optional
            Publish time in ns (default ``log_time_ns``).

        Returns
        -------
        bool
            ``True`` if queued, ``False`` if dropped (queue full or recorder closed).

        Raises
        ------
        KeyError
            Topic not registered.
        TypeError
            ``msg`` is not of the topic's type.
        """
        entry = self._topics.get(topic)
        if entry is None:
            raise KeyError(f"topic {topic!r} is not registered: call add_topic() first")
        if entry.msg_cls is not None and type(msg) is not entry.msg_cls:
            raise TypeError(f"topic {topic!r} records {entry.type_name}, got {type(msg).__module__}."
                            f"{type(msg).__name__}")
        return self._enqueue(entry, msg, log_time_ns, publish_time_ns)

    def write_serialized(self, topic: str, data: Union[bytes, bytearray, memoryview],
                         log_time_ns: Optional[int] = None,
                         publish_time_ns: Optional[int] = None) -> bool:
        """Queue an already CDR-serialised message (e.g. from a generic subscription).

        Parameters and return value as :meth:`write`; ``data`` is copied if it is not
        ``bytes``.
        """
        entry = self._topics.get(topic)
        if entry is None:
            raise KeyError(f"topic {topic!r} is not registered: call add_topic() first")
        if type(data) is not bytes:
            data = bytes(data)
        return self._enqueue(entry, data, log_time_ns, publish_time_ns)

    def write_parameter_event(self, node_name: str, changed: Mapping[str, Any],
                              stamp_ns: Optional[int] = None, *,
                              new: Optional[Mapping[str, Any]] = None,
                              deleted: Iterable[str] = (),
                              log_time_ns: Optional[int] = None) -> bool:
        """Record accepted parameter changes as ROS would: a ``ParameterEvent`` on
        ``/parameter_events`` (the topic is added on first use, with the QoS of
        ``rclpy.qos.qos_profile_parameter_events``).

        Parameters
        ----------
        node_name, changed, new, deleted
            See :func:`parameter_event_msg`.
        stamp_ns : int, optional
            Event stamp (default now).
        log_time_ns : int, optional
            Record time (default ``stamp_ns``).

        Returns
        -------
        bool
            As :meth:`write`.
        """
        if PARAMETER_EVENTS_TOPIC not in self._topics:
            self.add_topic(PARAMETER_EVENTS_TOPIC, PARAMETER_EVENT_TYPE, qos=_PARAMETER_EVENTS_QOS)
        if stamp_ns is None:
            stamp_ns = time.time_ns()
        msg = parameter_event_msg(node_name, changed, stamp_ns, new=new, deleted=deleted)
        return self.write(PARAMETER_EVENTS_TOPIC, msg, stamp_ns if log_time_ns is None else log_time_ns)

    @property
    def stats(self) -> RecorderStats:
        """Current counters (:class:`RecorderStats`)."""
        return RecorderStats(
            messages_enqueued=self._enqueued, messages_written=self._written,
            bytes_written=self._bytes, file_bytes=self._file_bytes, dropped=self._dropped,
            queue_depth=len(self._queue), flushes=self._flushes, errors=self._errors,
            last_error=self._last_error, closed=self._closed)

    @property
    def closed(self) -> bool:
        """``True`` once :meth:`close` has finished."""
        return self._closed

    def close(self, timeout: Optional[float] = None) -> RecorderStats:
        """Write the queued messages, then the summary and indexes; close the file.

        Idempotent. Errors are logged and reported in the returned stats, not raised.

        Parameters
        ----------
        timeout : float, optional
            Longest wait for the background thread to drain the queue. If it is
            exceeded the file is left without a summary (still readable by recovery).

        Returns
        -------
        RecorderStats
        """
        with self._close_lock:
            if self._closed:
                return self.stats
            self._closing = True
            self._stop.set()
            self._thread.join(timeout)
            if self._thread.is_alive():
                self._record_error(f"writer thread still busy after {timeout} s; "
                                   "file left without summary (recoverable)", None)
            else:
                with self._lock:
                    try:
                        if not self._broken:
                            self._writer.finish()
                        self._fh.flush()
                        if self._fsync:
                            os.fsync(self._fh.fileno())
                        self._file_bytes = self._fh.tell()
                    except Exception as exc:  # noqa: BLE001
                        self._record_error(f"finishing {self.path}: {exc!r}", exc)
                    try:
                        self._fh.close()
                    except Exception as exc:  # noqa: BLE001
                        self._record_error(f"closing {self.path}: {exc!r}", exc)
            self._closed = True
            try:
                atexit.unregister(self.close)
            except Exception:  # noqa: BLE001  # pragma: no cover
                pass
        return self.stats

    def __enter__(self) -> "McapRecorder":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        s = self.stats
        return (f"McapRecorder({self.path!r}, topics={len(self._topics)}, written={s.messages_written}, "
                f"dropped={s.dropped}, closed={s.closed})")

    # -- caller side ------------------------------------------------------------------

    def _enqueue(self, entry: _Topic, payload: Any, log_time_ns: Optional[int],
                 publish_time_ns: Optional[int]) -> bool:
        if self._closing or len(self._queue) >= self._max_queue:
            self._dropped += 1
            return False
        log = time.time_ns() if log_time_ns is None else int(log_time_ns)
        pub = log if publish_time_ns is None else int(publish_time_ns)
        if log < 0 or pub < 0:
            raise ValueError(f"times must be non-negative nanoseconds, got {log}, {pub}")
        self._queue.append((entry, payload, log, pub))
        self._enqueued += 1
        return True

    # -- background thread ------------------------------------------------------------

    def _record_error(self, text: str, exc: Optional[BaseException]) -> None:
        self._errors += 1
        self._last_error = text
        if self._errors <= 10 or self._errors % 1000 == 0:
            _LOG.error("McapRecorder(%s): %s (error %d)", self.path, text, self._errors,
                       exc_info=exc if exc is not None and self._errors <= 3 else None)

    def _run(self) -> None:
        poll = min(0.01, self._flush_period / 5.0)
        next_flush = time.monotonic() + self._flush_period
        while True:
            try:
                self._drain()
                now = time.monotonic()
                if now >= next_flush:
                    if self._dirty:
                        self._flush_file()
                    next_flush = now + self._flush_period
            except Exception as exc:  # noqa: BLE001 - never let the thread die
                self._record_error(f"writer thread: {exc!r}", exc)
            if self._stop.is_set() and not self._queue:
                return
            self._stop.wait(max(0.0, min(poll, next_flush - time.monotonic())))

    def _drain(self) -> None:
        queue = self._queue
        while queue:
            if self._broken:
                n = 0
                while queue:
                    queue.popleft()
                    n += 1
                self._dropped += n
                return
            with self._lock:
                for _ in range(64):
                    try:
                        item = queue.popleft()
                    except IndexError:
                        break
                    self._process(*item)
            time.sleep(0)  # give the GIL back to the caller's loop between batches

    def _process(self, entry: _Topic, payload: Any, log: int, pub: int) -> None:
        if self._broken:
            self._dropped += 1
            return
        try:
            if isinstance(payload, bytes):
                data = payload
            else:
                if self._serialize is None:
                    from rclpy.serialization import serialize_message
                    self._serialize = serialize_message
                data = self._serialize(payload)
        except Exception as exc:  # noqa: BLE001
            self._dropped += 1
            self._record_error(f"serialising a message for {entry.topic}: {exc!r}", exc)
            return
        entry.sequence = (entry.sequence + 1) & 0xFFFFFFFF
        try:
            self._writer.add_message(channel_id=entry.channel_id, log_time=log, data=data,
                                     publish_time=pub, sequence=entry.sequence)
        except Exception as exc:  # noqa: BLE001 - e.g. disk full when a chunk closes
            self._broken = True
            self._dropped += 1
            self._record_error(f"writing {self.path}: {exc!r}; recording stopped", exc)
            return
        self._written += 1
        self._bytes += len(data)
        self._dirty = True

    def _flush_file(self) -> None:
        with self._lock:
            if self._broken:
                return
            try:
                flush = getattr(self._writer, "flush", None)
                if flush is not None:  # mcap >= 1.6: closes the open chunk, flushes the stream
                    flush()
                else:  # pragma: no cover - older mcap: the same via its private methods
                    self._writer._Writer__finalize_chunk()
                    self._writer._Writer__flush()
                    self._fh.flush()
                if self._fsync:
                    os.fsync(self._fh.fileno())
                self._file_bytes = self._fh.tell()
                self._flushes += 1
                self._dirty = False
            except Exception as exc:  # noqa: BLE001
                self._broken = True
                self._record_error(f"flushing {self.path}: {exc!r}; recording stopped", exc)


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------

class McapRecord(NamedTuple):
    """One message read back by :func:`read_messages`.

    Attributes
    ----------
    topic : str
    type_name : str
        Schema name, e.g. ``"sensor_msgs/msg/JointState"``.
    log_time_ns, publish_time_ns : int
    ros_msg : object or None
        Decoded by ``mcap_ros2`` (attribute access like the ROS type; ``byte`` fields
        are ints), ``None`` with ``decode=False``.
    raw_bytes : bytes
        The CDR bytes; :func:`to_rclpy_message` turns them into the rclpy class.
    """

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    ros_msg: Any
    raw_bytes: bytes


class _Layout(NamedTuple):
    size: int
    valid_end: int   # end of the last complete record (whole file when complete)
    complete: bool   # footer + closing magic present


class _BoundedReader:
    """File view that ends at ``limit`` so readers see only complete records."""

    def __init__(self, fh, limit: int):
        self._fh = fh
        self._left = max(0, limit - fh.tell())

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0 or n > self._left:
            n = self._left
        if n == 0:
            return b""
        data = self._fh.read(n)
        self._left -= len(data)
        return data


def _layout(path: str) -> _Layout:
    try:
        size = os.path.getsize(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such file") from None
    if size == 0:
        raise McapFormatError(path, "empty file (0 bytes), not an MCAP recording")
    with open(path, "rb") as fh:
        head = fh.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            if len(head) < len(MCAP_MAGIC) and MCAP_MAGIC.startswith(head):
                raise McapFormatError(path, f"only {size} bytes, truncated inside the MCAP magic")
            raise McapFormatError(path, f"not an MCAP file (starts with {head!r}, "
                                        f"expected {MCAP_MAGIC!r})")
        # Fast path: a finished file ends with a footer record and the magic.
        if size >= 2 * len(MCAP_MAGIC) + _FOOTER_RECORD_SIZE:
            fh.seek(size - len(MCAP_MAGIC) - _FOOTER_RECORD_SIZE)
            tail = fh.read(_FOOTER_RECORD_SIZE + len(MCAP_MAGIC))
            opcode, length = struct.unpack_from("<BQ", tail)
            if opcode == _OPCODE_FOOTER and length == 20 and tail.endswith(MCAP_MAGIC):
                return _Layout(size, size, True)
        # Otherwise walk the record headers to the last complete record.
        pos = len(MCAP_MAGIC)
        fh.seek(pos)
        while True:
            head = fh.read(9)
            if len(head) < 9:
                return _Layout(size, pos, False)
            opcode, length = struct.unpack("<BQ", head)
            end = pos + 9 + length
            if end > size:
                return _Layout(size, pos, False)
            if opcode == _OPCODE_FOOTER:  # footer but no closing magic
                return _Layout(size, pos, False)
            fh.seek(end)
            pos = end


class _CheckedDecoderFactory:
    """Wraps mcap_ros2's factory; raises McapFormatError for undecodable channels."""

    def __init__(self, path: str):
        from mcap_ros2.decoder import DecoderFactory
        self._inner = DecoderFactory()
        self._path = path

    def decoder_for(self, message_encoding, schema):
        encoding = None if schema is None else schema.encoding
        if message_encoding != MESSAGE_ENCODING_CDR or encoding != SCHEMA_ENCODING_ROS2MSG:
            name = None if schema is None else schema.name
            raise McapFormatError(
                self._path,
                f"unsupported encoding for schema {name!r}: schema encoding {encoding!r}, "
                f"message encoding {message_encoding!r} (only {SCHEMA_ENCODING_ROS2MSG!r} "
                f"schemas with {MESSAGE_ENCODING_CDR!r} messages can be decoded; "
                f"use decode=False for the raw bytes)")
        try:
            return self._inner.decoder_for(message_encoding, schema)
        except Exception as exc:  # noqa: BLE001
            raise McapFormatError(self._path, f"cannot parse the ros2msg schema {schema.name!r}: {exc}") from exc


def _corrupt(path: str, exc: BaseException) -> McapFormatError:
    return McapFormatError(path, f"corrupt MCAP data ({type(exc).__name__}: {exc})")


def read_messages(path: Union[str, os.PathLike], topics: Union[str, Iterable[str], None] = None,
                  *, decode: bool = True, log_time_order: bool = False) -> Iterator[McapRecord]:
    """Yield the messages of an MCAP file, also of a truncated one (writer killed).

    A finished file is read with ``mcap.reader.make_reader`` (summary and indexes); a
    truncated one with ``NonSeekingReader`` over the part up to the last complete
    record, so every complete message is yielded and a torn chunk is skipped.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mcap`` file.
    topics : str or iterable of str, optional
        Only these topics.
    decode : bool, optional
        Decode with ``mcap_ros2.decoder.DecoderFactory`` (``ros_msg``); with ``False``
        ``ros_msg`` is ``None`` and any encoding is accepted.
    log_time_order : bool, optional
        Sort by log time (complete files only); default file order, which is the order
        the messages were written.

    Yields
    ------
    McapRecord
        ``(topic, type_name, log_time_ns, publish_time_ns, ros_msg, raw_bytes)``.

    Raises
    ------
    McapFormatError
        Empty file, not MCAP, corrupt data, or (with ``decode``) a channel that is not
        ``ros2msg``/``cdr``.
    FileNotFoundError
        No such file.
    """
    from mcap.exceptions import EndOfFile, McapError
    from mcap.reader import NonSeekingReader, make_reader

    path = os.fspath(path)
    layout = _layout(path)
    if isinstance(topics, str):
        topics = [topics]
    elif topics is not None:
        topics = list(topics)
    factories = [_CheckedDecoderFactory(path)] if decode else []

    with open(path, "rb") as fh:
        if layout.complete:
            reader = make_reader(fh, decoder_factories=factories)
            order = log_time_order
        else:
            reader = NonSeekingReader(_BoundedReader(fh, layout.valid_end), decoder_factories=factories)
            order = False
        if decode:
            iterator = reader.iter_decoded_messages(topics, log_time_order=order)
        else:
            iterator = ((s, c, m, None) for s, c, m in reader.iter_messages(topics, log_time_order=order))
        while True:
            try:
                schema, channel, message, decoded = next(iterator)
            except StopIteration:
                return
            except McapFormatError:
                raise
            except EndOfFile as exc:
                if layout.complete:
                    raise _corrupt(path, exc) from exc
                return  # end of the complete records of a truncated file
            except (McapError, struct.error, ValueError, KeyError, UnicodeDecodeError) as exc:
                raise _corrupt(path, exc) from exc
            yield McapRecord(channel.topic, schema.name if schema is not None else "",
                             message.log_time, message.publish_time, decoded, message.data)


def to_rclpy_message(record: McapRecord):
    """Deserialise a record's raw bytes into the installed rclpy message class.

    Parameters
    ----------
    record : McapRecord
        From :func:`read_messages`.

    Returns
    -------
    ROS message
        E.g. a ``sensor_msgs.msg.JointState``.
    """
    from rclpy.serialization import deserialize_message
    return deserialize_message(record.raw_bytes, _import_msg_class(record.type_name))


@dataclasses.dataclass(frozen=True)
class TopicSummary:
    """One topic of an :class:`McapSummary`."""

    topic: str
    type_name: str
    message_count: int
    channel_id: int
    message_encoding: str
    schema_encoding: str
    offered_qos_profiles: str
    topic_type_hash: str
    metadata: Dict[str, str]

    @property
    def qos(self) -> List[Dict[str, Any]]:
        """``offered_qos_profiles`` parsed (list of dicts; empty when absent)."""
        if not self.offered_qos_profiles:
            return []
        import yaml
        parsed = yaml.safe_load(self.offered_qos_profiles)
        return parsed if isinstance(parsed, list) else []


@dataclasses.dataclass(frozen=True)
class McapSummary:
    """What an MCAP file holds, from its summary section or, if truncated, a scan.

    Attributes
    ----------
    path : str
    file_size : int
    profile, library : str
        From the header (``""`` if the header was lost).
    message_count : int
    start_time_ns, end_time_ns : int or None
        Log-time range (``None`` without messages).
    topics : dict of str to TopicSummary
    truncated : bool
        No footer: the writer did not finish (killed, crashed, still writing).
    recovered : bool
        The counts come from a recovery scan of the complete records (``truncated``).
    recovered_messages : int
        Complete messages found by that scan (0 for a finished file).
    valid_bytes : int
        Bytes up to the end of the last complete record.
    metadata : dict of str to dict
        Metadata records, e.g. ``{"rosbag2": {"ROS_DISTRO": "jazzy"}}``.
    """

    path: str
    file_size: int
    profile: str
    library: str
    message_count: int
    start_time_ns: Optional[int]
    end_time_ns: Optional[int]
    topics: Dict[str, TopicSummary]
    truncated: bool
    recovered: bool
    recovered_messages: int
    valid_bytes: int
    metadata: Dict[str, Dict[str, str]]

    @property
    def duration_s(self) -> float:
        """``end - start`` log time in seconds (0 without messages)."""
        if self.start_time_ns is None or self.end_time_ns is None:
            return 0.0
        return (self.end_time_ns - self.start_time_ns) * 1e-9


def _topic_summaries(channels, schemas, counts) -> Dict[str, TopicSummary]:
    out: Dict[str, TopicSummary] = {}
    for cid, ch in sorted(channels.items()):
        schema = schemas.get(ch.schema_id)
        count = int(counts.get(cid, 0))
        if ch.topic in out:  # several channels on one topic: add the counts up
            prev = out[ch.topic]
            out[ch.topic] = dataclasses.replace(prev, message_count=prev.message_count + count)
            continue
        out[ch.topic] = TopicSummary(
            topic=ch.topic, type_name=schema.name if schema else "", message_count=count,
            channel_id=cid, message_encoding=ch.message_encoding,
            schema_encoding=schema.encoding if schema else "",
            offered_qos_profiles=ch.metadata.get("offered_qos_profiles", ""),
            topic_type_hash=ch.metadata.get("topic_type_hash", ""), metadata=dict(ch.metadata))
    return out


def summarize(path: Union[str, os.PathLike]) -> McapSummary:
    """Summarise an MCAP file: topics, types, counts, times, QoS, truncation.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    McapSummary

    Raises
    ------
    McapFormatError
        Empty file, not MCAP, or corrupt data.
    """
    from mcap.exceptions import EndOfFile, McapError
    from mcap.reader import make_reader
    from mcap.records import Channel, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    path = os.fspath(path)
    layout = _layout(path)
    with open(path, "rb") as fh:
        if layout.complete:
            try:
                reader = make_reader(fh)
                header = reader.get_header()
                summary = reader.get_summary()
                if summary is not None and summary.statistics is not None:
                    stats = summary.statistics
                    metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
                    n = stats.message_count
                    return McapSummary(
                        path=path, file_size=layout.size, profile=header.profile,
                        library=header.library, message_count=n,
                        start_time_ns=stats.message_start_time if n else None,
                        end_time_ns=stats.message_end_time if n else None,
                        topics=_topic_summaries(summary.channels, summary.schemas,
                                                stats.channel_message_counts),
                        truncated=False, recovered=False, recovered_messages=0,
                        valid_bytes=layout.valid_end, metadata=metadata)
            except (McapError, struct.error, ValueError, KeyError, UnicodeDecodeError) as exc:
                raise _corrupt(path, exc) from exc
            fh.seek(0)
        # Linear scan: truncated files, or finished files without statistics.
        profile = library = ""
        schemas: Dict[int, Any] = {}
        channels: Dict[int, Any] = {}
        counts: Dict[int, int] = collections.defaultdict(int)
        metadata: Dict[str, Dict[str, str]] = {}
        start = end = None
        n = 0
        try:
            for record in StreamReader(_BoundedReader(fh, layout.valid_end)).records:
                if isinstance(record, Message):
                    n += 1
                    counts[record.channel_id] += 1
                    t = record.log_time
                    start = t if start is None or t < start else start
                    end = t if end is None or t > end else end
                elif isinstance(record, Channel):
                    channels.setdefault(record.id, record)
                elif isinstance(record, Schema):
                    schemas.setdefault(record.id, record)
                elif isinstance(record, Header):
                    profile, library = record.profile, record.library
                elif isinstance(record, Metadata):
                    metadata[record.name] = dict(record.metadata)
        except EndOfFile:
            pass
        except (McapError, struct.error, ValueError, KeyError, UnicodeDecodeError) as exc:
            raise _corrupt(path, exc) from exc
        truncated = not layout.complete
        return McapSummary(
            path=path, file_size=layout.size, profile=profile, library=library, message_count=n,
            start_time_ns=start, end_time_ns=end,
            topics=_topic_summaries(channels, schemas, counts), truncated=truncated,
            recovered=truncated, recovered_messages=n if truncated else 0,
            valid_bytes=layout.valid_end, metadata=metadata)


def repair(path: Union[str, os.PathLike], out_path: Union[str, os.PathLike, None] = None) -> McapSummary:
    """Rewrite a truncated MCAP file (writer killed) as a finished one.

    Tools that need the summary section (the rerun ``mcap`` commands, ``ros2 bag``)
    refuse a truncated file; the copy holds every complete message of it, with the
    same header, schemas, channels (metadata included) and metadata records, plus a
    summary and indexes.

    Parameters
    ----------
    path : str or os.PathLike
        The (truncated) source file; it is not modified.
    out_path : str or os.PathLike, optional
        Destination (default ``<name>.repaired.mcap`` next to the source).

    Returns
    -------
    McapSummary
        Summary of the repaired file.

    Raises
    ------
    McapFormatError
        The source is empty, not MCAP or corrupt.
    ValueError
        ``out_path`` is the source file.
    """
    from mcap.exceptions import EndOfFile, McapError
    from mcap.records import Channel, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer

    src = os.fspath(path)
    if out_path is None:
        root, _ = os.path.splitext(src)
        out_path = root + ".repaired.mcap"
    dst = os.fspath(out_path)
    if os.path.abspath(dst) == os.path.abspath(src):
        raise ValueError(f"{src}: repair needs a different output path")
    layout = _layout(src)
    schema_ids: Dict[int, int] = {}
    channel_ids: Dict[int, int] = {}
    with open(src, "rb") as fin, open(dst, "wb") as fout:
        writer = Writer(fout, chunk_size=768 * 1024, compression=CompressionType.NONE)
        started = False
        try:
            for record in StreamReader(_BoundedReader(fin, layout.valid_end)).records:
                if isinstance(record, Header):
                    if not started:
                        writer.start(profile=record.profile, library=record.library)
                        started = True
                    continue
                if not started:
                    writer.start(profile=PROFILE_ROS2)
                    started = True
                if isinstance(record, Message):
                    if record.channel_id in channel_ids:
                        writer.add_message(channel_ids[record.channel_id], record.log_time,
                                           record.data, record.publish_time, record.sequence)
                elif isinstance(record, Channel):
                    if record.id not in channel_ids:
                        channel_ids[record.id] = writer.register_channel(
                            record.topic, record.message_encoding,
                            schema_ids.get(record.schema_id, 0), dict(record.metadata))
                elif isinstance(record, Schema):
                    if record.id not in schema_ids:
                        schema_ids[record.id] = writer.register_schema(record.name, record.encoding,
                                                                       record.data)
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
        except EndOfFile:
            pass
        except (McapError, struct.error, ValueError, KeyError, UnicodeDecodeError) as exc:
            raise _corrupt(src, exc) from exc
        if not started:
            writer.start(profile=PROFILE_ROS2)
        writer.finish()
    return summarize(dst)
