"""The compiled core's switch: the same functions interpreted, the disk cache keyed by the sources."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from hsv_ros import jit, signals
from hsv_ros.simulation import simulate

REPO = Path(__file__).resolve().parents[1]
FLY = '''
import json, sys
from hsv_ros.simulation import simulate
from hsv_ros import signals
r = simulate({"duration": 0.5, "uncertainty_case": "minus40", "gamma0": 0.003})
print(json.dumps({t: r[t].values.tolist() for t in (signals.TOPIC_STATE, signals.TOPIC_COMMAND)}))
'''


def test_the_core_runs_interpreted_and_says_so() -> None:
    """HSV_ROS_JIT=0: the same equations as plain Python, a one-line note, the compiled run's numbers
    to libm's last bits (not bit for bit: numba's math and the interpreter's libm calls differ)."""
    env = {**os.environ, 'HSV_ROS_JIT': '0', 'PYTHONPATH': str(REPO)}
    out = subprocess.run([sys.executable, '-c', FLY], env=env, capture_output=True, text=True, timeout=300,
                         check=True)
    assert out.stderr.strip().splitlines() == [
        'hsv_ros: the core runs interpreted (HSV_ROS_JIT=0): the same equations, about 100x slower, '
        'not bit-equal to compiled runs']
    interpreted = json.loads(out.stdout)
    compiled = simulate({'duration': 0.5, 'uncertainty_case': 'minus40', 'gamma0': 0.003})
    for topic, values in interpreted.items():
        np.testing.assert_allclose(np.array(values), compiled[topic].values, rtol=1e-11, atol=1e-13)
    assert jit.COMPILED and len(compiled[signals.TOPIC_STATE]) == 50


def test_the_cache_is_keyed_by_every_compiled_source(tmp_path: Path) -> None:
    """numba checks only a function's own file; the cache folder changes with any compiled source."""
    package = tmp_path / 'hsv_ros'
    package.mkdir()
    for name in ('jit.py', 'vehicle.py', 'parameters.py'):
        (package / name).write_text((REPO / 'hsv_ros' / name).read_text())
    before = jit.fingerprint(package)
    (package / 'parameters.py').write_text('# nothing compiled here\n')
    assert jit.fingerprint(package) == before
    (package / 'vehicle.py').write_text((package / 'vehicle.py').read_text() + '\n# a change\n')
    assert jit.fingerprint(package) != before
    assert jit.cache_dir().name == f'numba-{jit.fingerprint()}'


NRT = '''
import json
from numba.core.runtime import rtsys
from hsv_ros.simulation import simulate
simulate({"duration": 0.1})  # the runtime (and its counters) starts with the first compiled call
runs = {"ii": {}, "ce": {"controller": "ce"}, "oracle": {"controller": "oracle"},
        "robust": {"dead_zone_gamma": 1e-5, "estimate_projection": True, "sigma_modification": 1.0,
                   "alpha_c_filter_wn": 2.0, "sensor_profile": "ins_grade", "fault_elevator_effectiveness": 0.5,
                   "fault_elevator_effectiveness_onset": 0.5},
        "observer": {"gamma_observer_wn": 0.4, "sensor_profile": "ins_grade"},
        "item6": {"gamma_observer_wn": 0.4, "gamma_observer_innovation_wn": 3.0, "rate_aware_adaptation": True,
                  "sensor_profile": "ins_grade"},
        "paper_literal": {"paper_literal": True}}
out = {}
for name, values in runs.items():
    counts = []
    for duration in (1.0, 3.0):
        before = rtsys.get_allocation_stats().alloc
        simulate({**values, "duration": duration, "uncertainty_case": "minus40"})
        counts.append(rtsys.get_allocation_stats().alloc - before)
    out[name] = counts
print(json.dumps(out))
'''


def test_a_control_period_allocates_nothing() -> None:
    """The compiled loop's scratch vectors live on the stack (:func:`hsv_ros.jit.local_array`): a run's
    allocations do not grow with its length, for every built-in controller and the robust paths (numba's
    allocation counters, ``NUMBA_NRT_STATS``; a heap vector per period took ~45 % of the loop's time). The core
    is compiled without numba's runtime and cannot allocate; this catches a ``jit(heap=True)`` function in the loop."""
    env = {**os.environ, 'NUMBA_NRT_STATS': '1', 'PYTHONPATH': str(REPO)}
    out = subprocess.run([sys.executable, '-c', NRT], env=env, capture_output=True, text=True, timeout=300,
                         check=True)
    counts = json.loads(out.stdout)
    assert set(counts) == {'ii', 'ce', 'oracle', 'robust', 'observer', 'item6', 'paper_literal'}
    for name, (short, longer) in counts.items():
        assert short == longer, (name, short, longer)


