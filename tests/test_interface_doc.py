"""docs/interface.md's worked example of the authentication code, byte for byte, against the suite's own signer
(:mod:`hsv_ros.ros.auth`) and the example node of another make (examples/foreign_controller)."""
from __future__ import annotations

import hashlib
import hmac
import importlib.util
import re
from pathlib import Path
from types import ModuleType

from sensor_msgs.msg import JointState

from hsv_ros.ros import auth
from hsv_ros.ros.cdr import serialize

REPO = Path(__file__).resolve().parents[1]
PAGE = (REPO / 'docs' / 'interface.md').read_text()
TOPIC = '/hsv/actuator_cmd'


def _said(label: str) -> str:
    found = re.search(rf'^{label} +(\S+)$', PAGE, re.M)
    assert found, f'docs/interface.md: no {label} line'
    return found[1]


def _example() -> ModuleType:
    path = REPO / 'examples' / 'foreign_controller' / 'pd_controller_node.py'
    spec = importlib.util.spec_from_file_location('pd_controller_node', path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _message(frame_id: str) -> JointState:
    msg = JointState(name=['delta_e_cmd', 'beta_cmd'], position=[-0.01, 0.2])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 0, 10_000_000
    msg.header.frame_id = frame_id
    return msg


KEY = re.search(r'Key file \(its contents\):\n\n```text\n(.*)\n```', PAGE)[1].encode()  # type: ignore[index]
DUMP = bytes.fromhex(''.join(line[6:] for line in re.findall(r'^[0-9a-f]{4}  [0-9a-f ]+$', PAGE, re.M)))


def test_the_documented_bytes_are_the_message_serialized() -> None:
    assert serialize(_message('hmac:' + '0' * 32)) == DUMP
    assert len(DUMP) == 124 and bytes(range(32)).hex().encode() == KEY


def test_the_documented_hmac_covers_topic_stamp_and_payload_and_is_the_suites_code() -> None:
    topic, stamp, payload = (bytes.fromhex(_said(label)) for label in ('topic', 'stamp', 'payload'))
    assert (topic, stamp, payload) == (TOPIC.encode(), DUMP[4:12], DUMP[auth.PAYLOAD_AT:])
    digest = hmac.new(KEY, topic + stamp + payload, hashlib.sha256).hexdigest()
    assert digest == _said('HMAC-SHA256')
    code = auth.Signer(KEY, TOPIC).hex_code(DUMP[4:12], DUMP[auth.PAYLOAD_AT:]).decode()
    assert _said('frame_id') == f'hmac:{digest[:32]}' == f'hmac:{code}'
    signed = serialize(_message(_said('frame_id')))
    assert signed[auth.CODE_AT:auth.CODE_END] == code.encode() and auth.Signer(KEY, TOPIC).check(signed) is None
    assert auth.Signer(KEY, '/hsv/state').check(signed) == auth.BAD_CODE  # the topic is in the code


def test_the_example_node_signs_and_checks_by_the_documented_recipe() -> None:
    example = _example()
    assert (example.CODE_AT, example.CODE_END, example.PAYLOAD_AT) == (auth.CODE_AT, auth.CODE_END, auth.PAYLOAD_AT)
    assert example.code(KEY, TOPIC, DUMP) == _said('frame_id')[5:].encode()  # the documented bytes, its code
    data = example.signed(KEY, TOPIC, _message(''))  # rclpy's serialization: padding as it was, 8 bytes more
    assert auth.Signer(KEY, TOPIC).check(data) is None and example.authentic(KEY, TOPIC, data)
    assert not example.authentic(KEY, '/hsv/state', data) and not example.authentic(b'x' * 64, TOPIC, data)
    assert example.authentic(KEY, TOPIC, serialize(_message(_said('frame_id'))))  # the suite's bytes pass it too


def _table_rows(first_column: str) -> dict[str, str]:
    """The rows of the page's table whose first column's head is ``first_column``, by their first cell's code."""
    table = re.search(rf'^\| {first_column} \|.*?\n((?:\|.*\n)+)', PAGE, re.M)
    assert table, f'docs/interface.md: no table of {first_column}'
    rows = {}
    for line in table[1].splitlines()[1:]:
        cells = [c.strip() for c in line.strip('|').split('|')]
        code = re.search(r'`([^`]+)`', cells[0] if first_column == 'topic' else cells[1])
        assert code, line
        rows[code[1]] = line
    return rows


def test_every_role_and_periodic_topic_is_on_the_page_with_its_signals() -> None:
    """The roles are the publishers of the suite's topics; each periodic topic has a row naming the signals
    it carries beyond /hsv/state's (the estimate's diagnostics too)."""
    from hsv_ros import signals
    from hsv_ros.ros import graph, topics

    roles = _table_rows('role')
    assert set(graph.EXPECTED_PUBLISHER.values()) <= set(roles), roles
    rows = _table_rows('topic')
    for topic in graph.EXPECTED_PUBLISHER:
        assert topic in rows, topic
        wanted = topics.TOPICS[topic].signals
        if topic == signals.TOPIC_NAVIGATION:  # "/hsv/state's nine names first, then ..."
            assert wanted[:len(signals.STATE)] == signals.STATE and "`/hsv/state`'s nine names first" in rows[topic]
            wanted = wanted[len(signals.STATE):]
        if topic != signals.TOPIC_STATE_TRUE:  # "as /hsv/state"
            missing = [n for n in wanted if f'`{n}`' not in rows[topic]]
            assert not missing, (topic, missing)
    assert f'reads `{signals.TOPIC_NAVIGATION}`' in PAGE  # what a controller of another make reads then
