"""``hsv sil --live``: the Foxglove bridge (``hsv_foxglove_bridge``) as its own process on the run's domain.

The bridge runs in a process of its own so that forwarding never costs the run's executor
anything. Before each in-process run the run's participant waits (at most
``peer_wait_timeout``) until it sees the bridge, then (at most :data:`SUBSCRIPTIONS_WAIT`)
its subscriptions, which exist only while a client subscribes, so that the view starts at
``t = 0``; the plant then counts them as it counts every subscriber of its topics (it starts
once each has matched; no subscriber stands in for another), and the bridge is never one
of the peers it waits for by name.
"""
from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from rclpy.context import Context
from rclpy.node import Node

from hsv_sil.processes import node_env

BRIDGE = 'hsv_foxglove_bridge'
DEFAULT_PORT = 8765
START_TIMEOUT = 30.0  #: s for the bridge process to serve (imports, then bind)
STOP_TIMEOUT = 5.0
SUBSCRIPTIONS_WAIT = 1.0  #: s a run waits for the subscriptions of a bridge it sees (none without a client)
SERVING = f'[{BRIDGE}]: serving '  #: the bridge's line once its server is up


class LiveError(RuntimeError):
    """The bridge could not start; the text is its one line (a port in use: exit 2)."""


def start_bridge(port: int, domain_id: int, log: Path) -> subprocess.Popen[bytes]:
    """Start the bridge on ``127.0.0.1:port`` and wait until it serves.

    :raises LiveError: the port is in use, the bridge exited (its last line) or did not serve in time.
    """
    with socket.socket() as probe:  # a listening socket only (connections of an earlier bridge may linger)
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(('127.0.0.1', port))
        except OSError as exc:
            raise LiveError(f'port {port} on 127.0.0.1 is not free ({exc.strerror})') from None
    with open(log, 'wb') as out:
        proc = subprocess.Popen([sys.executable, '-m', 'hsv_foxglove_bridge.node', '--ros-args', '-p', f'port:={port}'],
                                env=node_env(domain_id), stdout=out, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + START_TIMEOUT
    try:
        while proc.poll() is None and SERVING not in log.read_text(errors='replace'):
            if time.monotonic() > deadline:
                raise LiveError(f'{BRIDGE} did not serve on port {port} within {START_TIMEOUT:g} s')
            time.sleep(0.05)
    except BaseException:  # the deadline, or a signal while it starts: the bridge goes too (it would hold the port)
        stop_bridge(proc)
        raise
    if proc.poll() is not None:
        lines = log.read_text(errors='replace').strip().splitlines()
        raise LiveError(lines[-1] if lines else f'{BRIDGE} exited with code {proc.returncode}')
    return proc


def stop_bridge(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def bridge_seen(timeout: float, subscribing: float = SUBSCRIPTIONS_WAIT) -> Callable[[Context], Node]:
    """A node factory for :func:`hsv_sil.inproc.run_inproc`: returns once the run's participant sees
    the bridge (at most ``timeout`` s) and then its subscriptions of ``/hsv/state`` and ``/clock``
    (at most ``subscribing`` s more: a bridge without a client subscribes to nothing)."""
    def make(context: Context) -> Node:
        node = Node('hsv_live_watch', context=context)

        def wait(condition: Callable[[], bool], seconds: float) -> None:
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline and not condition():
                time.sleep(0.01)

        wait(lambda: BRIDGE in node.get_node_names(), timeout)
        wait(lambda: all(BRIDGE in {i.node_name for i in node.get_subscriptions_info_by_topic(topic)}
                         for topic in ('/hsv/state', '/clock')), subscribing)
        return node
    return make
