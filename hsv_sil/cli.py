"""The ``hsv`` tool: ``hsv sil``, ``hsv info``, ``hsv replay``, ``hsv plot``, ``hsv params``, ``hsv campaign``.

ROS-dependent subcommands import the ROS glue and the runners lazily, so ``hsv sil
--engine direct`` and ``hsv --help`` work without touching rclpy.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import yaml

from hsv_ros import configuration, metrics, parameters
from hsv_ros.progress import Progress
from hsv_ros.ros.interrupt import exit_code, signals_noted, stop_word
from hsv_ros.scenarios import SCENARIOS, get_scenario
from hsv_ros.signals import TOPIC_REFERENCE, TOPIC_STATE

ENGINES = ('inproc', 'processes', 'direct')


class UsageError(Exception):
    """Bad command-line input: printed as one line, exit code 2."""


def _parse_set(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition(':=') if ':=' in item else item.partition('=')
        if not sep or not name:
            raise UsageError(f'-p {item!r}: expected NAME:=VALUE')
        out[name.strip()] = yaml.safe_load(text)
    return out


def _file_values(args: argparse.Namespace) -> dict[str, Any]:
    return configuration.load_file(args.params or configuration.default_params_file())


def run_values(args: argparse.Namespace) -> tuple[dict[str, Any], list[str]]:
    """Parameter values shared by every case, and the cases to fly."""
    scenario = get_scenario(args.scenario)
    values = _file_values(args)
    told = configuration.validate(_parse_set(args.set), 'command line', values.get('controller'))
    if args.duration is not None:
        told.update(configuration.validate({'duration': args.duration}, '--duration'))
    for name, value in {**scenario.overrides, **scenario.conditions}.items():  # the scenario's over the file's
        if args.params and name in values and values[name] != value and name not in told:
            print(f'hsv sil: note: --scenario {scenario.name} flies {name} {value!r}, not the {values[name]!r} '
                  f'of {args.params} (-p {name}:=... sets it)', file=sys.stderr)
        values[name] = value
    values.update(told)
    cases = args.case or list(scenario.cases)
    for case in cases:
        configuration.validate({'uncertainty_case': case}, '--case')
    return values, cases


def _fly(engine: str, scenario: str, values: dict[str, Any], record_path: Path | None, progress: Any,
         domain_id: int | None = None, allow_runtime_changes: bool = False, live: bool = False,
         external: dict[str, str | None] | None = None, authenticate: bool = True) -> Any:
    if engine == 'direct':
        from hsv_ros.simulation import simulate
        record = simulate(values, progress=progress)
        if record_path is not None:
            from hsv_ros.ros.run_bag import run_metadata, write_run
            write_run(record, record_path, run_metadata(values, engine, scenario))
        return record
    from hsv_sil import suite
    from hsv_sil.live import bridge_seen
    extra = [bridge_seen(configuration.Config.of(values).peer_wait_timeout)] if live else []
    record = suite.run(engine, values, record_path=record_path, progress=progress, scenario=scenario,
                       domain_id=domain_id, allow_runtime_changes=allow_runtime_changes, extra_nodes=extra,
                       external=external, authenticate=authenticate,
                       log_dir=None if record_path is None else record_path.parent)
    if record.meta.get('parameter_changes'):
        print(f'hsv sil: {values["uncertainty_case"]}: {record.meta["parameter_changes"]}', file=sys.stderr)
    return record


def _fly_case(engine: str, scenario: str, values: dict[str, Any], record_path: Path | None,
              progress: Any, domain_id: int | None = None, allow_runtime_changes: bool = False, live: bool = False,
              external: dict[str, str | None] | None = None, authenticate: bool = True
              ) -> tuple[dict[str, Any], float]:
    start = time.perf_counter()
    record = _fly(engine, scenario, values, record_path, progress, domain_id, allow_runtime_changes, live,
                  external, authenticate)
    result = metrics.compute(record, values)
    if record.meta.get('parameter_changes'):  # the run is not that of its parameters alone
        result['parameter_changes'] = record.meta['parameter_changes']
    refused = {node: counts for node, counts in record.meta.get('refused', {}).items() if counts}
    if refused:  # samples from outside the run that the nodes (and the recorder, the collector) refused
        result['refused'] = refused
    if record_path is not None and engine != 'direct':
        result['recording_complete'] = _recording_complete(record_path, values['uncertainty_case'])
    return result, time.perf_counter() - start


def _recording_complete(path: Path, case: str) -> bool:
    """Whether the recorder says its file holds every stamp of the run on every topic; if not, said on stderr (a
    controller of another make that skips stamps of its internals: the run flew, its recording lacks them)."""
    from hsv_ros.ros.bag import BagReader

    with BagReader(path) as bag:
        said = bag.metadata.get('hsv_recording', {})
    if said.get('complete') == 'true':
        return True
    print(f'hsv sil: warning: {case}: recording incomplete: {said.get("completeness", "the recorder said nothing")}',
          file=sys.stderr)
    return False


def refused_line(case: str, refused: dict[str, dict[str, int]]) -> str:
    """One line for the samples a case's nodes refused: by node, its largest counts by reason."""
    parts = []
    for node, counts in refused.items():
        top = sorted(counts.items(), key=lambda item: -item[1])
        shown = ', '.join(f'{reason} {n}' for reason, n in top[:3]) + (', ...' if len(top) > 3 else '')
        parts.append(f'{node} {sum(counts.values())} ({shown})')
    return f'{case}: refused samples not of the run (not flown on, not recorded): ' + '; '.join(parts)


