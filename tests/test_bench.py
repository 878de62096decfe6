"""Smoke test of the benchmark script on a tiny size, so that it cannot rot (no timing asserted)."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros  # needs rclpy and DDS

ROOT = Path(__file__).resolve().parents[1]


def test_bench_runs_and_writes_the_result_keys(tmp_path: Path) -> None:
    out = tmp_path / 'bench.json'
    result = subprocess.run([sys.executable, str(ROOT / 'bench' / 'run.py'), '--tiny', '--out', str(out)],
                            capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    data = json.loads(out.read_text())
    for key in ('direct_rtf', 'inproc_rtf', 'inproc_recorded_rtf', 'processes_rtf'):
        assert data[key] > 0
    for group in ('ratios', 'stepping_ratios', 'bounds'):
        assert set(data[group]) >= {'inproc_recorded_vs_direct', 'processes_vs_direct'}, group
        assert all(0 < v < 2 for k, v in data[group].items() if k.endswith('_vs_direct')), group
    # What issue 33 asks of the stepping: each repetition's ratio over its own bound, against 0.6.
    assert set(data['of_bound']) == {'inproc_vs_direct', 'inproc_recorded_vs_direct', 'processes_vs_direct'}
    assert all(v > 0 for v in data['of_bound'].values())
    assert data['targets']['inproc_recorded_vs_direct'] == data['targets']['processes_vs_direct'] == 0.6
    assert 'of the bound; target 0.6: ' in result.stdout
    assert data['compute']['plant_step_us']['median'] > 0 and data['throughput']['mcap_write_us']['median'] > 0
    assert data['transport']['two_processes_events_raw']['median'] > 0
    assert all(data['floor'][k]['median'] > 0 for k in ('inproc', 'inproc_recorder', 'processes'))
    assert '| throughput: direct engine' in result.stdout and '| floor: same, 3 processes' in result.stdout
    assert [data['free_run'][k]['busy_processes'] for k in ('idle', 'loaded')] == [0, 2]
    assert all(data['free_run'][k]['steps'] > 0 for k in ('idle', 'loaded'))


@pytest.mark.parametrize('resident', [False, True], ids=['fresh', 'resident'])
def test_compare_runs_both_trees_and_writes_the_speedups(tmp_path: Path, resident: bool) -> None:
    if shutil.which('git') is None or not (ROOT / '.git').exists():
        pytest.skip('not a git checkout')
    out = tmp_path / 'compare.json'
    tmp = (tmp_path / 'tmp').resolve()  # its own temporary worktree: other checkouts may compare meanwhile
    tmp.mkdir()
    # Both trees interpreted (HSV_ROS_JIT=0): this checks the harness (the worktree, the interleaved runs,
    # the table, the clean-up), not the speeds, and a fresh worktree's core would be compiled first (20-40 s).
    result = subprocess.run([sys.executable, str(ROOT / 'bench' / 'compare.py'), 'HEAD', '--duration', '0.2',
                             '--reps', '1', '--engines', 'inproc', '--out', str(out),
                             *(['--resident', '--stepping', 'cpu'] if resident else [])],
                            capture_output=True, text=True, timeout=300, cwd=ROOT,
                            env={**os.environ, 'TMPDIR': str(tmp), 'HSV_ROS_JIT': '0'})
    assert result.returncode == 0, result.stderr[-3000:]
    data = json.loads(out.read_text())
    assert set(data['speedup']) == {'direct', 'inproc'} and all(v > 0 for v in data['speedup'].values())
    assert data['resident'] is resident and len(data['rtf']['before']['inproc']) == 1
    assert '| inproc |' in result.stdout
    listed = subprocess.run(['git', 'worktree', 'list'], cwd=ROOT, capture_output=True, text=True).stdout
    before = Path(result.stderr.split('before: HEAD in ', 1)[1].split()[0])
    assert before.parent.parent == tmp and not before.exists()  # the temporary worktree is gone
    assert str(before) not in listed


def test_campaign_bench_runs_and_writes_the_result_keys(tmp_path: Path) -> None:
    out = tmp_path / 'campaign.json'
    result = subprocess.run([sys.executable, str(ROOT / 'bench' / 'campaign.py'), '--runs', '3', '--scalar-runs', '2',
                             '--duration', '0.5', '--jobs', '0', '--memory-runs', '1000', '--out', str(out)],
                            capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    data = json.loads(out.read_text())
    assert (data['runs'], data['sim_seconds'], data['client_runs']) == (3, 0.5, 1000)
    assert data['client_bytes'] > 1000 * data['result_row_json_bytes'] / 10  # the rows are held
    assert all(data[k] > 0 for k in ('wall_s', 'runs_per_s', 'scalar_runs_per_s', 'speedup_vs_scalar'))
    assert data['max_rel_metric_difference_batch_vs_direct'] < 1e-9
    assert '| speed-up' in result.stdout


def test_budget_probes_both_engines_and_adds_up_to_the_period(tmp_path: Path) -> None:
    """bench/budget.py: the probes count in this process and in each node process (through sitecustomize),
    and in process the categories, middleware the rest, add up to the period (a node process counts its whole life,
    so as processes their sum may exceed it: ``concurrent_us``)."""
    out = tmp_path / 'budget.json'
    result = subprocess.run([sys.executable, str(ROOT / 'bench' / 'budget.py'), '--engines', 'inproc_recorded',
                             'processes', '--duration', '0.5', '--reps', '1', '--out', str(out)],
                            capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    engines = json.loads(out.read_text())['engines']
    for engine in ('inproc_recorded', 'processes'):
        entry = engines[engine]
        assert entry['period_us_without_probes'] > 0 and entry['budget_us']['law'] > 0, engine
    inproc = engines['inproc_recorded']
    assert inproc['budget_us']['recording'] > 0
    assert all(us >= 0 for entry in engines.values() for us in entry['budget_us'].values()), engines
    nodes = engines['processes']['by_node_us']
    assert set(nodes) == {'hsv_plant_node', 'hsv_reference_node', 'hsv_controller_node'}
    assert all(cats['law'] > 0 and cats['bookkeeping'] > 0 and cats['encode and sign'] > 0 for cats in nodes.values())
