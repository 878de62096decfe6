"""Soak: a free-run real-time SIL for an hour under load: missing stamps, late commands, memory per process.

Starts the suite as a deployment runs it, each node its own process: reference,
controller, recorder (writing an MCAP file), a free-running plant, and the Foxglove
bridge with a WebSocket client subscribed to every channel; beside them
``--busy`` busy loops (``while True: pass``) at ``nice -n 19``, so that they take
what the suite leaves of the cores without starving it (the machine is shared). The
plant flies ``--minutes`` of wall-clock time and ends the run itself. Meanwhile each
process's resident memory (``/proc/<pid>/status``) is sampled every ``--every`` s.

Reported:

- missing stamps per topic, from the recording's own account (``hsv_recording``, read
  back with the ``mcap`` reader);
- late commands: the plant's count of commands that reached it after it had taken the
  next step (the bound: one control period after the state they answer), its count of
  steps taken without their command (missed), and the command latency (median, p99, max);
- the lateness distribution (:func:`command_lateness`): for each stamp, the recorder's receive
  time of its command minus that of its state, in the recording (log times on the system clock).
  A command is *late* when that exceeds one control period (10 ms): the plant, stepping every
  period, took the next step on the previous command. The bound (:data:`BOUND`): at most 1 % of
  the commands late, and none more than 10 periods (100 ms) after its state;
- memory per process: the slope of the least-squares line through the RSS samples after
  the first ``--warmup`` s, in MB per hour.

Writes ``bench/results/soak-<date>-<host>.json`` (``--out`` to choose).

    .venv/bin/python bench/soak.py                          # one hour at 1x real time
    .venv/bin/python bench/soak.py --minutes 2 --warmup 30  # a trial
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from mcap.reader import make_reader

from hsv_ros import configuration
from hsv_ros.parameters import CONTROLLER, PLANT, RECORDER, REFERENCE
from hsv_ros.ros.domain import lease
from hsv_sil.live import BRIDGE, start_bridge, stop_bridge
from hsv_sil.processes import node_command, node_env

RESULTS = Path(__file__).resolve().parent / 'results'
PORT = 8798
STOP_TIMEOUT = 30.0  #: s a node has to exit after SIGINT (the recorder finishes an hour's file)


def rss_bytes(pid: int) -> int:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) * 1024
    raise RuntimeError(f'no VmRSS for process {pid}')


def growth_per_hour(t: np.ndarray, rss: np.ndarray) -> float:
    """Slope of the least-squares line through ``(t, rss)``, in bytes per hour."""
    return float(np.polyfit(t, rss, 1)[0] * 3600.0) if len(t) >= 2 else float('nan')


def client(port: int, stop: threading.Event, received: list[int], ready: threading.Event) -> None:
    """A Foxglove client: subscribe to every channel the bridge advertises and count the messages until ``stop``."""
    import websockets

    async def session() -> None:
        async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1'],  # type: ignore[list-item]
                                      max_size=None) as ws:
            subscribed: set[int] = set()
            while not stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.2)
                except TimeoutError:
                    continue
                if isinstance(frame, bytes):
                    received[0] += frame[0] == 1
                    continue
                message = json.loads(frame)
                if message.get('op') == 'advertise':
                    new = [c['id'] for c in message['channels'] if c['id'] not in subscribed]
                    subscribed.update(new)
                    await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                        {'id': c, 'channelId': c} for c in new]}))
                    ready.set()

    asyncio.run(session())


def recording_gaps(path: Path) -> dict[str, Any]:
    """The recording's own account (``hsv_recording`` metadata): per topic messages, stamps, missing stamps."""
    with open(path, 'rb') as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    recording = meta.get('hsv_recording', {})
    topics = {}
    for topic, line in recording.items():
        found = re.search(r'(\d+) messages, (\d+) stamps, (\d+) missing', line)
        if found:
            topics[topic] = dict(zip(('messages', 'stamps', 'missing'), map(int, found.groups()), strict=True))
    return {'topics': topics, 'complete': recording.get('complete'), 'completeness': recording.get('completeness'),
            'bytes': path.stat().st_size}


#: The lateness a soak must stay within: (share of commands later than one period, the latest any may be, in periods).
BOUND = (0.01, 10)
#: Upper edges of the lateness distribution's bins, in control periods (and one bin beyond the last).
LATENESS_BINS = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0)


