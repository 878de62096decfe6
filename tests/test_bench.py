"""Smoke test of the benchmark script on a tiny size, so that it cannot rot (no timing asserted)."""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_bench_runs_and_writes_the_result_keys(tmp_path: Path) -> None:
    out = tmp_path / 'bench.json'
    result = subprocess.run([sys.executable, str(ROOT / 'bench' / 'run.py'), '--tiny', '--out', str(out)],
                            capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    data = json.loads(out.read_text())
    for key in ('direct_rtf', 'inproc_rtf', 'inproc_recorded_rtf', 'processes_rtf'):
        assert data[key] > 0
    assert set(data['ratios']) >= {'inproc_recorded_vs_direct', 'processes_vs_direct'}
    assert data['compute']['plant_step_us']['median'] > 0
    assert data['transport']['two_processes_events']['median'] > 0
    assert '| throughput: direct engine' in result.stdout
