"""Cost of checking and authenticating input samples on a node's hot path (hsv_ros.ros.inputs, hsv_ros.ros.auth).

Times, per state sample of a real ``hsv_reference_node`` (not spun, called directly):

- ``decode``: decoding and validation alone (what every node did before stamps were checked);
- ``take``: the whole check: repeat test, size bound, decoding, validation, stamp rule;
- ``repeat``: a sample the plant sent again (the same bytes);
- ``take, authenticated``: the same with the run's key: the code checked first (every sample a
  new one, as across processes);

and, per message, ``encode`` against ``encode and sign`` (the code in ``header.frame_id``),
``check code`` (an HMAC) and ``check code, bytes known`` (a sample signed or checked by another
node of the same process, :meth:`hsv_ros.ros.auth.Signer.check`).

With ``--runs N`` it also flies N interleaved pairs of lock-step runs, unauthenticated and
authenticated, in process, in process with the recorder, and as processes, and prints each
engine's stepping rate (steps per second of wall time from the first state to the last) and
the median of the per-pair ratios authenticated / unauthenticated (these VMs change speed 2x
within minutes: compare within a pair only); and each run's CPU seconds (this process and the
node processes, start-up included), whose ratio unauthenticated / authenticated is the cost in
rate on a machine with nothing else to do, and moves far less with other jobs than wall time.

    .venv/bin/python bench/checks.py [--samples 2000] [--runs 5 --duration 20]
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Any

from hsv_reference_node.node import ReferenceNode
from hsv_ros import signals
from hsv_ros.configuration import Config
from hsv_ros.ros import auth
from hsv_ros.ros.messages import JointStateCodec
from hsv_ros.ros.spin import private_context

ENGINES = ('inproc', 'inproc_recorded', 'processes')


def per_sample_us(runs: dict[str, tuple[Callable[[list[bytes]], None], list[bytes]]],
                  rounds: int = 10) -> dict[str, float]:
    """Microseconds per sample of each ``run(samples)``: the best of ``rounds`` rounds, each round
    timing every run once in turn (interleaved: these VMs change speed within seconds)."""
    best = dict.fromkeys(runs, float('inf'))
    for _ in range(rounds):
        for name, (run, samples) in runs.items():
            start = time.perf_counter()
            run(samples)
            best[name] = min(best[name], (time.perf_counter() - start) / len(samples) * 1e6)
    return best


def hot_path(count: int) -> dict[str, float]:
    """Microseconds per sample of each check (see the module docstring)."""
    period = Config().control_period_ns
    row = [4590.3, 33528.0, 0.0, 0.02, 0.0, 0.02, 0.001, 0.2, 0.0]
    with tempfile.TemporaryDirectory() as tmp:
        key_file = auth.write_key(Path(tmp) / 'key')
        key = auth.authenticator(str(key_file))
        assert key is not None
        plain = JointStateCodec(signals.STATE)
        signing = JointStateCodec(signals.STATE, auth.Signer(auth.read_key(key_file), signals.TOPIC_STATE))
        samples = [plain.encode(k * period, row) for k in range(count)]
        signed = [signing.encode(k * period, row) for k in range(count)]
        with private_context() as context:
            from rclpy.parameter import Parameter

            node = ReferenceNode(context=context)
            keyed = ReferenceNode(context=context, parameter_overrides=[
                Parameter(auth.PARAMETER, value=str(key_file))])
            try:
                def decode(batch: list[bytes]) -> None:
                    for data in batch:
                        node._checked(node._state.codec, data, node._state.convert, 'state', signals.TOPIC_STATE)

                def take(batch: list[bytes], on: ReferenceNode = node) -> None:
                    on._state.reset()
                    for data in batch:
                        on._take(on._state, data)

                def repeat(batch: list[bytes]) -> None:
                    for _data in batch:
                        node._take(node._state, batch[-1])

                results = per_sample_us({
                    'decode': (decode, samples), 'take': (take, samples), 'repeat': (repeat, samples),
                    'take, authenticated': (lambda b: take(b, keyed), signed)})
            finally:
                node.destroy_node()
                keyed.destroy_node()
        signer = auth.Signer(auth.read_key(key_file), signals.TOPIC_STATE)  # a cache of its own: every check an HMAC

        def encode(batch: list[bytes], codec: JointStateCodec = plain) -> None:
            for k in range(len(batch)):
                codec.encode(k * period, row)

        def check(batch: list[bytes]) -> None:
            for data in batch:
                signer.check(data)

        def check_known(batch: list[bytes]) -> None:
            last = batch[-1]
            signer.check(last)
            for _data in batch:
                signer.check(last)

        results.update(per_sample_us({
            'encode': (encode, samples), 'encode and sign': (lambda b: encode(b, signing), samples),
            'check code': (check, signed), 'check code, bytes known': (check_known, signed)}))
    return results


def cpu_seconds() -> float:
    """CPU time (user + system) of this process and of its children that ended: a run's node processes."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


