"""The MCAP layer against independent readers: rosbags, mcap + mcap-ros2-support, and rosbag2's format."""
from __future__ import annotations

import re
import shutil
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.duration import Infinite
from rclpy.qos import HistoryPolicy, QoSProfile
from rosbags.interfaces import ConnectionExtRosbag2, QosHistory, QosReliability
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.stores.ros2_jazzy import rosgraph_msgs__msg__Clock, sensor_msgs__msg__JointState

from hsv_ros import signals
from hsv_ros.configuration import Config, known_specs
from hsv_ros.parameters import NODES
from hsv_ros.ros import topics
from hsv_ros.ros.bag import (
    BagError,
    BagReader,
    BagWriter,
    dump_yaml,
    info_text,
    qos_yaml,
    recover,
    schema_text,
    type_hash,
)
from hsv_ros.ros.cdr import serialize
from hsv_ros.ros.messages import joint_state, seconds_to_ns
from hsv_ros.ros.run_bag import parameters_from_metadata, read_run, run_metadata, write_run
from hsv_ros.run_record import RunRecord
from hsv_ros.simulation import simulate

pytestmark = pytest.mark.ros  # needs rclpy and DDS

STORE = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATE = 'sensor_msgs/msg/JointState'
CLOCK = 'rosgraph_msgs/msg/Clock'


@pytest.fixture(scope='module')
def run() -> RunRecord:
    return simulate({'duration': 1.0})