def command_lateness(mcap: Path, period_s: float) -> dict[str, Any]:
    """How long after its state each command reached the recorder (the first of each stamp on both topics):
    quantiles, the distribution over :data:`LATENESS_BINS` (periods), the share late and whether :data:`BOUND` held."""
    first: dict[str, dict[int, int]] = {'/hsv/state': {}, '/hsv/actuator_cmd': {}}
    with open(mcap, 'rb') as f:
        for _, channel, message in make_reader(f).iter_messages(topics=list(first)):
            stamp = int.from_bytes(message.data[4:8], 'little', signed=True) * 10**9 + int.from_bytes(
                message.data[8:12], 'little')
            first[channel.topic].setdefault(stamp, message.log_time)
    states, commands = first['/hsv/state'], first['/hsv/actuator_cmd']
    lateness = np.array([(commands[k] - states[k]) * 1e-9 / period_s for k in sorted(commands) if k in states])
    if not len(lateness):
        return {'commands': 0}
    edges = [0.0, *LATENESS_BINS, float('inf')]
    counts = np.histogram(lateness, bins=edges)[0]
    late = float(np.mean(lateness > 1.0))
    return {'commands': len(lateness), 'period_s': period_s,
            'quantiles_periods': {q: float(np.quantile(lateness, float(q))) for q in ('0.5', '0.9', '0.99', '0.999')},
            'max_periods': float(lateness.max()), 'late_share': late,
            'bins_periods': {f'<= {hi:g}': int(n) for hi, n in zip(edges[1:], counts, strict=True)},
            'bound': {'late_share_at_most': BOUND[0], 'max_periods': BOUND[1],
                      'held': late <= BOUND[0] and float(lateness.max()) <= BOUND[1]}}


def plant_stats(log: Path, mcap: Path) -> dict[str, float]:
    """The plant's own account of the free run: its ``free run: steps N, commands N, missed N, ...`` line
    once it ended the run, else (stopped before its end) its last ``/diagnostics`` status in the recording."""
    for line in log.read_text(errors='replace').splitlines():
        if 'free run: ' in line:
            pairs = (item.split(' ') for item in line.split('free run: ', 1)[1].split(', '))
            return {key: float(value) for key, value in pairs}
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message
    last: dict[str, str] = {}
    with open(mcap, 'rb') as f:
        for _, _channel, message in make_reader(f).iter_messages(topics=['/diagnostics']):
            for status in deserialize_message(message.data, DiagnosticArray).status:
                if status.name == PLANT:
                    last = {v.key: v.value for v in status.values}
    if not last:
        raise SystemExit(f'soak: no "free run:" line in {log} and no {PLANT} status in {mcap}')
    return {'steps': float(last['steps']), 'missed': float(last['missed']), 'late': float(last['late']),
            'latency_median': float(last['latency_median_s']), 'latency_p99': float(last['latency_p99_s']),
            'latency_max': float(last['latency_max_s'])}


def plant_late_by_window(mcap: Path, minutes: float = 5.0) -> list[dict[str, Any]]:
    """The plant's late commands and steps in each ``minutes`` of wall time, from the running counts of its
    ``/diagnostics`` status in the recording (where in the hour the late ones were)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    counts: list[tuple[int, int, int]] = []  # (log time, steps, late) as the plant said them
    with open(mcap, 'rb') as f:
        for _, _channel, message in make_reader(f).iter_messages(topics=['/diagnostics']):
            for status in deserialize_message(message.data, DiagnosticArray).status:
                if status.name == PLANT:
                    values = {v.key: v.value for v in status.values}
                    counts.append((message.log_time, int(values['steps']), int(values['late'])))
    if not counts:
        return []
    width = int(minutes * 60e9)
    windows: list[dict[str, Any]] = []
    start, steps0, late0 = counts[0][0], 0, 0
    for k in range(int((counts[-1][0] - start) // width) + 1):
        inside = [c for c in counts if c[0] < start + (k + 1) * width]
        _, steps, late = inside[-1]
        windows.append({'from_utc': datetime.fromtimestamp((start + k * width) * 1e-9, UTC).strftime('%H:%M:%S'),
                        'steps': steps - steps0, 'late': late - late0})
        steps0, late0 = steps, late
    return windows


def bound_held(plant: dict[str, float], lateness: dict[str, Any], period_s: float) -> bool:
    """:data:`BOUND` held by both accounts: the plant's own (late commands over steps, its latest command) and
    the recorder's (:func:`command_lateness`)."""
    by_plant = plant['late'] <= BOUND[0] * plant['steps'] and plant['latency_max'] <= BOUND[1] * period_s
    return by_plant and bool(lateness.get('bound', {}).get('held'))