class AuthClock:
    """Time spent in the run's HMAC work (:meth:`Signer.code`, ``hex_code``, ``check``), per call, while a run
    flies in this process: patched in for one run (:meth:`share`), so the share of stepping it takes is
    measured in the same run, at the same speed of the machine, as the stepping it is compared with."""

    def __init__(self) -> None:
        self.calls: list[tuple[float, float]] = []  # (start, seconds)

    @contextmanager
    def timing(self) -> Iterator[None]:
        original = {name: getattr(auth.Signer, name) for name in ('code', 'hex_code', 'check')}
        calls = self.calls

        def timed(fn: Callable[..., Any]) -> Callable[..., Any]:
            def wrapper(*args: Any) -> Any:
                start = time.monotonic()
                out = fn(*args)
                calls.append((start, time.monotonic() - start))
                return out
            return wrapper
        for name, fn in original.items():
            setattr(auth.Signer, name, timed(fn))
        try:
            yield
        finally:
            for name, fn in original.items():
                setattr(auth.Signer, name, fn)

    def share(self, first: float, last: float) -> float:
        """Fraction of ``[first, last]`` (monotonic s: a run's stepping) spent in the timed calls (the
        end-of-run check of the collector, after the last state, is not counted)."""
        return sum(dt for start, dt in self.calls if first <= start <= last) / (last - first)


def stepping_rates(runs: int, duration: float) -> tuple[dict[str, dict[str, list[float]]],
                                                        dict[str, dict[str, list[float]]], dict[str, list[float]]]:
    """Steps per second of stepping and CPU seconds per run (every thread of every process of the run,
    start-up and shut-down included), per engine and mode, ``runs`` interleaved pairs; and, per
    authenticated run in this process, the share of its stepping spent making and checking codes
    (:class:`AuthClock`)."""
    from hsv_sil import suite

    values = {'duration': duration, 'uncertainty_case': 'nominal', 'peer_wait_timeout': 120.0}  # a busy machine
    steps = Config.of(values).step_count
    rates: dict[str, dict[str, list[float]]] = {e: {'plain': [], 'authenticated': []} for e in ENGINES}
    cpu: dict[str, dict[str, list[float]]] = {e: {'plain': [], 'authenticated': []} for e in ENGINES}
    shares: dict[str, list[float]] = {e: [] for e in ENGINES}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(runs):
            for engine in ENGINES:
                # alternate which goes first, so that neither always meets the machine's same phase
                for authenticate in ((False, True) if rep % 2 == 0 else (True, False)):
                    path = Path(tmp) / f'{engine}-{rep}-{authenticate}.mcap' if engine == 'inproc_recorded' else None
                    before = cpu_seconds()
                    clock = AuthClock()
                    with clock.timing() if authenticate and engine != 'processes' else nullcontext():
                        record = suite.run('processes' if engine == 'processes' else 'inproc', values,
                                           record_path=path, scenario='bench', authenticate=authenticate)
                    used = cpu_seconds() - before
                    if clock.calls:
                        first = record.meta['stepping_start']
                        shares[engine].append(clock.share(first, first + record.meta['stepping_time']))
                    assert record.meta['aborted'] is None and len(record[signals.TOPIC_COMMAND]) == steps
                    mode = 'authenticated' if authenticate else 'plain'
                    rates[engine][mode].append((steps - 1) / record.meta['stepping_time'])
                    cpu[engine][mode].append(used)
                    if path is not None:
                        path.unlink()
                pair = rates[engine]
                print(f'pair {rep + 1} {engine}: {pair["plain"][-1]:.0f} / {pair["authenticated"][-1]:.0f} steps/s, '
                      f'ratio {pair["authenticated"][-1] / pair["plain"][-1]:.3f}; '
                      f'CPU {cpu[engine]["plain"][-1]:.2f} / {cpu[engine]["authenticated"][-1]:.2f} s '
                      f'(load {os.getloadavg()[0]:.1f})', flush=True)
    return rates, cpu, shares