@pytest.fixture(scope='module')
def run_file(run: RunRecord, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp('bag') / 'run.mcap'
    write_run(run, path, run_metadata(run.meta['parameters'], 'direct', 'test'))
    return path


def expected_stamps(run: RunRecord) -> dict[str, list[int]]:
    """Stamps (ns) of every topic the file must hold: the traces, and /clock at each state."""
    stamps = {topic: [seconds_to_ns(t) for t in trace.t] for topic, trace in run.topics.items()}
    stamps[signals.TOPIC_CLOCK] = stamps[signals.TOPIC_STATE]
    return stamps


def ns(stamp: Any) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_rosbags_reads_the_bare_file(run: RunRecord, run_file: Path) -> None:
    got: defaultdict[str, list[tuple[int, object]]] = defaultdict(list)
    with Reader(run_file) as reader:
        for connection, timestamp, raw in reader.messages():
            got[connection.topic].append((timestamp, STORE.deserialize_cdr(raw, connection.msgtype)))
    stamps = expected_stamps(run)
    assert set(got) == set(stamps)
    clocks = [cast(rosgraph_msgs__msg__Clock, m) for _, m in got[signals.TOPIC_CLOCK]]
    assert [ns(m.clock) for m in clocks] == stamps[signals.TOPIC_CLOCK]
    for topic, trace in run.topics.items():
        assert [t for t, _ in got[topic]] == stamps[topic]  # log time = stamp (sim time)
        states = [cast(sensor_msgs__msg__JointState, m) for _, m in got[topic]]
        assert [ns(m.header.stamp) for m in states] == stamps[topic]
        assert all(list(m.name) == list(trace.names) for m in states)
        assert np.array_equal(np.array([m.position for m in states]), trace.values)


def test_mcap_ros2_decoder_reads_the_file(run: RunRecord, run_file: Path) -> None:
    got = defaultdict(list)
    with run_file.open('rb') as f:
        for schema, channel, message, decoded in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            assert schema is not None
            assert (schema.encoding, channel.message_encoding) == ('ros2msg', 'cdr')
            got[channel.topic].append((message.log_time, message.publish_time, decoded))
    stamps = expected_stamps(run)
    for topic, trace in run.topics.items():
        assert [(log, pub) for log, pub, _ in got[topic]] == [(s, s) for s in stamps[topic]]
        assert np.array_equal(np.array([list(m.position) for _, _, m in got[topic]]), trace.values)
    assert [ns(m.clock) for _, _, m in got[signals.TOPIC_CLOCK]] == stamps[signals.TOPIC_CLOCK]


def test_read_run_gives_back_what_was_written(run: RunRecord, run_file: Path) -> None:
    back = read_run(run_file)
    assert set(back.topics) == set(run.topics)
    for topic, trace in run.topics.items():
        assert back[topic].names == trace.names
        assert [seconds_to_ns(t) for t in back[topic].t] == [seconds_to_ns(t) for t in trace.t]
        assert np.array_equal(back[topic].values, trace.values)
    assert back.meta['engine'] == 'direct'
    assert back.meta['hsv_run']['scenario'] == 'test'
    assert back.meta['parameters'] == {k: v for k, v in run.meta['parameters'].items() if k in known_specs()}


def test_messages_interleave_per_step(run_file: Path) -> None:
    with BagReader(run_file) as bag:
        first = [m.topic for m in bag.messages()][:7]
    assert first == [signals.TOPIC_CLOCK, signals.TOPIC_STATE, signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND,
                     signals.TOPIC_INTERNALS, signals.TOPIC_CLOCK, signals.TOPIC_STATE]


def test_message_count_per_topic(run: RunRecord, run_file: Path) -> None:
    steps = run.meta['steps']
    expected = {topic: len(s) for topic, s in expected_stamps(run).items()}
    assert all(n == steps for n in expected.values()), expected  # every topic: one message per step
    with BagReader(run_file) as bag:
        assert {t: info.count for t, info in bag.topics.items()} == expected
        assert bag.message_count == sum(expected.values())
    with Reader(run_file) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == expected


def rosbag2_concatenation(type_name: str, dependencies: list[str]) -> str:
    """rosbag2's get_full_text spelled out: root text, then per dependency '\\n', 80 '=', 'MSG: name', text."""
    def msg(name: str) -> str:
        package, *_, leaf = name.split('/')
        return (Path(get_package_share_directory(package)) / 'msg' / f'{leaf}.msg').read_text()
    return msg(type_name) + ''.join(f'\n{"=" * 80}\nMSG: {d}\n{msg(d)}' for d in dependencies)


@pytest.mark.parametrize(('type_name', 'dependencies'), [
    (JOINT_STATE, ['std_msgs/Header', 'builtin_interfaces/Time']),
    (CLOCK, ['builtin_interfaces/Time']),
])
def test_schema_text_is_the_rosbag2_concatenation(type_name: str, dependencies: list[str], run_file: Path) -> None:
    assert schema_text(type_name) == rosbag2_concatenation(type_name, dependencies)
    with run_file.open('rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    schemas = {s.name: s for s in summary.schemas.values()}
    assert schemas[type_name].encoding == 'ros2msg'
    assert schemas[type_name].data.decode() == schema_text(type_name)


@pytest.mark.parametrize('type_name', [JOINT_STATE, CLOCK])
def test_schema_text_means_what_the_rosbags_typestore_means(type_name: str) -> None:
    """Without comments and blank lines it is exactly the definition rosbags generates for Jazzy."""
    lines = [line.split('#')[0].rstrip() for line in schema_text(type_name).splitlines()]
    assert '\n'.join(line for line in lines if line) + '\n' == STORE.generate_msgdef(type_name, ros_version=2)[0]


def test_header_channels_and_hashes(run_file: Path) -> None:
    with run_file.open('rb') as f:
        reader = make_reader(f)
        header, summary = reader.get_header(), reader.get_summary()
    assert header.profile == 'ros2'
    assert header.library.startswith('hsv_ros ')
    assert summary is not None
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == 'cdr'
        assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
        assert channel.metadata['topic_type_hash'] == STORE.hash_rihs01(schema.name) == type_hash(schema.name)
    assert summary.statistics is not None
    assert summary.statistics.message_count > 0 and summary.chunk_indexes


def test_offered_qos_profiles_are_what_rosbags_expects(run_file: Path) -> None:
    with Reader(run_file) as reader:
        profiles = {c.topic: cast(ConnectionExtRosbag2, c.ext).offered_qos_profiles for c in reader.connections}
    state, = profiles[signals.TOPIC_STATE]
    assert (state.history, state.depth, state.reliability) == (QosHistory.KEEP_LAST, topics.DEPTH,
                                                                     QosReliability.RELIABLE)


def test_qos_yaml_is_the_rosbag2_v9_text() -> None:
    assert qos_yaml([topics.RELIABLE]) == (
        f'- history: keep_last\n  depth: {topics.DEPTH}\n  reliability: reliable\n  durability: volatile\n'
        '  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n'
        '  liveliness: system_default\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n'
        '  avoid_ros_namespace_conventions: false')
    infinite = QoSProfile(history=HistoryPolicy.UNKNOWN, depth=0, deadline=Infinite)
    assert yaml.safe_load(qos_yaml([infinite]))[0]['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert yaml.safe_load(qos_yaml([infinite]))[0]['history'] == 'unknown'
    assert qos_yaml([]) == '[]'


def test_rosbag2_metadata_record(run: RunRecord, run_file: Path) -> None:
    with BagReader(run_file) as bag:
        meta = bag.bag_metadata
        channel_qos = {t: yaml.safe_load(info.offered_qos_profiles) for t, info in bag.topics.items()}
        counts = {t: info.count for t, info in bag.topics.items()}
        total = bag.message_count
    assert meta is not None
    assert meta['version'] == 9 and meta['ros_distro'] == 'jazzy' and meta['storage_identifier'] == 'mcap'
    assert meta['message_count'] == total
    assert meta['starting_time'] == {'nanoseconds_since_epoch': 0}
    assert meta['duration'] == {'nanoseconds': seconds_to_ns(run[signals.TOPIC_STATE].t[-1])}
    assert meta['relative_file_paths'] == ['run.mcap'] and meta['files'][0]['path'] == 'run.mcap'
    assert meta['files'][0]['message_count'] == total
    assert (meta['compression_format'], meta['compression_mode'], meta['custom_data']) == ('', '', None)
    for entry in meta['topics_with_message_count']:
        topic = entry['topic_metadata']['name']
        assert entry['message_count'] == counts[topic]
        assert entry['topic_metadata']['offered_qos_profiles'] == channel_qos[topic]  # v9: a YAML list
        assert entry['topic_metadata']['serialization_format'] == 'cdr'


def test_dump_yaml_quotes_what_needs_quotes() -> None:
    value = {'empty': '', 'null': 'null', 'colon': 'a: b', 'number': '12', 'path': '/hsv/state', 'none': None,
             'nested': [{'x': 1, 'y': [True, False]}], 'no_list': []}
    assert yaml.safe_load(dump_yaml(value)) == value
    assert 'path: /hsv/state' in dump_yaml(value) and 'empty: ""' in dump_yaml(value)


@pytest.mark.parametrize(('codec', 'chunk'), [('zstd', 'zstd'), ('lz4', 'lz4'), ('none', '')])
def test_chunk_compression(codec: str, chunk: str, run: RunRecord, tmp_path: Path) -> None:
    if codec == 'lz4':
        pytest.importorskip('lz4')
    path = tmp_path / f'{codec}.mcap'
    write_run(run, path, compression=codec)
    with BagReader(path) as bag:
        assert bag.compression == {chunk}
    with Reader(path) as reader:
        assert sum(1 for _ in reader.messages()) == sum(len(s) for s in expected_stamps(run).values())


def test_zstd_makes_smaller_files(run: RunRecord, tmp_path: Path) -> None:
    write_run(run, tmp_path / 'z.mcap', compression='zstd')
    write_run(run, tmp_path / 'n.mcap', compression='none')
    assert (tmp_path / 'z.mcap').stat().st_size < 0.5 * (tmp_path / 'n.mcap').stat().st_size


@pytest.mark.parametrize('codec', ['zstd', 'none'])
def test_fast_message_path_writes_the_bytes_of_mcaps_add_message(codec: str, tmp_path: Path) -> None:
    """BagWriter.write fills mcap's chunk itself (one pack a message): the file is byte for byte the one that
    mcap's own ``Writer.add_message`` makes, over several chunks, out-of-order log times and two channels."""
    files = {}
    for fast in (True, False):
        path = files[fast] = tmp_path / f'{fast}.mcap'
        with BagWriter(path, compression=codec, chunk_size=4096, library='test', file_name='run.mcap') as bag:
            assert bag._fast is not None
            if not fast:
                bag._fast = None
            bag.add_topic(signals.TOPIC_STATE, JOINT_STATE)
            bag.add_topic(signals.TOPIC_CLOCK, CLOCK)
            for k in range(700):
                log = 10_000_000 * (k + 5 - (3 if k % 7 == 0 else 0))
                bag.write(signals.TOPIC_STATE, bytes([k % 256]) * (40 + k % 13), log)
                bag.write(signals.TOPIC_CLOCK, bytes(12), log, publish_time_ns=log + 1)
    data = files[True].read_bytes()
    assert data == files[False].read_bytes()
    assert data.count(b'\x06') and len(data) > 3 * 4096  # several chunks (opcode 0x06)
    with Reader(files[True]) as reader:
        assert sum(1 for _ in reader.messages()) == 1400


BAD_FILES = {
    'missing': (None, 'no such file'),
    'text': (b'hello\n', 'not an MCAP file'),
    'empty': (b'', 'not an MCAP file (empty)'),
    'truncated': ('half', 'truncated MCAP file'),
    'garbage inside': (b'\x89MCAP0\r\n' + bytes(64) + b'\x89MCAP0\r\n', 'corrupt MCAP file'),
}


@pytest.mark.parametrize('kind', BAD_FILES)
def test_bad_files_raise_one_line_bag_errors(kind: str, run_file: Path, tmp_path: Path) -> None:
    content, problem = BAD_FILES[kind]
    path = tmp_path / 'bad.mcap'
    if content == 'half':
        content = run_file.read_bytes()[: run_file.stat().st_size // 2]
    if content is not None:
        assert isinstance(content, bytes)
        path.write_bytes(content)
    for read in (BagReader, read_run, info_text):
        with pytest.raises(BagError) as caught:
            read(path)
        message = str(caught.value)
        assert str(path) in message and problem in message and '\n' not in message


def test_writer_errors(tmp_path: Path) -> None:
    with pytest.raises(BagError, match='cannot create'):
        BagWriter(tmp_path / 'missing' / 'x.mcap')
    with pytest.raises(BagError, match='unknown compression'):
        BagWriter(tmp_path / 'x.mcap', compression='bzip2')
    with BagWriter(tmp_path / 'x.mcap') as bag:
        with pytest.raises(BagError, match='was not added'):
            bag.write('/nope', b'', 0)
        not_strings: dict[str, Any] = {'k': 1}  # wrong on purpose: the writer must refuse it
        with pytest.raises(TypeError):
            bag.add_metadata('m', not_strings)
    with pytest.raises(BagError, match='already closed'):
        bag.write('/nope', b'', 0)


def state_message(i: int) -> bytes:
    return serialize(joint_state(i * 10_000_000, ('k',), [float(i)]))


def write_numbered(path: Path, count: int, compression: str, chunk_size: int) -> None:
    with BagWriter(path, compression=compression, chunk_size=chunk_size) as bag:
        bag.add_metadata('hsv_run', {'engine': 'test'})
        bag.add_topic(signals.TOPIC_STATE, JOINT_STATE, topics.RELIABLE)
        for i in range(count):
            bag.write(signals.TOPIC_STATE, state_message(i), i * 10_000_000)


def test_read_run_takes_a_file_written_out_of_log_time_order_in_log_time_order(tmp_path: Path) -> None:
    """read_run reads in file order and sorts only a file that is not in log-time order (a recorder writes in
    order; another writer need not): the messages come back as the log-time-ordered reader gives them, equal
    log times in file order, in small chunks so that the order crosses chunks."""
    path = tmp_path / 'shuffled.mcap'
    order = [5, 1, 1, 4, 0, 9, 2, 2, 8, 3, 7, 6]  # log times (x 10 ms); the stamps say which message it was
    with BagWriter(path, compression='none', chunk_size=256) as bag:
        bag.add_topic(signals.TOPIC_STATE, JOINT_STATE, topics.RELIABLE)
        for j, k in enumerate(order):
            bag.write(signals.TOPIC_STATE, serialize(joint_state(j * 10_000_000, ('k',), [float(j)])), k * 10_000_000)
    with BagReader(path) as bag:
        expected = [m.data for m in bag.messages()]  # the mcap reader's own log-time order
    trace = read_run(path)[signals.TOPIC_STATE]
    assert [serialize(joint_state(round(t * 1e9), ('k',), [v])) for t, v in zip(trace.t, trace.values[:, 0])] == \
        expected
    assert list(trace.values[:, 0]) == [4.0, 1.0, 2.0, 6.0, 7.0, 9.0, 3.0, 0.0, 11.0, 10.0, 8.0, 5.0]


def test_read_run_takes_internals_whose_names_change_and_refuses_a_state_that_lacks_one(tmp_path: Path) -> None:
    """A controller of another make chooses its internals' names, and may change them (found by an attack:
    a run flew, and `hsv sil` failed on its figures); the suite's own topics keep their names."""
    path = tmp_path / 'names.mcap'
    with BagWriter(path, compression='none') as bag:
        bag.add_topic(signals.TOPIC_INTERNALS, JOINT_STATE, topics.RELIABLE)
        for k, (names, values) in enumerate([(('a', 'b'), [1.0, 2.0]), (('b', 'c'), [3.0, 4.0]),
                                             (('b', 'a', 'a'), [5.0, 6.0, 7.0])]):
            bag.write(signals.TOPIC_INTERNALS, serialize(joint_state(k * 10_000_000, names, values)), k * 10_000_000)
    trace = read_run(path)[signals.TOPIC_INTERNALS]
    assert trace.names == ('a', 'b')
    assert np.array_equal(trace.values, [[1.0, 2.0], [np.nan, 3.0], [6.0, 5.0]], equal_nan=True)
    with BagWriter(path, compression='none') as bag:  # the same on the state: an error naming the message
        bag.add_topic(signals.TOPIC_STATE, JOINT_STATE, topics.RELIABLE)
        bag.write(signals.TOPIC_STATE, serialize(joint_state(0, signals.STATE, [0.0] * len(signals.STATE))), 0)
        bag.write(signals.TOPIC_STATE, serialize(joint_state(10_000_000, ('V',), [1.0])), 10_000_000)
    with pytest.raises(BagError, match=r'/hsv/state message at log time 10000000 ns: .*missing signal'):
        read_run(path)


def assert_numbered_prefix(path: Path, count: int) -> None:
    with BagReader(path) as bag:
        got = [(m.log_time_ns, m.data) for m in bag.messages()]
        assert bag.metadata['hsv_run'] == {'engine': 'test'} or count == 0
    assert got == [(i * 10_000_000, state_message(i)) for i in range(count)]


@pytest.mark.parametrize('compression', ['zstd', 'none'])
def test_recover_keeps_every_chunk_that_ends_before_the_cut(compression: str, tmp_path: Path) -> None:
    complete = tmp_path / 'complete.mcap'
    write_numbered(complete, 400, compression, chunk_size=2048)
    data = complete.read_bytes()
    with complete.open('rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunks = [(c.chunk_start_offset + c.chunk_length, (c.message_end_time - c.message_start_time) // 10_000_000 + 1)
              for c in summary.chunk_indexes]
    assert len(chunks) > 5
    ends = [end for end, _ in chunks]
    cuts = sorted({c for end in ends for c in (end - 1, end, end + 1)} | set(range(100, len(data), 997)))
    for cut in cuts:
        cut_file, out = tmp_path / 'cut.mcap', tmp_path / 'out.mcap'
        cut_file.write_bytes(data[:cut])
        expected = sum(n for end, n in chunks if end <= cut)
        assert recover(cut_file, out) == expected, cut
        assert_numbered_prefix(out, expected)
    assert recover(complete, complete) == 400  # a complete file, in place
    assert_numbered_prefix(complete, 400)


SIGKILL_WRITER = '''
import os, sys
from hsv_ros import signals
from hsv_ros.ros import topics
from hsv_ros.ros.bag import BagWriter
from hsv_ros.ros.cdr import serialize
from hsv_ros.ros.messages import joint_state
def state_message(i):  # as in test_bag.state_message
    return serialize(joint_state(i * 10_000_000, ('k',), [float(i)]))
path = sys.argv[1]
with BagWriter(path, compression='zstd', chunk_size=4096) as bag:
    bag.add_metadata('hsv_run', {'engine': 'test'})
    bag.add_topic(signals.TOPIC_STATE, topics.JOINT_STATE, topics.RELIABLE)
    size, i = os.path.getsize(path), 0
    while True:
        bag.write(signals.TOPIC_STATE, state_message(i), i * 10_000_000)
        i += 1
        if os.path.getsize(path) != size:  # a chunk reached the file: messages 0..i-1 are on disk
            size = os.path.getsize(path)
            print(i, flush=True)
'''


def test_sigkilled_writer_loses_no_completed_chunk(tmp_path: Path) -> None:
    path, out = tmp_path / 'killed.mcap', tmp_path / 'recovered.mcap'
    writer = subprocess.Popen([sys.executable, '-c', SIGKILL_WRITER, str(path)], stdout=subprocess.PIPE, text=True)
    assert writer.stdout is not None
    durable, deadline = 0, time.monotonic() + 30
    try:
        while durable < 3000 and time.monotonic() < deadline:
            line = writer.stdout.readline()
            assert line, 'writer died'
            durable = int(line)
    finally:
        writer.send_signal(signal.SIGKILL)
        writer.wait(10)
        writer.stdout.close()
    assert writer.returncode == -signal.SIGKILL
    with pytest.raises(BagError, match='truncated'):
        BagReader(path)
    recovered = recover(path, out)
    assert recovered >= durable
    assert_numbered_prefix(out, recovered)
    with Reader(out) as reader:
        assert sum(1 for _ in reader.messages()) == recovered


def test_info_text_reads_like_ros2_bag_info(run_file: Path) -> None:
    text = info_text(run_file)
    assert re.search(r'^Files: +run\.mcap$', text, re.M)
    assert re.search(r'^Bag size: +\d+\.\d KiB$', text, re.M)
    assert 'Storage id:        mcap\n' in text and 'ROS Distro:        jazzy\n' in text
    assert 'Duration:          0.990s\n' in text and 'Messages:          500\n' in text
    assert ('Topic information: Topic: /clock | Type: rosgraph_msgs/msg/Clock | Count: 100 | '
            'Serialization Format: cdr\n') in text
    assert (' ' * 19 + 'Topic: /hsv/state | Type: sensor_msgs/msg/JointState | Count: 100 | '
            'Serialization Format: cdr\n') in text
    assert 'hsv_run: engine=direct\n' in text and 'hsv_parameters: hsv_controller_node.k_V=0.08\n' in text


def test_run_metadata_round_trip() -> None:
    values = {'k_V': 0.1234567890123, 'lockstep': False, 'plant_substeps': 3, 'uncertainty_case': 'plus40'}
    meta = run_metadata(values, 'ros', 'paper')
    assert set(meta['hsv_run']) == {'scenario', 'uncertainty_case', 'engine', 'start_time', 'hsv_ros_version',
                                    'git_revision'}
    assert re.fullmatch(r'[0-9a-f]{40}|unknown', meta['hsv_run']['git_revision'])
    assert meta['hsv_parameters']['hsv_controller_node.k_V'] == '0.1234567890123'
    assert meta['hsv_parameters']['hsv_plant_node.lockstep'] == 'false'
    assert {key.split('.')[0] for key in meta['hsv_parameters']} == set(NODES)
    typed = parameters_from_metadata(meta)
    assert set(typed) == set(Config().values())
    assert {k: typed[k] for k in values} == values
    assert all(type(typed[k]) is type(known_specs()[k].default) for k in typed)


def test_recover_of_a_complete_file_keeps_its_metadata(run_file: Path, tmp_path: Path) -> None:
    """recover() of a complete run keeps its metadata and regenerates the rosbag2 record."""
    copy = tmp_path / 'copy.mcap'
    shutil.copy(run_file, copy)
    with BagReader(run_file) as bag:
        total, records = bag.message_count, bag.metadata
    assert recover(copy, tmp_path / 'again.mcap') == total
    with BagReader(tmp_path / 'again.mcap') as again:
        assert {k: v for k, v in again.metadata.items() if k != 'rosbag2'} == \
            {k: v for k, v in records.items() if k != 'rosbag2'}
        again_meta = again.bag_metadata
        assert again_meta is not None
        assert again_meta['relative_file_paths'] == ['again.mcap']