def test_a_process_that_never_steps_never_imports_numba() -> None:
    """The recorder node and the command line import the core without numba; the first call of a compiled
    function imports it (:func:`hsv_ros.jit.activate`) and flies the same bits as a process that compiled
    first."""
    code = ('import sys, json; import hsv_recorder_node.node, hsv_sil.cli; before = "numba" in sys.modules; '
            'from hsv_ros import signals; from hsv_ros.simulation import simulate; r = simulate({"duration": 0.2}); '
            'print(json.dumps([before, "numba" in sys.modules, r[signals.TOPIC_COMMAND].values.tolist()]))')
    env = {**os.environ, 'PYTHONPATH': str(REPO)}
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True, timeout=300,
                         check=True)
    before, after, commands = json.loads(out.stdout)
    assert (before, after) == (False, True)
    assert commands == simulate({'duration': 0.2})[signals.TOPIC_COMMAND].values.tolist()


def test_first_compile_looks_for_this_checkouts_own_cache_entries(tmp_path, monkeypatch) -> None:
    """``python -m hsv_ros.jit`` compiles in worker processes only on a first compile: this checkout's loop not in
    the cache (numba keys its entries by the source folder's path, so another clone's entries do not count)."""
    import numba.core.caching

    from hsv_ros import jit
    from hsv_ros.simulation import simulate

    source = jit._PACKAGE / 'simulation.py'
    assert jit.cache_subpath(source) == numba.core.caching._CacheLocator.get_suitable_cache_subpath(str(source))
    simulate({'duration': 0.1})  # the loop compiled or loaded: in this process's cache
    assert not jit.first_compile()
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path))  # an empty cache
    assert jit.first_compile()
    (tmp_path / jit.cache_dir().name / jit.cache_subpath(source)).mkdir(parents=True)  # another checkout's entries
    (tmp_path / jit.cache_dir().name / 'hsv_ros_0000').mkdir()
    (tmp_path / jit.cache_dir().name / 'hsv_ros_0000' / 'simulation.fly-37.py311.nbi').touch()
    assert jit.first_compile()


def test_an_unreadable_cache_entry_is_compiled_again_with_one_line(tmp_path) -> None:
    """A cache index that cannot be read (numba's loader raises on it, in every later process) costs a compile
    and one line on stderr, not every later run: an entry point of a module of its own, compiled, its index
    overwritten, then readied in a new process."""
    import subprocess
    import sys

    import pytest

    from hsv_ros import jit
    if not jit.COMPILED:
        pytest.skip('the core runs interpreted: no cache')
    module = tmp_path / 'twice_module.py'
    module.write_text('from hsv_ros.jit import jit, ready\n\n\n@jit("f8(f8)")\ndef twice(x):\n    return 2.0 * x\n\n\n'
                      'print(ready(twice)(1.5))\n')
    env = {**__import__('os').environ, 'NUMBA_CACHE_DIR': str(tmp_path / 'cache')}

    def run() -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, str(module)], env=env, capture_output=True, text=True, timeout=120)

    first = run()
    assert first.returncode == 0 and first.stdout.strip() == '3.0', first.stderr
    (index,) = (tmp_path / 'cache').rglob('*twice*.nbi')
    index.write_text('garbage\n')
    again = run()
    assert again.returncode == 0 and again.stdout.strip() == '3.0', again.stderr
    lines = [line for line in again.stderr.splitlines() if line.startswith('hsv_ros:')]
    assert len(lines) == 1 and 'twice' in lines[0] and 'compiling it again' in lines[0], again.stderr
    assert run().stderr.count('hsv_ros: the compiled-core cache') == 0  # the entry is whole again


def test_the_core_counts_no_references_and_a_heap_array_needs_heap_true() -> None:
    """The core is compiled without numba's runtime (no reference counts: a fifth of the loop's time); a
    function that makes a heap array is refused in one line naming ``heap=True``, and compiles with it;
    ``local_array`` called from Python is a plain vector."""
    import pytest

    from hsv_ros import plant
    from hsv_ros.control import controller

    if not jit.COMPILED:
        pytest.skip('the core runs interpreted')
    for fn in (plant.step, controller.step):
        assert jit.dispatcher(jit.ready(fn)).targetoptions['_nrt'] is False

    def doubled(x: np.ndarray, out: np.ndarray) -> None:
        out[:] = x * 2.0  # an array expression: a temporary on the heap

    def doubled_on_the_heap(x: np.ndarray, out: np.ndarray) -> None:  # its own name: its own cache entry
        out[:] = x * 2.0

    signature = 'void(f8[::1], f8[::1])'
    with pytest.raises(TypeError, match=r'doubled makes an array on the heap .* jit\(\.\.\., heap=True\)'):
        jit.ready(jit.jit(signature)(doubled))
    out = np.zeros(3)
    jit.ready(jit.jit(signature, heap=True)(doubled_on_the_heap))(np.arange(3.0), out)
    assert list(out) == [0.0, 2.0, 4.0]

    from hsv_ros.control import IIController
    from hsv_ros.control.registry import PluginError, register

    def allocating_step(x: np.ndarray, p: np.ndarray, y: np.ndarray, ref: np.ndarray, cmd: np.ndarray,
                        internals: np.ndarray) -> None:
        cmd[:] = np.zeros(2)  # a heap array every period

    class Allocating(IIController):
        STEP = jit.jit('void(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1])')(allocating_step)

    with pytest.raises(PluginError, match=r"'allocating' \(.*Allocating\): STEP: .*allocating_step makes an array "
                                          r'on the heap .* heap=True'):
        register('allocating', Allocating)
    assert jit.local_array(4).shape == (4,)
