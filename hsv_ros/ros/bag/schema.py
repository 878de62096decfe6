"""Message definitions as rosbag2 stores them: the ``ros2msg`` schema text and the type hash.

Both come from the interface files of the installed message packages
(``share/<pkg>/msg/<Type>.msg`` and ``.json``), found through ament_index.
"""
from __future__ import annotations

import json
import re
from functools import cache
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

from hsv_ros.ros.bag.errors import BagError

DELIMITER = '=' * 80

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
