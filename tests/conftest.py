"""Shared fixtures: ROS environment, a private domain id and an rclpy context per test."""
from __future__ import annotations

import itertools
import os
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:  # rclpy only after the environment below
    from rclpy.context import Context

# Before anything imports rclpy or ament_index_python: the wheels set neither (ROS2_NOTES.md).
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

#: Test domains; above hsv_ros.ros.domain's 1..101, so tests never talk to a SIL run of the same machine.
#: ``HSV_TEST_DOMAINS=LO-HI`` narrows them, so two test sessions on one machine (two checkouts) never share one.
FIRST_TEST_DOMAIN, LAST_TEST_DOMAIN = (int(x) for x in os.environ.get('HSV_TEST_DOMAINS', '102-232').split('-'))
_domains = itertools.count()


@pytest.fixture
def ros_domain_id() -> int:
    """A domain id no other test of this session uses (until its slice's tests wrap), offset by the process id.

    Under pytest-xdist (``make test`` runs ``-n 2``) each worker has a slice of the test domains of its own,
    so two tests that run at the same time never share one. A domain another hsv run holds is skipped."""
    from hsv_ros.ros.domain import try_lease

    workers = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))
    worker = int(os.environ.get('PYTEST_XDIST_WORKER', 'gw0')[2:])
    span = (LAST_TEST_DOMAIN - FIRST_TEST_DOMAIN + 1) // workers
    for _ in range(span):  # skip a domain an hsv run outside this session holds (a user's ``--domain-id 150``)
        domain_id = FIRST_TEST_DOMAIN + worker * span + (os.getpid() % 100 + next(_domains)) % span
        probe = try_lease(domain_id)
        if probe is not None:
            probe.release()  # the test's own runs (in process or started by it) lease it themselves
            return domain_id
    pytest.fail(f'every test domain of worker {worker} is leased by another hsv run')


@pytest.fixture
def ros_context(ros_domain_id: int) -> Iterator[Context]:
    """An initialized ``rclpy.context.Context`` on the test's own domain, shut down afterwards."""
    from hsv_ros.ros.spin import private_context

    with private_context(ros_domain_id) as context:
        yield context
