"""``hsv campaign``: input checked before flying, outputs, and results independent of where runs fly."""
from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from hsv_sil import cli
from hsv_sil.campaign import execute, report, store
from hsv_sil.campaign.spec import CampaignSpec, expand_cases

TINY = ['--cases', 'nominal,random0-2', '--grid', 'V_step=-100,100', '--duration', '1.0', '--quiet']


def _campaign(tmp_path, name, *args, plot=False):
    out = tmp_path / name
    assert cli.main(['campaign', *TINY, '--out', str(out), *args, *([] if plot else ['--no-plot'])]) == 0
    return json.loads((out / 'campaign.json').read_text()), out


@pytest.mark.parametrize('args, message', [
    (['--grid', 'k_Z=1,2'], "unknown parameter 'k_Z'"),
    (['--grid', 'k_V=0.1,-1'], 'k_V must be > 0'),
    (['--grid', 'k_V='], 'grid k_V has no values'),
    (['--grid', 'plant_substeps=1,2.5'], 'must be an integer'),
    (['--sample', 'k_V=0.2:0.1', '--samples', '4'], 'lower bound 0.2 must be < upper bound 0.1'),
    (['--sample', 'k_V=0.1', '--samples', '4'], 'expected LO:HI'),
    (['--sample', 'plant_substeps=1:3', '--samples', '4'], 'only real-valued parameters'),
    (['--sample', 'k_V=0.1:0.2'], 'need samples >= 1'),
    (['--cases', 'random5-2'], "range 'random5-2' runs backwards"),
    (['--cases', 'nominal,bogus'], "unknown uncertainty case 'bogus'"),
    (['-p', 'beta_min:=2.0'], 'beta_min (2.0) must be < beta_max'),
    (['--grid', 'uncertainty_case=nominal'], 'with --cases'),
    (['-p', 'uncertainty_case:=plus40'], 'with --cases'),
    (['-p', 'k_Z:=1'], "set: unknown parameter 'k_Z'"),
    (['--duration', '-1'], 'duration must be > 0'),
    (['--spec', '/nonexistent.yaml'], 'cannot read'),
])
def test_bad_input_is_one_line_and_exit_2_before_flying(tmp_path, capsys, args, message):
    out = tmp_path / 'out'
    assert cli.main(['campaign', '--duration', '1', '--quiet', '--out', str(out), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count('\n') == 1 and err.startswith('hsv campaign: ')
    assert not out.exists()


def test_the_command_line_overrides_the_spec_file(tmp_path):
    spec = tmp_path / 'spec.yaml'
    spec.write_text('cases: [nominal, plus40]\ngrid: {V_step: [50, 100]}\nset: {k_V: 0.1}\nduration: 5\n')
    doc, _ = _campaign(tmp_path, 'o', '--spec', str(spec), '--jobs', '0', '-p', 'k_V:=0.09')
    assert [(r['case'], r['V_step']) for r in doc['runs']] == [
        (c, v) for c in ('nominal', 'random0', 'random1', 'random2') for v in (-100.0, 100.0)]
    assert doc['parameters']['k_V'] == 0.09 and doc['duration_s'] == 1.0


def test_a_bad_spec_file_names_the_file(tmp_path, capsys):
    spec = tmp_path / 'bad.yaml'
    spec.write_text('cases: [nominal]\ngrids: {k_V: [1]}\n')
    assert cli.main(['campaign', '--spec', str(spec), '--out', str(tmp_path / 'o')]) == 2
    assert f'{spec}: unknown key(s) grids' in capsys.readouterr().err


def test_cases_ranges_and_the_run_product():
    assert expand_cases(['nominal,random3-5', 'plus40']) == ['nominal', 'random3', 'random4', 'random5', 'plus40']
    spec = CampaignSpec.from_mapping({'cases': ['nominal', 'minus40'], 'grid': {'V_step': [-100, 100], 'lam': [20]},
                                      'sample': {'k_V': [0.05, 0.1]}, 'samples': 3, 'seed': 4, 'duration': 2},
                                     'test')
    runs = spec.runs()
    assert len(runs) == 2 * 2 * 1 * 3
    assert [r.index for r in runs] == list(range(12))
    base = spec.base_values()
    assert all(0.05 <= r.values(base)['k_V'] <= 0.1 and r.values(base)['duration'] == 2.0 for r in runs)
    lhs = sorted(r.varied['k_V'] for r in runs[:3])  # Latin hypercube: one draw in each third
    assert [int((k - 0.05) / 0.05 * 3) for k in lhs] == [0, 1, 2]
    assert spec.runs() == runs  # seeded: the same runs every time


@pytest.mark.ros  # --mcap-worst writes MCAP with rclpy's serializer
def test_outputs_and_the_command_that_reproduces_a_run(tmp_path):
    doc, out = _campaign(tmp_path, 'c', '--jobs', '0', '--mcap-worst', '1', plot=True)
    runs = doc['runs']
    assert len(runs) == 8 and {r['case'] for r in runs} == {'nominal', 'random0', 'random1', 'random2'}
    assert all({'V_step', 'peak_abs_V_error', 'converged', 'outcome', 'reason'} <= r.keys() for r in runs)
    assert doc['spec']['grid'] == {'V_step': [-100.0, 100.0]} and doc['wall_time_s'] > 0
    with (out / 'runs.csv').open() as f:
        table = list(csv.DictReader(f))
    assert [float(r['peak_abs_h_error']) for r in table] == [r['peak_abs_h_error'] for r in runs]
    text = (out / 'report.md').read_text()
    assert '- converged: ' in text and '| peak_abs_V_error |' in text
    assert (out / 'peak_errors.png').stat().st_size > 10000
    worst = next(line for line in text.splitlines() if line.startswith('| ') and '`hsv sil' in line)
    command = worst.split('`')[1].split()
    index = int(worst.split('|')[1])
    assert command[:2] == ['hsv', 'sil']
    command[-1] = str(tmp_path / 'alone')
    assert cli.main([*command[1:], '--no-record']) in (0, 1)
    alone = json.loads((tmp_path / 'alone' / 'metrics.json').read_text())
    (m,) = alone.values()
    assert all(m[k] == pytest.approx(runs[index][k], rel=1e-9, nan_ok=True) for k in m if k != 'reason')
    assert m['reason'] in (None, runs[index]['reason'])  # the row explains a run that did not converge
    from hsv_ros.ros.run_bag import read_run
    (mcap,) = (out / 'worst').glob('*.mcap')
    assert mcap.name == f'{index}-{runs[index]["case"]}.mcap'
    assert len(read_run(mcap)['/hsv/state']) == 100


def test_the_direct_engine_gives_the_batch_engine_s_numbers(tmp_path):
    batch, _ = _campaign(tmp_path, 'b', '--jobs', '0')
    direct, _ = _campaign(tmp_path, 'd', '--jobs', '0', '--engine', 'direct')
    for b, d in zip(batch['runs'], direct['runs']):
        assert b.keys() == d.keys() and b['outcome'] == d['outcome']
        assert all(b[k] == pytest.approx(d[k], rel=1e-9, nan_ok=True) for k in b if isinstance(b[k], float))


def test_realism_axes_noise_seeds_and_batch_equals_direct(tmp_path):
    """Sensor, fault and atmosphere parameters as grid axes and samples, each run its own noise; the batch
    engine's numbers are the direct engine's."""
    args = ['--grid', 'sensor_noise_scale=0.5,1', '--grid', 'fault_elevator_effectiveness=0.5',
            '--sample', 'gust_amplitude=0:10', '--samples', '2', '--noise-seeds', '--seed', '3',
            '-p', 'sensor_profile:=ins_grade', '-p', 'fault_elevator_effectiveness_onset:=0.5',
            '-p', 'turbulence_sigma_w:=1.0']
    batch, _ = _campaign(tmp_path, 'b', '--jobs', '0', *args)
    direct, _ = _campaign(tmp_path, 'd', '--jobs', '0', '--engine', 'direct', *args)
    seeds = [r['sensor_seed'] for r in batch['runs']]
    assert seeds == [3_000_000 + i for i in range(len(batch['runs']))]
    assert [r['turbulence_seed'] for r in batch['runs']] == seeds
    for b, d in zip(batch['runs'], direct['runs']):
        assert b.keys() == d.keys() and b['outcome'] == d['outcome']
        assert all(b[k] == d[k] for k in b if isinstance(b[k], float) and b[k] == b[k])


@pytest.fixture(scope='module')
def cluster():
    """Two Dask worker processes on localhost, shared by the tests of this module."""
    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host='127.0.0.1',
                      dashboard_address='127.0.0.1:0') as c, Client(c) as client:
        yield c.scheduler_address, client


def test_same_runs_bit_for_bit_in_process_one_worker_and_two(tmp_path, cluster):
    address, _ = cluster
    default, _ = _campaign(tmp_path, 'default')
    here, _ = _campaign(tmp_path, 'here', '--jobs', '0', '--chunk-size', '5')
    one, _ = _campaign(tmp_path, 'one', '--jobs', '1', '--chunk-size', '3')
    two, _ = _campaign(tmp_path, 'two', '--scheduler', address, '--chunk-size', '1')
    # Without --jobs a campaign of compiled controllers flies here, one thread per core: no cluster to start.
    threads = len(os.sched_getaffinity(0))
    assert default['scheduler'] == f'in process ({threads} thread{"s" if threads > 1 else ""})'
    assert default['chunk_size'] == 8 and here['chunk_size'] == 5
    assert (one['workers'], two['workers']) == (1, 2) and one['scheduler'] == 'LocalCluster (1 process)'
    assert json.dumps(default['runs']) == json.dumps(here['runs']) == json.dumps(one['runs']) \
        == json.dumps(two['runs'])


def _parts(runs, size):
    return ((chunk, [r.overrides() for r in chunk]) for chunk in execute.batches(runs, size))


def test_a_worker_killed_mid_campaign_loses_no_run_and_writes_none_twice(tmp_path, cluster):
    """A worker process SIGKILLed while the campaign flies on the LocalCluster: its chunks fly again
    elsewhere, and the results file holds every run once, with the bits of the runs flown here."""
    _, client = cluster
    spec = CampaignSpec.from_mapping({'cases': ['random0-7'], 'duration': 2.0}, 'test')
    base, runs = spec.base_values(), spec.runs()
    expected = [m for _, ms in execute.fly(base, _parts(runs, 8), 'batch', None, lambda done: None) for m in ms]
    pids = list(client.run(os.getpid).values())
    killed = []

    def kill_one(done):
        if not killed:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(done)

    store.create(tmp_path, {})
    rows = store.Rows(tmp_path, len(runs))
    for chunk, metrics in execute.fly(base, _parts(runs, 1), 'batch', client, kill_one):
        rows.append(report.rows(chunk, metrics, base))
    assert killed and killed[0] < len(runs)
    assert pids[0] not in client.run(os.getpid).values()  # the nanny started a new worker
    lines = (tmp_path / store.RUNS).read_text().splitlines()
    assert sorted(json.loads(line)['index'] for line in lines) == list(range(len(runs)))
    assert json.dumps(list(rows.in_order())) == json.dumps(report.rows(runs, expected, base))


def _lines(path):
    return path.read_bytes().count(b'\n') if path.exists() else 0


def _stop_partway(out, args, sig):
    """Start ``hsv campaign`` in a process of its own, send it ``sig`` once a chunk is on disk; its exit code
    and stderr, and how many runs were on disk then; ``None`` when it ended before the signal could reach it
    (a loaded machine can hold this process back for the whole campaign: exit 0 in a fresh clone's make test,
    2026-12-25 08:15 UTC), so that the caller flies it again."""
    proc = subprocess.Popen([sys.executable, '-m', 'hsv_sil.cli', 'campaign', *args], stderr=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, text=True)
    while _lines(out / store.RUNS) == 0 and proc.poll() is None:
        time.sleep(0.002)
    on_disk = _lines(out / store.RUNS)
    if proc.poll() is not None:
        proc.communicate(timeout=60)
        return None
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err, on_disk


def _stopped_partway(out, args, sig, before=None, tries=3):
    """:func:`_stop_partway` until the signal stopped a running campaign (``before``: what ``out`` held to start
    with, put back before each try)."""
    for _ in range(tries):
        if before is not None:
            shutil.rmtree(out, ignore_errors=True)
            shutil.copytree(before, out)
        elif out.exists():
            shutil.rmtree(out)
        stopped = _stop_partway(out, args, sig)
        if stopped is not None:
            return stopped
    raise AssertionError(f'the campaign ended before {sig!r} reached it in {tries} tries')


def test_a_campaign_stopped_partway_resumes_to_the_bits_of_one_flown_whole(tmp_path):
    """SIGINT, then SIGKILL of a resumed one, then --resume to the end: campaign.json's runs and runs.csv
    are those of the campaign flown without a stop."""
    what = ['--cases', 'random0-199', '--duration', '20', '--jobs', '0', '--quiet', '--no-plot']
    whole, cut = tmp_path / 'whole', tmp_path / 'cut'
    assert cli.main(['campaign', *what, '--out', str(whole)]) == 0
    code, err, first = _stopped_partway(cut, [*what, '--engine', 'direct', '--chunk-size', '3', '--out', str(cut)],
                                        signal.SIGINT)
    assert code == 130 and f'continue with hsv campaign --resume {cut}' in err and err.count('\n') == 1, err
    assert 0 < first < 200
    shutil.copytree(cut, tmp_path / 'interrupted')
    code, _, second = _stopped_partway(cut, ['--resume', str(cut), '--chunk-size', '7', '--quiet'], signal.SIGKILL,
                                       before=tmp_path / 'interrupted')
    assert code == -signal.SIGKILL and first <= second < 200
    assert cli.main(['campaign', '--resume', str(cut), '--quiet', '--no-plot']) == 0
    done, again = (json.loads((f / 'campaign.json').read_text()) for f in (whole, cut))
    assert json.dumps(again['runs']) == json.dumps(done['runs'])
    assert (cut / 'runs.csv').read_bytes() == (whole / 'runs.csv').read_bytes()
    assert done['runs_flown'] == 200 and 0 < again['runs_flown'] <= 200 - second
    assert sorted(json.loads(line)['index'] for line in (cut / store.RUNS).read_text().splitlines()) \
        == list(range(200))


def test_resume_takes_only_its_own_campaign(tmp_path, capsys):
    def refused(args, message):
        assert cli.main(['campaign', *args]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count('\n') == 1 and err.startswith('hsv campaign: '), err

    refused(['--resume', str(tmp_path), '--quiet'], f'--resume {tmp_path}: not a campaign folder')
    _, out = _campaign(tmp_path, 'c', '--jobs', '0')
    refused([*TINY, '--grid', 'V_step=-100,50', '--resume', str(out)], 'the spec differ(s) from the campaign')
    refused([*TINY, '-p', 'k_V:=0.09', '--resume', str(out)], 'the spec differ(s)')
    refused([*TINY, '--out', str(out)], f'{out} holds a campaign already: continue it with --resume {out}')
    refused(['--resume', str(out), '--out', str(tmp_path / 'elsewhere')], 'leave out --out')
    (out / store.PLAN).write_text('{"spec": 1}')
    refused(['--resume', str(out)], 'plan.json is not a campaign plan')


def test_resuming_a_finished_campaign_flies_nothing_and_writes_the_same_report(tmp_path):
    doc, out = _campaign(tmp_path, 'c', '--jobs', '0')
    assert cli.main(['campaign', '--resume', str(out), '--quiet', '--no-plot']) == 0
    again = json.loads((out / 'campaign.json').read_text())
    assert again['runs_flown'] == 0 and json.dumps(again['runs']) == json.dumps(doc['runs'])


def test_variants_and_the_study_specs_check_out():
    from pathlib import Path

    from hsv_sil.campaign.spec import load_spec
    folder = Path(__file__).resolve().parents[1] / 'config' / 'campaigns'
    specs = {p.stem: load_spec(p) for p in folder.glob('*.yaml')}
    study = specs['robustness']
    runs = study.runs()
    assert len(runs) == 27 * 8 and len(specs['paper-monte-carlo'].runs()) == 1000
    lam = [r for r in runs if r.variant == 'lambda 10']
    assert len(lam) == 27 and all(r.varied == {'lam': 10.0} for r in lam)
    assert len(specs['gains-map'].runs()) == 5 * 40
    assert len(specs['ce-tuning'].runs()) == 27 * 12 and specs['ce-tuning'].set == {'controller': 'ce'}


def test_a_variant_may_not_set_what_a_grid_varies():
    with pytest.raises(ValueError, match="variant 'a' sets lam, which is also varied"):
        CampaignSpec.from_mapping({'variants': {'a': {'lam': 10}}, 'grid': {'lam': [20, 30]}}, 'test')


def test_the_controller_is_an_axis_like_any_other_and_the_report_sets_them_side_by_side(tmp_path):
    document, out = _campaign(tmp_path, 'c', '--jobs', '0', '--grid', 'controller=ii,ce,oracle', '--oracle-distance',
                              plot=True)
    runs = document['runs']
    assert len(runs) == 4 * 2 * 3 and {r['controller'] for r in runs} == {'ii', 'ce', 'oracle'}
    assert document['spec']['oracle_distance'] is True
    assert all((r['oracle_L2_V'] == 0.0) == (r['controller'] == 'oracle') for r in runs)
    with (out / 'runs.csv').open() as f:
        rows = list(csv.DictReader(f))
    assert [r['controller'] for r in rows] == [r['controller'] for r in runs]
    text = (out / 'report.md').read_text()
    assert '## Controllers side by side' in text
    header = next(line for line in text.splitlines() if line.startswith('| metric |'))
    assert header.count('controller=') == 3 * 2  # controller x V_step
    assert '| oracle_L2_h (m s^0.5) |' in text and '| P_Q_error_final |' in text
    assert (out / 'peak_errors.png').is_file() and (out / 'map.png').exists() is False  # one numeric axis
    # What bench/comparison.py does: the report again from campaign.json's runs, the same text.
    spec = CampaignSpec.from_mapping(document['spec'], 'campaign.json')
    summary = report.Summary.of(spec, runs)
    assert report.report_markdown(document, summary, [str(out / 'peak_errors.png')]) == text


def test_a_campaign_that_varies_no_controller_still_names_it(tmp_path):
    document, out = _campaign(tmp_path, 'n', '--jobs', '0', '-p', 'controller:=ce')
    assert {r['controller'] for r in document['runs']} == {'ce'}
    assert 'oracle_L2_V' not in document['runs'][0]
    assert '## Controllers side by side' not in (out / 'report.md').read_text()


def test_the_comparison_spec_flies_the_three_controllers_with_the_gains_swept():
    from pathlib import Path

    from hsv_sil.campaign.spec import load_spec
    spec = load_spec(Path(__file__).resolve().parents[1] / 'config' / 'campaigns' / 'ii-vs-ce.yaml')
    runs = spec.runs()
    assert spec.oracle_distance and len(spec.cases) == 1005 and len(runs) == 1005 * 10
    exact = {(r.varied['controller'], r.varied.get('adaptation_gain_factor')) for r in runs
             if 'sensor_profile' not in r.varied}
    assert exact == {(c, f) for c in ('ii', 'ce') for f in (0.1, 1.0, 10.0)} | {('oracle', None)}
    noisy = {r.variant for r in runs if r.varied.get('sensor_profile') == 'ins_grade'}
    assert noisy == {'ii ins_grade', 'ce ins_grade', 'oracle ins_grade'}
