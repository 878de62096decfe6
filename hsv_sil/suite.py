"""Software-in-the-loop runs of the node suite on real DDS, recorded into a :class:`RunRecord`.

- :func:`hsv_sil.inproc.run_inproc`: plant, reference and controller in this process,
  on one ``EventsExecutor`` in a private ``Context``.
- :func:`hsv_sil.processes.run_processes`: each node its own OS process, as a deployment runs them.

Either way a :class:`~hsv_sil.collector.Collector` keeps one sample per stamp of every
signal topic, so a lock-step run can be compared sample for sample with the direct
engine (:func:`hsv_ros.simulation.simulate`). Each run gets its own ``ROS_DOMAIN_ID``
unless told otherwise. :func:`run` picks the engine and adds the recorder.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from hsv_recorder_node.node import NODE_NAME, RecorderNode
from hsv_ros.configuration import Config
from hsv_ros.parameters import NAVIGATION, NODES, REQUIRE_SETPOINT_AUTH
from hsv_ros.ros.run_bag import run_metadata
from hsv_ros.run_record import RunRecord
from hsv_sil.collector import Progress
from hsv_sil.external import described
from hsv_sil.inproc import run_inproc
from hsv_sil.processes import run_processes


def run(engine: str, values: Mapping[str, Any] | Config, *, record_path: str | Path | None = None,
        progress: Progress | None = None, domain_id: int | None = None, scenario: str = '',
        allow_runtime_changes: bool = True, authenticate: bool = True,
        extra_nodes: Iterable[Callable[[Context], Node]] = (), external: Mapping[str, str | None] | None = None,
        log_dir: str | Path | None = None) -> RunRecord:
    """One SIL run with ``engine`` ``inproc`` or ``processes``, optionally recorded to MCAP.

    ``allow_runtime_changes`` is the nodes' option of that name: false, they refuse every
    parameter change while they fly (``hsv sil`` without ``--allow-runtime-changes``).
    The run is authenticated (:mod:`hsv_ros.ros.auth`: a fresh key, every message signed,
    unsigned ones dropped) unless ``authenticate`` is false.

    The recording carries the run's metadata records
    (:func:`hsv_ros.ros.run_bag.run_metadata`) either way: in process the recorder
    runs on the suite's executor; as a process it reads them from a file.

    :param extra_nodes: in process: further nodes for the run (:func:`hsv_sil.inproc.run_inproc`).
    :param external: suite roles taken by nodes of another make, each with its command or ``None``
        (:mod:`hsv_sil.external`); the recording says so (``hsv_run`` ``foreign.<node>``).
    :param log_dir: where the commands of ``external`` write their output.
    :raises ValueError: an unknown engine.
    """
    external = dict(external or {})
    foreign = described(external)
    if engine == 'processes':
        return run_processes(values, domain_id=domain_id, progress=progress, record_path=record_path,
                             scenario=scenario, allow_runtime_changes=allow_runtime_changes,
                             authenticate=authenticate, external=external, log_dir=log_dir)
    if engine != 'inproc':
        raise ValueError(f'unknown SIL engine {engine!r} (inproc or processes)')
    # hsv sil reports the run itself: the nodes' start and outcome lines would interleave with it.
    for node in (*NODES, NAVIGATION):
        rclpy.logging.set_logger_level(node, rclpy.logging.LoggingSeverity.WARN)

    def recorder(context: Context, keyed: list[Parameter]) -> RecorderNode:
        # hsv sil reports the recordings itself; keep the recorder's warnings (missing stamps) only.
        rclpy.logging.set_logger_level(NODE_NAME, rclpy.logging.LoggingSeverity.WARN)
        node = RecorderNode(context=context, parameter_overrides=[
            Parameter('output', value=str(record_path)), Parameter('use_sim_time', value=True), *keyed,
            Parameter(REQUIRE_SETPOINT_AUTH.name, value=not allow_runtime_changes)])  # as the reference's
        for name, data in run_metadata(values, engine, scenario, foreign=foreign).items():
            node.add_metadata(name, data)
        return node

    return run_inproc(values, domain_id=domain_id, recorder=None if record_path is None else recorder,
                      progress=progress, allow_runtime_changes=allow_runtime_changes, authenticate=authenticate,
                      extra_nodes=extra_nodes, external=external, log_dir=log_dir)