def _fly_case_quietly(job: tuple[str, str, dict[str, Any], Path | None]) -> tuple[dict[str, Any], float]:
    return _fly_case(*job, None)


def cmd_sil(args: argparse.Namespace) -> int:
    if args.live is None:
        return _sil(args)
    if args.engine == 'direct':
        raise UsageError('--live needs the node suite (--engine inproc or processes)')
    if not 0 < args.live < 65536:
        raise UsageError(f'--live {args.live}: not a TCP port')
    run_values(args)  # bad parameters before the bridge starts
    from hsv_ros.ros.domain import lease
    from hsv_sil.live import LiveError, start_bridge, stop_bridge
    out = out_folder(args.out or f'runs/{datetime.now():%Y%m%d-%H%M%S}')
    args.out = str(out)
    with lease(args.domain_id) as held:
        args.domain_id = held.domain_id
        try:
            bridge = start_bridge(args.live, held.domain_id, out / 'foxglove_bridge.log')
        except LiveError as exc:
            raise UsageError(str(exc)) from None
        print(f'live view: ws://127.0.0.1:{args.live} (Foxglove: open connection, Foxglove WebSocket; '
              'layout config/foxglove/hsv_sil.json)', flush=True)
        try:
            return _sil(args)
        finally:
            stop_bridge(bridge)


def _externals(args: argparse.Namespace) -> dict[str, str | None]:
    """The suite roles ``--external`` gives to nodes of another make (:mod:`hsv_sil.external`)."""
    from hsv_sil.external import ExternalError, parse
    try:
        external = parse(args.external)
    except ExternalError as exc:
        raise UsageError(str(exc)) from None
    if external and args.engine == 'direct':
        raise UsageError('--external needs the node suite (--engine inproc or processes)')
    if args.unauthenticated and args.engine == 'direct':
        raise UsageError('--unauthenticated applies to the node suite (--engine inproc or processes)')
    return external