def summary(args: argparse.Namespace, started: datetime, samples: dict[str, list[tuple[float, int]]],
            load: list[tuple[float, float]], extra: dict[str, Any]) -> dict[str, Any]:
    """The JSON of the run so far: every process's RSS fit after the warm-up, and ``extra``."""
    rows = {}
    for name, points in samples.items():
        t = np.array([p[0] for p in points])
        rss = np.array([p[1] for p in points], dtype=float)
        kept = t >= min(args.warmup, t[-1] / 2)
        rows[name] = {'rss_after_warmup_mb': rss[kept][0] / 2**20, 'rss_end_mb': rss[-1] / 2**20,
                      'rss_max_mb': rss.max() / 2**20,
                      'growth_mb_per_hour': growth_per_hour(t[kept], rss[kept]) / 2**20, 'samples': int(kept.sum()),
                      'trace': [[round(a, 1), round(b / 2**20, 3)] for a, b in points]}
    loads = [v for _, v in load] or [float('nan')]
    return {'started_utc': started.isoformat(timespec='seconds'), 'minutes': args.minutes,
            'busy_loops_nice_19': args.busy, 'command': ' '.join(['bench/soak.py', *sys.argv[1:]]),
            'cpus': os.cpu_count(), 'load_average': {'mean': float(np.mean(loads)), 'max': float(max(loads))},
            **extra, 'processes': rows}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--minutes', type=float, default=60.0, help='wall-clock length of the run (default 60)')
    parser.add_argument('--busy', type=int, default=2, help='busy loops at nice 19 beside the suite (default 2)')
    parser.add_argument('--every', type=float, default=5.0, help='s between RSS samples (default 5)')
    parser.add_argument('--warmup', type=float, default=60.0, help='s left out of the fit (default 60)')
    parser.add_argument('--grace', type=float, default=600.0,
                        help='s past --minutes the plant may take to end the run (it falls behind on a loaded '
                             'machine) before it is stopped (default 600)')
    parser.add_argument('--out', type=Path, help='JSON file (default bench/results/soak-<date>-<host>-<min>min.json; '
                        'rewritten every minute while the run flies)')
    parser.add_argument('--keep', type=Path, help='copy the recording and the node logs into this folder')
    parser.add_argument('--read', type=Path, metavar='DIR',
                        help='fly nothing: the missing stamps and late commands of a kept run (DIR: its --keep)')
    args = parser.parse_args()
    if args.read is not None:
        period_s = configuration.Config().control_period_ns * 1e-9
        found: dict[str, Any] = {
            'read': str(args.read), 'plant': plant_stats(args.read / f'{PLANT}.log', args.read / 'soak.mcap'),
            'recording': recording_gaps(args.read / 'soak.mcap'),
            'lateness': command_lateness(args.read / 'soak.mcap', period_s),
            'plant_late_by_window': plant_late_by_window(args.read / 'soak.mcap')}
        found['bound_held'] = bound_held(found['plant'], found['lateness'], period_s)
        print(json.dumps(found, indent=1))
        if args.out:
            args.out.write_text(json.dumps(found, indent=1) + '\n')
        return 0
    wall = args.minutes * 60.0
    values = {'lockstep': False, 'real_time_factor': 1.0, 'duration': wall}
    config = configuration.Config.of(values)
    started = datetime.now(UTC)
    out = args.out or RESULTS / f'soak-{started:%Y-%m-%d-%H%M}-{socket.gethostname()}-{args.minutes:g}min.json'
    out.parent.mkdir(parents=True, exist_ok=True)
    ended: int | None = None
    samples: dict[str, list[tuple[float, int]]] = {}
    load: list[tuple[float, float]] = []
    busy: list[subprocess.Popen[bytes]] = []
    with lease() as held, tempfile.TemporaryDirectory(prefix='hsv_soak_') as tmp_name:
        tmp = Path(tmp_name)
        params = tmp / 'params.yaml'
        params.write_text(yaml.safe_dump(configuration.ros_parameter_file(config, told=True)))
        mcap_path = tmp / 'soak.mcap'
        commands = {
            REFERENCE: node_command(REFERENCE, params),
            CONTROLLER: node_command(CONTROLLER, params),
            RECORDER: [*node_command(RECORDER, None), '-p', f'output:={mcap_path}'],
            PLANT: node_command(PLANT, params, '--state-subscribers', '3', '--wait-for', RECORDER),
        }
        procs: dict[str, subprocess.Popen[bytes]] = {}
        stop, ready, received = threading.Event(), threading.Event(), [0]
        thread = threading.Thread(target=client, args=(PORT, stop, received, ready), daemon=True)
        try:
            procs[BRIDGE] = start_bridge(PORT, held.domain_id, tmp / f'{BRIDGE}.log')
            thread.start()
            if not ready.wait(30.0):
                raise SystemExit('soak: the bridge advertised no channel within 30 s')
            busy = [subprocess.Popen(['nice', '-n', '19', sys.executable, '-c', 'while True: pass'])
                    for _ in range(args.busy)]
            for name, command in commands.items():
                with open(tmp / f'{name}.log', 'wb') as log:
                    procs[name] = subprocess.Popen(command, env=node_env(held.domain_id), stdout=log,
                                                   stderr=subprocess.STDOUT)
            start = time.monotonic()
            last_write = start
            while procs[PLANT].poll() is None:
                now = time.monotonic() - start
                if now > wall + args.grace:
                    print(f'soak: the plant has not ended the run {now:.0f} s after its start (behind real '
                          'time): stopping it', file=sys.stderr)
                    break
                for name, proc in procs.items():
                    if proc.poll() is not None and name != PLANT:
                        raise SystemExit(f'soak: {name} exited with code {proc.returncode} after {now:.0f} s')
                    samples.setdefault(name, []).append((now, rss_bytes(proc.pid)))
                load.append((now, os.getloadavg()[0]))
                if time.monotonic() - last_write > 60.0:  # what a run stopped early has to show
                    last_write = time.monotonic()
                    out.write_text(json.dumps(summary(args, started, samples, load, {'finished': False}),
                                              indent=1) + '\n')
                time.sleep(args.every)
            ended = procs[PLANT].poll()
            if ended not in (None, 0):
                raise SystemExit(f'soak: the plant exited with code {ended}')
        finally:
            for spinner in busy:
                spinner.kill()
                spinner.wait()
            stop.set()
            thread.join(5.0)
            for name, proc in procs.items():
                if name != BRIDGE and proc.poll() is None:
                    proc.send_signal(2)
            for name, proc in procs.items():
                if name != BRIDGE:
                    try:
                        proc.wait(timeout=STOP_TIMEOUT)
                    except subprocess.TimeoutExpired:
                        proc.kill()
            if BRIDGE in procs:
                stop_bridge(procs[BRIDGE])
        recording = recording_gaps(mcap_path)
        plant = plant_stats(tmp / f'{PLANT}.log', mcap_path)
        lateness = command_lateness(mcap_path, config.control_period_ns * 1e-9)  # before the folder goes
        windows = plant_late_by_window(mcap_path)
        if args.keep:
            args.keep.mkdir(parents=True, exist_ok=True)
            for path in tmp.iterdir():
                shutil.copy2(path, args.keep / path.name)
    document = summary(args, started, samples, load, {
        'finished': True, 'plant_ended_the_run': ended == 0, 'late_bound_s': config.control_period_ns * 1e-9,
        'plant': plant, 'recording': recording, 'bridge_client_received': received[0], 'lateness': lateness,
        'plant_late_by_window': windows})
    rows = document['processes']
    period = config.control_period_ns * 1e-9
    document['bound_held'] = bound = bound_held(plant, lateness, period)
    print(f'{args.minutes:g} min free run at 1x, {args.busy} busy loops at nice 19, bridge + 1 client; '
          f'load average {document["load_average"]["mean"]:.2f} (mean of samples)'
          + ('' if ended == 0 else '; stopped before the plant ended the run'))
    print('| process | RSS after warm-up (MB) | RSS at the end (MB) | growth (MB/h) |')
    print('|---|---|---|---|')
    for name, row in rows.items():
        print(f'| {name} | {row["rss_after_warmup_mb"]:.1f} | {row["rss_end_mb"]:.1f} | '
              f'{row["growth_mb_per_hour"]:+.2f} |')
    missing = {t: v['missing'] for t, v in recording['topics'].items()}
    print(f'missing stamps: {missing}; recording {recording["complete"]}: {recording["completeness"]}')
    print(f'plant: {plant["steps"]:.0f} steps, {plant["late"]:.0f} late commands (bound: {period * 1e3:g} ms, '
          f'the next step), {plant["missed"]:.0f} steps without their command; latency median / p99 / max '
          f'{plant["latency_median"] * 1e3:.2f} / {plant["latency_p99"] * 1e3:.2f} / '
          f'{plant["latency_max"] * 1e3:.2f} ms')
    if lateness['commands']:
        print(f'lateness at the recorder (command after its state, periods): median / p99 / max '
              f'{lateness["quantiles_periods"]["0.5"]:.2f} / {lateness["quantiles_periods"]["0.99"]:.2f} / '
              f'{lateness["max_periods"]:.2f}; late (over 1 period) {lateness["late_share"]:.2%}; bound (at most '
              f'{BOUND[0]:.0%} late, none over {BOUND[1]} periods) '
              + ('held' if lateness['bound']['held'] else 'NOT held') + f'; bins {lateness["bins_periods"]}')
    print(f'the plant\'s late commands by {windows[1]["from_utc"] if len(windows) > 1 else "5 min"} window: '
          + ', '.join(f'{w["from_utc"]} {w["late"]}/{w["steps"]}' for w in windows))
    print(f'bound by both accounts (the plant\'s and the recorder\'s): {"held" if bound else "NOT held"}')
    print(f'bridge client received {received[0]} messages')
    out.write_text(json.dumps(document, indent=1) + '\n')
    print(f'results: {out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
