"""Envelope protection: a run that leaves the envelope stops with a reason, counts as diverged, exits 1."""
from __future__ import annotations

import math
import subprocess
import sys

import pytest

from hsv_ros import metrics, signals
from hsv_ros.envelope import Envelope, is_departure
from hsv_ros.plant import PlantState
from hsv_ros.simulation import simulate

#: A paper run whose pitch rate passes 2 deg/s at t = 0.51 s: an envelope that small is left early.
TIGHT = {'duration': 3.0, 'envelope_Q_deg_s': 2.0}
TIGHT_REASON = 'left the envelope: Q = 2.0 deg/s at t = 0.51 s'


def state(**kw: float) -> PlantState:
    s = {'t': 3.2249, 'V': 4590.3, 'h': 33528.0, 'gamma': 0.0, 'theta': 0.03, 'Q': 0.0, 'alpha': 0.03,
         'delta_e': 0.0, 'beta': 0.2, 'beta_dot': 0.0, **kw}
    return PlantState(**s)


@pytest.mark.parametrize(('changed', 'reason'), [
    ({}, None),
    ({'alpha': math.radians(31.2)}, 'alpha = 31.2 deg at t = 3.22 s'),
    ({'alpha': math.radians(-20.5)}, 'alpha = -20.5 deg at t = 3.22 s'),
    ({'Q': math.radians(-30.04)}, 'Q = -30.0 deg/s at t = 3.22 s'),
    ({'V': 999.0}, 'V = 999.0 m/s at t = 3.22 s'),
    ({'V': 8000.5}, 'V = 8000.5 m/s at t = 3.22 s'),
    ({'h': 60001.0}, 'h = 60001 m at t = 3.22 s'),
    ({'h': 9000.0}, 'h = 9000 m at t = 3.22 s'),
    ({'beta_dot': math.nan}, 'beta_dot = nan at t = 3.22 s'),
    ({'V': math.inf}, 'V = inf at t = 3.22 s'),
])
def test_departure_names_signal_value_and_time(changed: dict[str, float], reason: str | None) -> None:
    got = Envelope().departure(state(**changed))
    assert got == (None if reason is None else f'left the envelope: {reason}')
    assert is_departure(got) == (reason is not None)


def test_the_direct_engine_stops_at_the_first_state_outside() -> None:
    record = simulate(TIGHT)
    assert record.meta['diverged'] and record.meta['reason'] == TIGHT_REASON
    assert record.meta['steps'] == 51 == len(record[signals.TOPIC_STATE])  # the state outside is no sample
    assert math.degrees(abs(record[signals.TOPIC_STATE]['Q'][-1])) <= 2.0
    m = metrics.compute(record, TIGHT)
    assert not m['completed'] and not m['converged'] and m['reason'] == TIGHT_REASON


def test_hsv_sil_exits_1_and_prints_the_reason(tmp_path) -> None:
    done = subprocess.run([sys.executable, '-m', 'hsv_sil.cli', 'sil', '--engine', 'direct', '--case', 'nominal',
                           '--no-record', '--quiet', '--out', str(tmp_path), '--duration', '3',
                           '-p', 'envelope_Q_deg_s:=2.0'], capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert done.stderr.strip() == f'hsv sil: nominal: {TIGHT_REASON}'


@pytest.mark.ros
def test_lockstep_processes_stop_the_same_way(ros_domain_id: int, tmp_path) -> None:
    """The plant process ends the run at the same state (exit 1, reason logged once), the recording is
    closed and valid, and the samples equal the direct engine's."""
    from test_sil_runs import assert_bitwise_equal

    from hsv_ros.ros.bag import BagReader
    from hsv_sil.suite import run

    path = tmp_path / 'left.mcap'
    record = run('processes', TIGHT, record_path=path, domain_id=ros_domain_id)
    assert record.meta['exit_codes']['hsv_plant_node'] == 1
    assert record.meta['diverged'] and record.meta['aborted'] is None and record.meta['reason'] == TIGHT_REASON
    assert_bitwise_equal(record, simulate(TIGHT))
    with BagReader(path):  # opens: closed and valid
        pass
    from test_recording_complete import assert_recording_equals
    assert_recording_equals(path, simulate(TIGHT))  # 51 samples per topic, once per stamp, bit for bit


@pytest.mark.ros
def test_lockstep_inproc_logs_the_reason_once(ros_domain_id: int, capfd: pytest.CaptureFixture[str]) -> None:
    from test_sil_runs import assert_bitwise_equal

    from hsv_sil.inproc import run_inproc

    record = run_inproc(TIGHT, domain_id=ros_domain_id)
    assert record.meta['diverged'] and record.meta['reason'] == TIGHT_REASON
    assert_bitwise_equal(record, simulate(TIGHT))
    assert capfd.readouterr().err.count('left the envelope') == 1


@pytest.mark.ros
def test_free_run_stops_the_same_way(ros_domain_id: int) -> None:
    from hsv_sil.inproc import run_inproc

    record = run_inproc({**TIGHT, 'lockstep': False, 'real_time_factor': 5.0}, domain_id=ros_domain_id)
    assert record.meta['diverged'] and is_departure(record.meta['reason'])
    assert len(record[signals.TOPIC_STATE]) < 300