def _sil(args: argparse.Namespace) -> int:
    external = _externals(args)
    values, cases = run_values(args)
    config = configuration.Config.of(values)
    duration = config.duration  # a --params file need not set it
    out = out_folder(args.out or f'runs/{datetime.now():%Y%m%d-%H%M%S}')
    results: dict[str, dict[str, Any]] = {}
    try:
        timings = _fly_cases(args, args.engine, values, cases, None if args.no_record else out, external,
                             not args.quiet, results)
    except KeyboardInterrupt:  # the cases flown to their end are kept: metrics.json holds them, the line says so
        if results:
            (out / 'metrics.json').write_text(json.dumps(results, indent=2) + '\n')
            print(f'hsv sil: {len(results)} of {len(cases)} case(s) flown before the stop: {out}/metrics.json',
                  file=sys.stderr)
        raise
    (out / 'metrics.json').write_text(json.dumps(results, indent=2) + '\n')
    run_info = {'scenario': args.scenario, 'engine': args.engine, 'cases': cases,
                'parameters': values, 'wall_time_s': timings,
                'authenticated': args.engine != 'direct' and not args.unauthenticated,
                'external': {node: command or 'started by the user' for node, command in external.items()},
                'recordings': {} if args.no_record else {c: f'{c}.mcap' for c in cases}}
    ideal: dict[str, dict[str, Any]] | None = None
    conditions = get_scenario(args.scenario).conditions
    if conditions:  # the same cases without the scenario's conditions, for the table beside
        file_values = _file_values(args)
        ideal_values = {**values, **{name: file_values[name] for name in conditions}}
        # The direct engine flies the suite's nodes bit for bit; a node of another make flies only in the suite.
        ideal_engine = args.engine if external else 'direct'
        ideal = {}
        _fly_cases(args, ideal_engine, ideal_values, cases, None, external, False, ideal)
        (out / 'metrics-ideal.json').write_text(json.dumps(ideal, indent=2) + '\n')
        run_info['ideal'] = {'engine': ideal_engine, 'parameters': {n: ideal_values[n] for n in conditions},
                             'metrics': 'metrics-ideal.json'}
        changed = ', '.join(f'{n} {ideal_values[n]}' for n in conditions if ideal_values[n] != values[n])
        print(f'each cell: this run / the same with {changed} (the parameter file\'s; {ideal_engine} engine)')
    (out / 'run.json').write_text(json.dumps(run_info, indent=2) + '\n')
    print(metrics.table(results, ideal))
    figures = []
    if not args.no_record and not args.no_plot:
        unusable: tuple[type[Exception], ...] = (UsageError, *_bag_errors())
        try:  # the flights are what the run is judged on; a recording the figures cannot use is said, not fatal
            figures = _figures([out / f'{c}.mcap' for c in cases], out)
        except unusable as exc:
            print(f'hsv sil: warning: no figures: {exc}', file=sys.stderr)
    for case, m in results.items():
        if m.get('refused'):
            print(refused_line(case, m['refused']))
    total = sum(timings.values())
    speed = len(cases) * duration / total
    print(f'\n{len(cases)} case(s), {duration:g} s each, engine {args.engine}: '
          f'{total:.1f} s of compute ({speed:.{0 if speed >= 10 else 2}f}x real time)')
    print(f'results: {out}/metrics.json' + ('' if args.no_record else f'; recordings: {out}/<case>.mcap'))
    if figures:
        print('figures (from the recordings): ' + ', '.join(str(f) for f in figures))
    failed = [c for c, m in results.items() if not m['completed']]
    for case in failed:
        print(f'hsv sil: {case}: {results[case]["reason"] or "did not complete"}', file=sys.stderr)
    return 1 if failed else 0


def _fly_cases(args: argparse.Namespace, engine: str, values: dict[str, Any], cases: list[str], out: Path | None,
               external: dict[str, str | None], show_progress: bool,
               results: dict[str, dict[str, Any]]) -> dict[str, float]:
    """Each case's wall time; its metrics into ``results`` as it ends (a stop keeps the cases flown); recorded to
    ``out/<case>.mcap`` unless ``out`` is None."""
    jobs = [(engine, args.scenario, {**values, 'uncertainty_case': case},
             None if out is None else out / f'{case}.mcap') for case in cases]
    timings: dict[str, float] = {}
    if args.jobs > 1 and engine == 'direct':
        from multiprocessing import get_context
        with get_context('spawn').Pool(args.jobs) as pool:
            for case, (m, wall) in zip(cases, pool.map(_fly_case_quietly, jobs)):
                results[case], timings[case] = m, wall
        return timings
    progress = Progress(len(cases), configuration.Config.of(values).duration, enabled=show_progress)
    for i, (case, job) in enumerate(zip(cases, jobs)):
        progress.start_case(i, case)
        # A SIL run is an experiment: its nodes refuse run-time parameter changes unless told otherwise.
        results[case], timings[case] = _fly_case(*job, progress.update, args.domain_id, args.allow_runtime_changes,
                                                 args.live is not None, external, not args.unauthenticated)
    progress.finish()
    return timings