def span(xs: list[float], fmt: str = '.0f') -> str:
    """``median (min-max)``."""
    return f'{statistics.median(xs):{fmt}} ({min(xs):{fmt}}-{max(xs):{fmt}})'


def pair_table(values: dict[str, dict[str, list[float]]], unit: str, ratio_name: str,
               ratio: Callable[[float, float], float], fmt: str) -> None:
    """One markdown row per engine: both modes' ``values`` (``unit``) and the median of the pairs' ``ratio``."""
    print(f'| engine | unauthenticated: {unit}, median (min-max) | authenticated | '
          f'ratio {ratio_name}, median of pairs (min-max) |')
    print('|---|---|---|---|')
    for engine, by_mode in values.items():
        ratios = [ratio(p, a) for p, a in zip(by_mode['plain'], by_mode['authenticated'])]
        print(f'| {engine} | {span(by_mode["plain"], fmt)} | {span(by_mode["authenticated"], fmt)} | '
              f'{span(ratios, ".3f")} |')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=2000, help='samples per timed pass (default 2000)')
    parser.add_argument('--runs', type=int, default=0, metavar='N',
                        help='also fly N interleaved pairs of lock-step runs per engine (plain, authenticated)')
    parser.add_argument('--duration', type=float, default=20.0, help='s simulated per run (default 20)')
    args = parser.parse_args()
    results = hot_path(args.samples)
    print(f'machine: {os.uname().nodename}, {os.cpu_count()} cores, load average '
          f'{" ".join(f"{x:.1f}" for x in os.getloadavg())}, {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}')
    print('| check | us per sample |')
    print('|---|---|')
    for name, us in results.items():
        print(f'| {name} | {us:.2f} |')
    print(f'| stamp rule and bounds (take - decode) | {results["take"] - results["decode"]:.2f} |')
    extra = results['take, authenticated'] - results['take']
    print(f'| code on the hot path (take, authenticated - take) | {extra:.2f} |')
    if args.runs:
        rates, cpu, shares = stepping_rates(args.runs, args.duration)
        print(f'\n{args.runs} interleaved pairs of {args.duration:g} s lock-step runs (nominal):\n')
        pair_table(rates, 'steps/s', 'authenticated / unauthenticated', lambda plain, signed: signed / plain, '.0f')
        print('\nCPU seconds a run (every thread of every process of the run, start-up and shut-down included; '
              'unlike wall time, hardly moved by other jobs on the machine):\n')
        pair_table(cpu, 'CPU s', 'unauthenticated / authenticated', lambda plain, signed: plain / signed, '.2f')
        print('\nShare of an authenticated run\'s stepping spent in HMAC work (the Signer\'s codes and checks timed '
              'in the run itself; in process only):\n')
        print('| engine | share, median (min-max) |')
        print('|---|---|')
        for engine, values in shares.items():
            if values:
                print(f'| {engine} | {span([100 * v for v in values], ".2f")} % |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
