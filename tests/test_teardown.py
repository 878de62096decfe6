"""The teardown deadline (hsv_ros.ros.teardown): a process stuck in C code that holds the GIL still ends, with its code.

The stand-in for the middleware's hung teardown is ``ctypes.PyDLL(None).sleep(60)``: a C call made
without releasing the GIL, as rclpy's ``destroy_when_not_in_use`` is, so no Python thread runs.
"""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from ros_fixtures import PYTHON, START_DEADLINE, node_env, wait_for

from hsv_ros.ros import teardown
from hsv_sil import processes

#: C code that holds the GIL for a minute.
HANG = 'import ctypes\ndef hung_teardown():\n    ctypes.PyDLL(None).sleep(60)\n'


def _run(code: str, env: dict[str, str] | None = None) -> tuple[subprocess.CompletedProcess[str], float]:
    t0 = time.monotonic()
    result = subprocess.run([PYTHON, '-c', code], capture_output=True, text=True, timeout=60,
                            env={**os.environ, **(env or {})})
    return result, time.monotonic() - t0


@pytest.mark.parametrize('code', [0, 3, 130])
def test_a_process_hung_in_c_with_the_gil_ends_at_the_deadline_with_its_code(code: int) -> None:
    result, took = _run(f'{HANG}from hsv_ros.ros import teardown\nprint("armed", flush=True)\n'
                        f'teardown.arm({code}, "hung", after=0.5)\nhung_teardown()\n')
    assert result.returncode == code, result.stderr
    assert took < 20, took  # 0.5 + 0.5 s and a Python start; not the minute of the sleep
    assert result.stdout == 'armed\n'
    # faulthandler's dump says where it hung, before the exit
    assert result.stderr.startswith('Timeout (0:00:00.500000)!'), result.stderr
    assert 'in hung_teardown' in result.stderr


def test_the_stacks_go_to_a_file_of_their_own_when_asked(tmp_path: Path) -> None:
    result, _ = _run(f'{HANG}from hsv_ros.ros import teardown\nteardown.arm(0, "hung", after=0.3)\nhung_teardown()\n',
                     {teardown.DUMPS: str(tmp_path)})
    assert result.returncode == 0 and result.stderr == ''
    (dump,) = tmp_path.iterdir()
    assert dump.name.startswith('hung-') and 'in hung_teardown' in dump.read_text()


def test_a_teardown_in_time_exits_as_it_would_have() -> None:
    result, took = _run('from hsv_ros.ros import teardown\nimport sys\nteardown.arm(0, "quick", after=30)\n'
                        'sys.exit(5)\n')
    assert result.returncode == 5 and result.stderr == '', result.stderr
    assert took < 20


@pytest.mark.ros
def test_a_node_whose_teardown_hangs_exits_0_after_sigint_and_hsv_sil_says_so(ros_domain_id: int,
                                                                              tmp_path: Path) -> None:
    """A node of the suite's ``run`` whose ``destroy_node`` hangs holding the GIL: SIGINT still ends it with
    exit 0 at the deadline, and ``hsv sil``'s check of its log names it."""
    log = tmp_path / 'stuck_node.log'
    code = ('import ctypes\nfrom rclpy.node import Node\nfrom hsv_ros.ros.node_params import run\n'
            'class Stuck(Node):\n'
            '    def __init__(self):\n'
            '        super().__init__("stuck_node")\n'
            '        self.create_timer(0.05, lambda: print("spinning", flush=True))\n'
            '    def destroy_node(self):\n'
            '        ctypes.PyDLL(None).sleep(60)\n'
            'raise SystemExit(run(Stuck, []))\n')
    with open(log, 'wb') as out:
        proc = subprocess.Popen([PYTHON, '-c', code], env=node_env(ros_domain_id), stdout=out,
                                stderr=subprocess.STDOUT)
    try:
        assert wait_for(lambda: 'spinning' in log.read_text(), START_DEADLINE), log.read_text()
        proc.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        assert proc.wait(timeout=30) == 0, log.read_text()
        assert time.monotonic() - t0 < teardown.AFTER + teardown.GRACE + 10
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = log.read_text()
    assert 'Timeout (0:00:05)!' in text and 'in destroy_node' in text, text
    assert processes.past_teardown_deadline({'stuck_node': log}) == ['stuck_node']
    assert processes.past_teardown_deadline({'fine': tmp_path / 'none.log'}) == []