def out_folder(path: str | Path) -> Path:
    """The folder ``--out`` names, made if missing.

    :raises UsageError: it cannot be one (a file is there, no permission, a read-only place).
    """
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f'--out {path}: cannot make the folder ({exc.strerror or exc})') from None
    return out


def _sil_failure(exc: Exception) -> int:
    """One line for whatever stopped ``hsv sil``: 2 for a domain it may not take or an ``--external`` command that
    cannot start, else 1."""
    from hsv_ros.ros.domain import DomainError
    from hsv_sil.collector import SilError
    from hsv_sil.external import ExternalError

    if isinstance(exc, DomainError | ExternalError):  # a domain it may not take, a command that cannot start
        print(f'hsv sil: {exc}', file=sys.stderr)
        return 2
    what = '' if isinstance(exc, SilError) else f'{type(exc).__name__}: '
    print(f'hsv sil: {what}{exc}'.splitlines()[0], file=sys.stderr)
    return 1


def _bag_errors() -> tuple[type[Exception], ...]:
    from hsv_ros.ros.bag import BagError
    from hsv_sil.replay import ReplayError
    return BagError, ReplayError


def cmd_info(args: argparse.Namespace) -> int:
    from hsv_ros.ros.bag import info_text
    from hsv_ros.ros.run_bag import authenticated, controller_flown
    for i, path in enumerate(args.files):
        print(('\n' if i else '') + info_text(path, lambda meta: [('Authenticated', authenticated(meta)),
                                                                  ('Controller', controller_flown(meta))]))
    return 0


