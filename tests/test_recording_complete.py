"""A recorder started on its own: complete on every topic, /clock included, and it knows the run.

The recorder is a separate process frozen with SIGSTOP for the whole run (a recorder
starved of CPU): nothing acknowledges the suite's samples until it resumes, so every
writer must still hold them then (before: /clock lost all but its last 10). Nobody
tells it the run's parameters: it reads them from the nodes' parameter services, so
the file serves ``hsv replay --verify-controller``.
"""
from __future__ import annotations

import signal
from pathlib import Path

import pytest
from ros_fixtures import Harness, start_node, stop

from hsv_ros import signals
from hsv_ros.ros.messages import message_class, stamp_ns
from hsv_ros.ros.topics import DIAGNOSTICS, TOPICS

pytestmark = pytest.mark.ros  # needs rclpy and DDS

pytest_plugins = ['ros_fixtures']  # the harness fixture

STEPS = 1000  #: well beyond the old /clock depth (10) and state depth (100)


def recorded_samples(path: Path) -> dict[str, dict[int, tuple[tuple[str, ...], tuple[float, ...]]]]:
    """Per topic, ``{stamp: (names, values)}`` of every message, read with the ``mcap`` package and rclpy's
    deserializer; a stamp recorded twice (the plant asking again) must be the same sample twice."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    out: dict[str, dict[int, tuple[tuple[str, ...], tuple[float, ...]]]] = {}
    with open(path, 'rb') as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.topic == DIAGNOSTICS.name:  # stamped on the wall clock, once a second: not a sample stream
                continue
            msg = deserialize_message(message.data, message_class(TOPICS[channel.topic].type_name))
            if channel.topic == signals.TOPIC_CLOCK:
                ns, sample = stamp_ns(msg.clock), ((), ())
            else:
                ns, sample = stamp_ns(msg.header.stamp), (tuple(msg.name), tuple(msg.position))
            kept = out.setdefault(channel.topic, {}).setdefault(ns, sample)
            assert kept == sample, f'{path}: two different {channel.topic} samples at {ns} ns'
    return out


def recorded_stamps(path: Path) -> dict[str, set[int]]:
    """Distinct stamps per topic (:func:`recorded_samples`)."""
    return {topic: set(samples) for topic, samples in recorded_samples(path).items()}


def assert_recording_equals(path: Path, direct) -> None:
    """Every sample of every signal topic of the recording, once per stamp, bit for bit the direct run's."""
    import numpy as np
    from test_sil_runs import RECORDED

    from hsv_ros.ros.messages import seconds_to_ns

    samples = recorded_samples(path)
    for topic in RECORDED:
        trace, got = direct[topic], samples.get(topic, {})
        stamps = [seconds_to_ns(t) for t in trace.t]
        assert sorted(got) == stamps, f'{path}: {topic}: {len(got)} stamps, direct {len(stamps)}'
        assert all(got[ns][0] == trace.names for ns in stamps), f'{path}: {topic}: names'
        values = np.array([got[ns][1] for ns in stamps])
        assert values.tobytes() == trace.values.tobytes(), f'{path}: {topic}: values differ'


def test_a_stalled_standalone_recorder_loses_nothing_and_records_the_run_parameters(
        harness: Harness, ros_domain_id: int, tmp_path: Path) -> None:
    from rclpy.duration import Duration
    from rclpy.parameter import Parameter

    from hsv_controller_node.node import ControllerNode
    from hsv_plant_node.node import PEERS, PlantNode
    from hsv_reference_node.node import ReferenceNode
    from hsv_ros.parameters import RECORDER

    output = tmp_path / 'run.mcap'
    recorder = start_node('hsv_recorder_node.node', ros_domain_id, '--ros-args', '-p', f'output:={output}',
                          '-p', 'use_sim_time:=true', log=tmp_path / 'recorder.log')
    try:
        harness.add(ReferenceNode(context=harness.context))
        harness.add(ControllerNode(context=harness.context))
        # Four state subscribers: the run starts when the probe subscribes too, once the recorder has said
        # it matched every suite publisher (its parameters read first).
        plant = harness.add(PlantNode(context=harness.context, state_subscribers=4, peers=(*PEERS, RECORDER),
                                      parameter_overrides=[Parameter('duration', value=STEPS / 100.0),
                                                           Parameter('peer_wait_timeout', value=30.0),
                                                           Parameter('uncertainty_case', value='minus40')]))
        harness.listen(signals.TOPIC_STATE)
        assert harness.spin_until(lambda: plant.k > 0 or plant.finished.done(), 30.0), 'the run did not start'
        recorder.send_signal(signal.SIGSTOP)
        try:
            assert harness.spin_until(lambda: plant.over, 60.0), 'the run did not end'
            assert not plant.finished.done()  # it waits for the recorder's word that it holds the run
        finally:
            recorder.send_signal(signal.SIGCONT)
        assert harness.spin_until(plant.finished.done, 30.0)
        assert plant.exit_code() == 0 and plant.k == STEPS
        assert plant._recorder_held == STEPS  # it ended on the word, not at HELD_WAIT
        # The recorder catches up: the writers re-send what it has not acknowledged (at their next
        # heartbeat, up to 3 s later), and keep it until it has.
        for node in harness.nodes:
            for publisher in node.publishers:
                assert publisher.wait_for_all_acked(Duration(seconds=20)), f'{publisher.topic_name} unacknowledged'
        recorder.send_signal(signal.SIGINT)
        assert stop(recorder) == 0, (tmp_path / 'recorder.log').read_text()
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait()
    every = {k * plant.period_ns for k in range(STEPS)}
    stamps = recorded_stamps(output)
    for topic in (signals.TOPIC_CLOCK, signals.TOPIC_STATE, signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND,
                  signals.TOPIC_INTERNALS):
        assert stamps.get(topic) == every, {t: len(every - s) for t, s in stamps.items()}

    from hsv_ros.ros.bag import BagReader
    from hsv_ros.ros.run_bag import parameters_from_metadata
    from hsv_sil.verify import verify_controller

    with BagReader(output) as bag:
        meta = bag.metadata
    assert meta['hsv_run']['engine'] == 'nodes' and meta['hsv_run']['uncertainty_case'] == 'minus40'
    values = parameters_from_metadata(meta)
    assert values['duration'] == STEPS / 100.0 and values['k_V'] == 0.08
    assert meta['hsv_recording']['complete'] == 'true', meta['hsv_recording']
    result = verify_controller(output, domain_id=ros_domain_id)
    assert result.ok and result.steps == STEPS
