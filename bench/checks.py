"""Cost of checking one input sample on a node's hot path (hsv_ros.ros.inputs).

Times, per state sample of a real ``hsv_reference_node`` (not spun, called directly):

- ``decode``: decoding and validation alone (what every node did before stamps were checked);
- ``take``: the whole check: repeat test, size bound, decoding, validation, stamp rule;
- ``repeat``: a sample the plant sent again (the same bytes).

    .venv/bin/python bench/checks.py [--samples 20000]
"""
from __future__ import annotations

import argparse
import time

from hsv_reference_node.node import ReferenceNode
from hsv_ros import signals
from hsv_ros.parameters import Config
from hsv_ros.ros.messages import JointStateCodec
from hsv_ros.ros.spin import private_context


def per_sample_us(run, samples: list[bytes], repeat: int = 5) -> float:
    """Best of ``repeat`` passes of ``run(samples)``, in microseconds per sample."""
    best = float('inf')
    for _ in range(repeat):
        start = time.perf_counter()
        run(samples)
        best = min(best, time.perf_counter() - start)
    return best / len(samples) * 1e6


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=20000)
    args = parser.parse_args()
    period = Config().control_period_ns
    codec = JointStateCodec(signals.STATE)
    row = [4590.3, 33528.0, 0.0, 0.02, 0.0, 0.02, 0.001, 0.2, 0.0]
    samples = [codec.encode(k * period, row) for k in range(args.samples)]
    with private_context() as context:
        node = ReferenceNode(context=context)
        inp = node._state

        def decode(batch: list[bytes]) -> None:
            for data in batch:
                node._checked(inp.codec, data, inp.convert, 'state')

        def take(batch: list[bytes]) -> None:
            inp.reset()
            for data in batch:
                node._take(inp, data)

        def repeat(batch: list[bytes]) -> None:
            for _data in batch:
                node._take(inp, batch[-1])

        try:
            results = {name: per_sample_us(fn, samples) for name, fn in
                       (('decode', decode), ('take', take), ('repeat', repeat))}
        finally:
            node.destroy_node()
    print('| check | us per sample |')
    print('|---|---|')
    for name, us in results.items():
        print(f'| {name} | {us:.2f} |')
    print(f'| stamp rule and bounds (take - decode) | {results["take"] - results["decode"]:.2f} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