def _remaps(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        old, sep, new = item.partition(':=')
        if not sep or not old or not new:
            raise UsageError(f'--remap {item!r}: expected OLD:=NEW')
        out[old] = new
    return out


def cmd_replay(args: argparse.Namespace) -> int:
    from hsv_sil import replay
    if args.verify_controller:
        from hsv_sil.verify import verify_controller
        result = verify_controller(args.file, _parse_set(args.set))
        applied = (f', with {len(result.changes)} recorded parameter change(s) applied at their stamps: '
                   + '; '.join(str(c) for c in result.changes)) if result.changes else ''
        if result.ok:
            print(f'{args.file}: controller verified: {result.steps} commands bitwise equal{applied}')
            return 0
        if applied:
            print(f'{args.file}: {applied[2:]}')
        if result.mismatch is not None:
            print(f'{args.file}: controller differs at step {result.steps}: {result.mismatch}')
        if result.missing:
            print(f'{args.file}: {result.missing} recorded command(s) got no answer from the controller')
        if not result.steps:
            print(f'{args.file}: nothing to verify (no step has state, reference and command)')
        return 1
    if args.set:
        raise UsageError('-p only applies with --verify-controller')
    options = replay.PlayOptions(rate=args.rate, topics=args.topics or (), exclude_topics=args.exclude_topics or (),
                                 clock_hz=args.clock, loop=args.loop, start_offset=args.start_offset,
                                 remaps=_remaps(args.remap), wait_for_subscribers=args.wait_for_subscribers)
    import rclpy
    from rclpy.node import Node

    from hsv_ros.ros.bag import BagReader
    with BagReader(args.file) as reader:
        rclpy.init(args=[])  # not sys.argv: rcl would read hsv's own arguments
        node = Node('hsv_replay')
        try:
            with signals_noted() as stopped:  # a signal ends the playback between two messages: said, 130 / 143
                player = replay.Player(node, reader, options, warn=lambda m: print(f'hsv replay: warning: {m}',
                                                                                   file=sys.stderr))
                count = player.play(keep_going=lambda: rclpy.ok() and not stopped)
                if not args.quiet:
                    refused = sum(player.refused.values())
                    skipped = f', skipped {refused} not of their topic\'s type' if refused else ''
                    print(f'{args.file}: published {count} message(s){skipped}'
                          + (' before the stop' if stopped else ''))
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


def _figures(files: list[Path], out: Path, warn_incomplete: bool = False) -> list[Path]:
    """Figs. 1-3 regenerated from recorded runs (read back from the MCAP files); ``warn_incomplete``: a recording
    that says it lacks stamps is said on stderr (``hsv sil`` says so of its own as it flies them)."""
    from hsv_ros import plots
    from hsv_ros.ros.run_bag import read_run
    runs = {}
    for path in files:
        record = read_run(path)
        said = record.meta.get('hsv_recording', {})
        if warn_incomplete and said.get('complete') == 'false':
            print(f'hsv plot: warning: {path}: recording incomplete: {said.get("completeness", "")}', file=sys.stderr)
        missing = [t for t in (TOPIC_STATE, TOPIC_REFERENCE) if t not in record.topics]  # internals are optional
        if missing:
            raise UsageError(f'{path}: no {", ".join(missing)} recorded: not an hsv_ros run')
        name = record.meta.get('hsv_run', {}).get('uncertainty_case') or Path(path).stem
        runs[name if name not in runs else Path(path).stem] = record
    try:
        return plots.all_figures(runs, out)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def cmd_plot(args: argparse.Namespace) -> int:
    for path in _figures([Path(f) for f in args.files], out_folder(args.out), warn_incomplete=True):
        print(path)
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    try:
        specs = configuration.parameter_reference(args.controller)
    except ValueError as exc:
        raise UsageError(f'--controller {exc}') from None
    print(configuration.reference_markdown(specs) if args.format == 'markdown' else
          '\n'.join(f'{s.name} = {parameters.value_text(s.default)}  [{s.section}, {s.owner}; {configuration.kind(s)}'
                    f'{"; runtime" if not s.read_only else ""}]\n    {s.description}' for s in specs))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='hsv', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)

    sil = sub.add_parser('sil', help='fly a scenario (direct engine or the ROS 2 node suite) and report metrics',
                         epilog='exit codes: 0 every case flown to the end, converged or not (the conv column '
                                'and metrics.json say which converged); 1 a case that did not complete (diverged, '
                                'aborted) or a run that failed; 2 bad input')
    sil.add_argument('--scenario', default='paper', choices=sorted(SCENARIOS), help='scenario (default: paper)')
    sil.add_argument('--engine', default='inproc', choices=ENGINES,
                     help='inproc: nodes in one process; processes: one process per node; direct: no ROS')
    sil.add_argument('--case', action='append', help='uncertainty case to fly (repeatable; default: the scenario set)')
    sil.add_argument('--out', help='output folder (default: runs/<timestamp>)')
    sil.add_argument('--params', help='ROS 2 parameter file (default: config/hsv_params.yaml)')
    sil.add_argument('-p', '--set', action='append', default=[], metavar='NAME:=VALUE',
                     help='override one parameter (repeatable)')
    sil.add_argument('--duration', type=float, help='run length in s (overrides the scenario)')
    sil.add_argument('--no-record', action='store_true', help='do not write MCAP recordings (nor figures)')
    sil.add_argument('--no-plot', action='store_true', help='do not draw Figs. 1-3 from the recordings')
    sil.add_argument('--jobs', type=int, default=1, help='direct engine: fly this many cases in parallel')
    sil.add_argument('--quiet', action='store_true', help='no progress output')
    sil.add_argument('--allow-runtime-changes', action='store_true',
                     help='let the nodes accept parameter changes while they fly (ros2 param set, a live view); '
                          'each is logged, recorded with its stamp and reported (default: refused)')
    sil.add_argument('--live', type=int, nargs='?', const=8765, metavar='PORT',
                     help='serve the run live to Foxglove on ws://127.0.0.1:PORT (default 8765; subprotocol '
                          'foxglove.sdk.v1) with hsv_foxglove_bridge')
    sil.add_argument('--external', action='append', default=[], metavar='ROLE[=CMD]',
                     help='a node of your own in the role (controller or reference; repeatable): the suite starts '
                          'without its own node of that role, starts CMD (split as a shell would) with the run\'s '
                          'ROS_DOMAIN_ID and HSV_AUTH_KEY_FILE in its environment and ends it after the run; without '
                          '=CMD it waits (peer_wait_timeout) for a node you start. The node must take the role\'s '
                          'name (--ros-args -r __node:=hsv_controller_node): docs/interface.md')
    sil.add_argument('--unauthenticated', action='store_true',
                     help='no run key: messages carry no authentication code and none is checked (for nodes that '
                          'do not sign); said in run.json and by hsv info')
    sil.add_argument('--domain-id', type=int, metavar='N',
                     help='ROS domain of the run (default: ROS_DOMAIN_ID if exported, else a free one); '
                          'refused if another hsv run holds it')
    sil.set_defaults(func=cmd_sil)

    info = sub.add_parser('info', help='what ros2 bag info prints, plus how the run was made')
    info.add_argument('files', nargs='+', metavar='FILE.mcap')
    info.set_defaults(func=cmd_info)

    rep = sub.add_parser('replay', help='publish a recording with its timing (as ros2 bag play), '
                                        'or re-verify the controller against it')
    rep.add_argument('file', metavar='FILE.mcap')
    rep.add_argument('--rate', type=float, default=1.0, help='playback speed factor (default 1)')
    rep.add_argument('--topics', nargs='+', help='only these topics')
    rep.add_argument('--exclude-topics', nargs='+', help='not these topics')
    rep.add_argument('--clock', type=float, nargs='?', const=40.0, metavar='HZ',
                     help='publish /clock with the playback time at HZ (default 40) instead of the recorded one')
    rep.add_argument('--loop', action='store_true', help='play again and again')
    rep.add_argument('--start-offset', type=float, default=0.0, metavar='S', help='skip the first S seconds')
    rep.add_argument('--remap', action='append', default=[], metavar='OLD:=NEW', help='publish OLD as NEW')
    rep.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                     help='wait up to S seconds for every topic to have a subscriber before playing')
    rep.add_argument('--verify-controller', action='store_true',
                     help='drive a fresh controller with the recorded state and reference in lock-step; exit 0 '
                          'when every command is bitwise equal to the recorded one, else 1')
    rep.add_argument('-p', '--set', action='append', default=[], metavar='NAME:=VALUE',
                     help='with --verify-controller: change a controller parameter against the recording')
    rep.add_argument('--quiet', action='store_true')
    rep.set_defaults(func=cmd_replay)

    plot = sub.add_parser('plot', help="the paper's Figs. 1-3 from recorded runs")
    plot.add_argument('files', nargs='+', metavar='FILE.mcap')
    plot.add_argument('--out', required=True, help='folder for fig1.png, fig2.png, fig3.png and internals.png')
    plot.set_defaults(func=cmd_plot)

    prm = sub.add_parser('params', help='every parameter: its default, node section, owner, rule and meaning')
    prm.add_argument('--controller', metavar='NAME',
                     help="a controller (built in or a plugin): the components' parameters and its own "
                          "(default: the shipped file's, with every built-in controller's)")
    prm.add_argument('--format', choices=('text', 'markdown'), default='text')
    prm.set_defaults(func=cmd_params)

    from hsv_sil.campaign.cli import add_parser as add_campaign
    add_campaign(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (UsageError, parameters.ConfigError) as exc:
        print(f'hsv {args.command}: {exc}', file=sys.stderr)
        return 2
    except BrokenPipeError:
        raise  # the reader closed stdout (`hsv ... | head`): hsv_sil.entry.hsv ends quietly
    except Exception as exc:
        if args.command in ('info', 'replay', 'plot') and isinstance(exc, _bag_errors()):
            print(f'hsv {args.command}: {exc}', file=sys.stderr)
            return 2
        if args.command == 'sil':
            return _sil_failure(exc)
        raise
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (hsv_ros.ros.interrupt)
        print(f'hsv {args.command}: {stop_word(exit_code(exc))}', file=sys.stderr)
        return exit_code(exc)


if __name__ == '__main__':
    sys.exit(main())
