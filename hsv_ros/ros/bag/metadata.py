"""rosbag2's YAML: the bag metadata and the offered QoS profiles, emitted the way yaml-cpp does."""
from __future__ import annotations

import json
import re
from collections.abc import Iterable, Sequence
from typing import Any

import yaml
from rclpy.qos import QoSProfile

from hsv_ros.ros.bag.errors import METADATA_VERSION, ROS_DISTRO, BagError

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


def qos_dicts(qos: QosSpec) -> list[dict[str, Any]]:
    """Offered QoS profiles as rosbag2 dicts: from profiles, or from ``offered_qos_profiles`` text."""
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


#: One topic of a bag: name, type, offered QoS (rosbag2 dicts), type hash, message count.
TopicSummary = tuple[str, str, list[dict[str, Any]], str, int]


def bag_metadata(topics: Sequence[TopicSummary], file_name: str, start_ns: int | None,
                 end_ns: int) -> dict[str, Any]:
    """rosbag2_storage's ``BagMetadata`` (version 9) as ``YAML::convert`` encodes it.

    ``compression_format``/``compression_mode`` stay empty as in rosbag2's MCAP
    plugin: they name rosbag2's own file/message compression, which ``ros2 bag
    play`` would try to undo; MCAP chunk compression is recorded in each chunk.

    :param start_ns: log time of the first message (``None``: no message).
    """
    start = start_ns or 0
    duration = {'nanoseconds': end_ns - start if start_ns is not None else 0}
    starting_time = {'nanoseconds_since_epoch': start}
    total = sum(t[4] for t in topics)
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': duration,
        'starting_time': starting_time,
        'message_count': total,
        'topics_with_message_count': [
            {'topic_metadata': {'name': name, 'type': type_name, 'serialization_format': 'cdr',
                                'offered_qos_profiles': qos, 'type_description_hash': digest},
             'message_count': count}
            for name, type_name, qos, digest, count in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': starting_time, 'duration': duration,
                   'message_count': total}],
        'custom_data': None,
        'ros_distro': ROS_DISTRO,
    }
