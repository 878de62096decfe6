"""The README and the manual in docs/ cannot rot: every relative link resolves, every command is checked.

A command lives in a ```sh block of README.md or docs/*.md, one a line (``\\`` continues it, ``#``
starts a comment); a line that looks like a command in any other block fails the test, so none
hides from the checks. Each command is checked by its program, without flying anything:

- ``hsv ...`` (also ``.venv/bin/hsv``, ``ros2 run hsv_ros hsv``): parsed by hsv's own parser
  (:func:`hsv_sil.cli.build_parser`), and for ``hsv sil`` and ``hsv campaign`` resolved as the
  command would before it flies (the parameter files, ``-p`` values, cases, grids, specs);
- ``python bench/X.py ...``: parsed by the script's own parser (its ``main`` stops at ``parse_args``);
- ``python -c CODE``: compiled, every name it imports importable;
- a node (``hsv_plant_node ...``, ``ros2 run hsv_ros <node> ...``): its own options by its parser,
  every ``--params-file`` read and checked, every ``-p`` a parameter the node declares, with a
  valid value;
- ``ros2 launch hsv_ros sil.launch.py ARGS``: resolved by :func:`hsv_sil.launch_plan.plan`, what the
  launch file runs; ``ros2 param set``: a run-time parameter of that node, a valid value;
  ``ros2 topic pub``: a suite topic of that type, the message its signals;
- ``make T``: a target of the Makefile (``make demo``'s ``hsv`` command resolved as above).

Besides, :data:`RUN_BY` names the test that runs what a command does (the test must exist), and
:data:`HAND_CHECKED` the few commands that need what the tests lack, with the reason. Every
file a command names (``config/...``, ``bench/...``) must exist, and inline ``hsv ...`` and
``bench/X.py ...`` spans of the prose may use only options their parser has.
"""
from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import re
import shlex
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from hsv_ros import configuration

REPO = Path(__file__).resolve().parents[1]
PAGES = (REPO / 'README.md', *sorted((REPO / 'docs').glob('*.md')))

#: What looks like a command: outside a ```sh block it fails the test.
COMMAND = re.compile(r'^(\$ )?(\.venv/bin/|hsv (sil|info|replay|plot|campaign)( |$)|hsv_\w+_node |hsv_foxglove_bridge '
                     r'|ros2 |make |colcon |source |dask |python|bench/\w+\.py( --|$)|pytest |export )')
#: A file of the repository named in a command or a code span.
REPO_PATH = re.compile(r'^(config|bench|docs|examples|launch|tests|hsv_\w+)/[\w./-]*$')

#: Commands whose run is a test of the suite: command -> ``tests/file.py::test_name``.
RUN_BY: dict[str, str] = {
    'make demo': 'tests/test_cli.py::test_demo_pipeline_on_a_short_scenario',
    'hsv_foxglove_bridge --ros-args -p port:=8765':
        'tests/test_foxglove.py::test_a_client_sees_every_topic_and_the_run_bit_for_bit',
    'ros2 launch hsv_ros sil.launch.py live:=true live_port:=8765':
        'tests/test_launch_plan.py::test_live_starts_the_foxglove_bridge_on_its_port',
    'ros2 launch hsv_ros sil.launch.py uncertainty_case:=minus40 duration:=20.0 record:=true output:=run.mcap':
        'tests/test_colcon.py::test_launch_arguments_take_effect',
    'colcon build': 'tests/test_colcon.py::test_install_layout',
    'colcon test --packages-select hsv_ros':
        'tests/test_colcon.py::test_colcon_test_runs_pytest_and_test_result_counts_it',
    'colcon test-result --verbose': 'tests/test_colcon.py::test_colcon_test_runs_pytest_and_test_result_counts_it',
    'hsv_plant_node --ros-args --params-file config/hsv_params.yaml -p uncertainty_case:=minus40':
        'tests/test_colcon.py::test_installed_nodes_complete_a_lockstep_run',
    'hsv info runs/<stamp>/minus40.mcap': 'tests/test_replay.py::test_hsv_info_says_whether_the_run_was_authenticated',
    'hsv replay runs/<stamp>/minus40.mcap --rate 10 --clock':
        'tests/test_replay.py::test_player_publishes_with_recorded_timing_topics_and_remap',
    'hsv replay runs/<stamp>/minus40.mcap --verify-controller':
        'tests/test_replay.py::test_verify_controller_passes_on_an_unchanged_controller',
    'hsv plot runs/<stamp>/*.mcap --out figs/': 'tests/test_cli.py::test_plot_from_recordings',
    "python -c from hsv_ros.ros.bag import recover; print(recover('killed.mcap', 'recovered.mcap'))":
        'tests/test_bag.py::test_recover_keeps_every_chunk_that_ends_before_the_cut',
    'ros2 param set /hsv_plant_node fault_elevator_effectiveness 0.5':
        'tests/test_fault_injection.py::test_a_fault_set_at_run_time_is_recorded_and_reflown_bit_for_bit',
    'python examples/foreign_controller/pd_controller_node.py --ros-args -r __node:=hsv_controller_node':
        'tests/test_foreign_node.py::test_hsv_sil_waits_for_a_node_the_user_starts_and_says_what_to_give_it',
    'hsv sil --case nominal --external controller=python examples/foreign_controller/pd_controller_node.py '
    '--ros-args -r __node:=hsv_controller_node':
        'tests/test_foreign_node.py::test_hsv_sil_external_flies_the_example_node_as_the_plugin_flies_bit_for_bit',
    'hsv sil --case nominal --external controller':
        'tests/test_foreign_node.py::test_hsv_sil_waits_for_a_node_the_user_starts_and_says_what_to_give_it',
    'hsv sil --case nominal --unauthenticated --external controller=python my_node.py --ros-args -r '
    '__node:=hsv_controller_node':
        'tests/test_foreign_node.py::test_bad_behaviour_of_a_foreign_controller_is_one_line_naming_node_topic_and_stamp',
    'pytest examples/hsv_example_controllers/tests':
        'tests/test_examples.py::test_the_example_tests_pass_as_a_user_runs_them',
}
#: Every command of docs/controllers.md flies the example plugin, which only that test installs.
CONTROLLERS_MD = 'tests/test_examples.py::test_every_command_of_docs_controllers_md_flies_the_example'

#: Commands no test can run, and why (checked by hand; the page says when).
HAND_CHECKED: dict[str, str] = {
    'make test': 'the command that runs this test',
    'hsv sil --scenario short --live': 'five 20 s cases in the node suite with the bridge (too long for make test; '
                                       'docs/ros-tools.md says when it was flown). tests/test_foxglove.py flies the '
                                       'bridge as it starts it and test_hsv_sil_live_refuses_a_port_in_use the '
                                       'command up to the bridge; here its arguments are parsed and resolved',
    'source install/setup.bash': 'a shell builtin on a colcon workspace (tests/test_colcon.py sets the same '
                                 'PYTHONPATH and AMENT_PREFIX_PATH itself)',
    'dask scheduler --host 10.0.0.1 --port 8786': 'a scheduler for other machines (tried by hand with 127.0.0.1; '
                                                  'tests/test_campaign.py starts its cluster in Python)',
    'dask worker tcp://10.0.0.1:8786 --nworkers 8 --nthreads 1': 'workers on other machines (as above)',
    'ros2 topic pub --once /hsv/setpoint sensor_msgs/msg/JointState '
    '{name: [h_cmd, V_cmd], position: [34000.0, 4690.0]}':
        'needs ros2cli, which has no wheels (checked by hand, docs/ros-tools.md "Checked by hand"); '
        'tests/test_nodes_reference.py::test_setpoint_changes_the_targets publishes the message through rclpy',
}

#: Programs of which the test can only check that they are there: their commands need RUN_BY or HAND_CHECKED.
STATIC_ONLY = ('colcon', 'pytest', 'dask', 'source')
#: Paths in code spans that are not files of today's tree, on purpose.
NOT_FILES = {
    'hsv_ros/batch/': 'the numpy mirror of the loop the compiled core replaced (design.md, envelope.md: history)',
    'hsv_ros/plant.environment': "a module's attribute (hsv_ros/plant.py's environment)",
}
NODES = ('hsv_plant_node', 'hsv_reference_node', 'hsv_controller_node', 'hsv_navigation_node', 'hsv_recorder_node',
         'hsv_foxglove_bridge')


# --- reading the pages ---------------------------------------------------------------------------

def blocks(text: str) -> Iterator[tuple[str, list[str]]]:
    """``(kind, lines)`` of each fenced block (kind: its info string) and each indented block (kind ``''``)."""
    lines = text.split('\n')
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith('```'):
            kind, body = line[3:].strip(), []
            i += 1
            while i < len(lines) and not lines[i].startswith('```'):
                body.append(lines[i])
                i += 1
            yield kind, body
        elif line.startswith('    ') and line.strip() and (i == 0 or not lines[i - 1].strip()):
            body = []
            while i < len(lines) and (lines[i].startswith('    ') or not lines[i].strip()):
                body.append(lines[i][4:])
                i += 1
            yield '', body
            continue
        i += 1


def commands(path: Path) -> list[list[str]]:
    """The words of each command of the ``sh`` blocks of a page: continuation lines joined, comments
    dropped, ``a && b`` two commands."""
    found = []
    for kind, body in blocks(path.read_text()):
        if kind != 'sh':
            continue
        for line in '\n'.join(body).replace('\\\n', ' ').splitlines():
            words = shlex.split(line, comments=True)
            while '&&' in words:
                found.append(words[:words.index('&&')])
                words = words[words.index('&&') + 1:]
            if words:
                found.append(words)
    return found


def key(words: list[str]) -> str:
    """A command as :data:`RUN_BY` and :data:`HAND_CHECKED` spell it: its words, ``.venv/bin/`` dropped."""
    return ' '.join([words[0].removeprefix('.venv/bin/'), *words[1:]])


def every_command() -> list[tuple[Path, list[str]]]:
    return [(page, words) for page in PAGES for words in commands(page)]


def code_spans(text: str) -> list[str]:
    """Inline code spans of the prose (fenced blocks left out), a span broken over lines joined."""
    prose = re.sub(r'^```.*?^```', '', text, flags=re.M | re.S)
    return [' '.join(s.split()) for s in re.findall(r'(?<!`)`([^`]+)`(?!`)', prose)]


# --- links ---------------------------------------------------------------------------------------

def slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    text = re.sub(r'\[([^\]]*)\]\([^)]*\)', r'\1', heading).replace('`', '').strip().lower()
    return re.sub(r'[^\w\- ]', '', text).replace(' ', '-')


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    prose = re.sub(r'^```.*?^```', '', path.read_text(), flags=re.M | re.S)
    for heading in re.findall(r'^#{1,6} (.+?)\s*#*$', prose, re.M):
        base = slug(heading)
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f'{base}-{n}')
    return out


def links(path: Path) -> list[str]:
    prose = re.sub(r'^```.*?^```', '', path.read_text(), flags=re.M | re.S)
    prose = re.sub(r'`[^`]*`', '', prose)
    return re.findall(r'\]\(([^)\s]+)(?:\s+"[^"]*")?\)', prose)


def test_every_relative_link_resolves_to_a_file_and_a_heading() -> None:
    broken = []
    for page in PAGES:
        for target in links(page):
            if re.match(r'^[a-z]+:', target):
                continue
            file, _, anchor = target.partition('#')
            resolved = (page.parent / file).resolve() if file else page
            where = f'{page.relative_to(REPO)}: ({target})'
            if not resolved.exists():
                broken.append(f'{where}: no {file}')
            elif anchor and (resolved.suffix != '.md' or anchor not in anchors(resolved)):
                broken.append(f'{where}: no heading #{anchor} in {resolved.relative_to(REPO)}')
    assert not broken, '\n'.join(broken)


def test_the_readme_and_the_index_link_every_page() -> None:
    def linked(page: Path) -> set[Path]:
        return {(page.parent / t.partition('#')[0]).resolve() for t in links(page) if not re.match(r'^[a-z]+:', t)}
    manual = {p.resolve() for p in PAGES[1:] if p.name != 'README.md'}
    reports = {p for p in manual if p.name.endswith('-report.md')}  # linked from comparison.md and the index
    assert manual - reports - linked(REPO / 'README.md') == set()
    assert manual - linked(REPO / 'docs' / 'README.md') == set()
    assert (REPO / 'docs' / 'README.md').resolve() in linked(REPO / 'README.md')


def test_the_fault_table_names_every_test_of_test_faults_and_only_tests_that_exist() -> None:
    """tests/test_faults.py says each of its tests is one row of docs/faults.md: keep it true."""
    table = (REPO / 'docs' / 'faults.md').read_text()
    named = set(re.findall(r'`(test_\w+)', table))
    defined = {name for f in (REPO / 'tests').glob('test_*.py') for name in _test_names(f)}
    assert {n for n in named if not any(d.startswith(n) for d in defined)} == set()
    assert set(_test_names(REPO / 'tests' / 'test_faults.py')) - named == set()


# --- commands ------------------------------------------------------------------------------------

def test_commands_live_in_sh_blocks_only() -> None:
    """A command in a text or indented block would escape every check below."""
    hidden = [f'{page.relative_to(REPO)}: {line}' for page in PAGES for kind, body in blocks(page.read_text())
              if kind != 'sh' and kind != 'python' for line in body if COMMAND.match(line.strip())]
    assert not hidden, '\n'.join(hidden)


def _test_names(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    return [n.name for n in tree.body if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)
            and n.name.startswith('test_')]


def test_run_by_names_tests_that_exist_and_commands_that_do() -> None:
    documented = {key(words) for _, words in every_command()}
    for command, test in {**RUN_BY, 'docs/controllers.md': CONTROLLERS_MD}.items():
        file, _, name = test.partition('::')
        assert name in _test_names(REPO / file), f'{command}: {test} does not exist'
    assert set(RUN_BY) - documented == set(), 'RUN_BY names commands no page has'
    assert set(HAND_CHECKED) - documented == set(), 'HAND_CHECKED names commands no page has'


class _Parsed(Exception):
    def __init__(self, args: argparse.Namespace) -> None:
        self.args_ = args


def _parsed_by_main(main: Any, argv: list[str], monkeypatch: pytest.MonkeyPatch) -> argparse.Namespace:
    """What ``main``'s own parser makes of ``argv``: ``main`` stops at its ``parse_args``."""
    real = argparse.ArgumentParser.parse_args

    def parse_args(self: argparse.ArgumentParser, args: Any = None, namespace: Any = None) -> Any:
        raise _Parsed(real(self, args, namespace))

    with monkeypatch.context() as m:
        m.setattr(argparse.ArgumentParser, 'parse_args', parse_args)
        m.setattr(sys, 'argv', argv)
        try:
            main()
        except _Parsed as parsed:
            return parsed.args_
    raise AssertionError(f'{argv}: main() returned without parsing its arguments')


def _script(path: Path) -> Any:
    spec = importlib.util.spec_from_file_location(f'_docs_{path.stem}', path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _declared(node: str) -> set[str]:
    """The parameters a node declares."""
    from hsv_ros import configuration, parameters
    extra = {'use_sim_time', 'auth_key_file', parameters.ALLOW_RUNTIME_CHANGES.name}
    if node in (parameters.REFERENCE, parameters.CONTROLLER):
        extra.add(parameters.USE_NAVIGATION.name)
    if node in (parameters.PLANT, parameters.REFERENCE, parameters.CONTROLLER):
        return {s.name for s in configuration.specs_for(node)} | extra
    if node == parameters.NAVIGATION:  # the plant's parameters of the filter's model
        from hsv_navigation_node.node import MODEL
        return {s.name for s in configuration.specs_for(parameters.PLANT)
                if s.section == parameters.COMMON or s.owner in MODEL} | extra
    package = 'hsv_recorder_node' if node == parameters.RECORDER else 'hsv_foxglove_bridge'
    source = (REPO / package / 'node.py').read_text()
    found = re.search(r'^PARAMETERS = (\(.*?\))', source, re.M)
    assert found, f'{package}/node.py: no PARAMETERS'
    return set(ast.literal_eval(found.group(1))) | extra


def _check_value(name: str, value: Any, where: str) -> None:
    if configuration.spec_named(name) is not None:
        configuration.validate({name: value}, where)


def check_hsv(words: list[str], resolve: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    from hsv_sil.cli import build_parser, run_values
    try:
        args = build_parser().parse_args(words)
    except SystemExit as exc:
        raise AssertionError(f'hsv {shlex.join(words)}: hsv\'s parser refuses it (exit {exc.code})') from None
    if not resolve:
        return
    monkeypatch.chdir(REPO)
    if args.command == 'sil':
        run_values(args)
    elif args.command == 'campaign':
        from hsv_sil.campaign.cli import spec_from_args
        assert spec_from_args(args).runs()
    elif args.command == 'replay':
        for name, value in (s.split(':=', 1) for s in args.set):
            _check_value(name, yaml.safe_load(value), '-p')


def check_node(node: str, words: list[str], monkeypatch: pytest.MonkeyPatch) -> None:
    from hsv_ros import parameters
    from hsv_ros.ros import command_line
    argv = [node, *words]
    own = command_line.program_args(argv)[1:]
    if node == parameters.PLANT:
        from hsv_plant_node.node import main
        _parsed_by_main(lambda: main(argv), argv, monkeypatch)
    else:
        assert own == [], f'{node} takes no options of its own, got {own}'
    ros = command_line.parse(argv)
    declared = _declared(node)
    for file in ros.params_files:
        assert (REPO / file).is_file(), f'{node}: no parameter file {file}'
        configuration.load_file(REPO / file)
    for rule in ros.rules:
        # the navigation node flies the plant's values: it takes the plant's rules too
        assert rule.node in ('', node, *((parameters.PLANT,) if node == parameters.NAVIGATION else ())), \
            f'{node}: -p {rule.node}:{rule.name} names another node'
        assert rule.name in declared, f'{node} declares no parameter {rule.name}'
        _check_value(rule.name, rule.value, f'{node} -p')


def check_ros2(words: list[str], monkeypatch: pytest.MonkeyPatch) -> None:
    from hsv_ros import signals
    verb = words[0]
    if verb == 'run':
        assert words[1] == 'hsv_ros', words
        program = words[2]
        scripts = re.findall(r"'(\w+) = hsv_sil\.entry:\w+'", (REPO / 'setup.py').read_text())
        assert program in scripts, f'ros2 run hsv_ros {program}: not an executable of setup.py'
        check(program, words[3:], True, monkeypatch)
    elif verb == 'launch':
        from hsv_sil.launch_plan import plan
        assert words[1:3] == ['hsv_ros', 'sil.launch.py'] and (REPO / 'launch' / 'sil.launch.py').is_file()
        given = dict(w.split(':=', 1) for w in words[3:] if ':=' in w)
        assert all(':=' in w or w == '--show-args' for w in words[3:]), words
        plan(given)
    elif verb == 'param':
        assert words[1] in ('set', 'get'), words
        node, name = words[2].lstrip('/'), words[3]
        assert name in _declared(node), f'{node} declares no parameter {name}'
        if words[1] == 'set':
            spec = configuration.known_specs()[name]
            assert not spec.read_only, f'{name} cannot change while {node} runs'
            spec.validate(yaml.safe_load(words[4]))
    elif verb == 'topic':
        assert words[1] == 'pub', words
        rest = [w for w in words[2:] if not w.startswith('--')]
        topic, kind, message = rest
        assert topic == signals.TOPIC_SETPOINT and kind == 'sensor_msgs/msg/JointState', (topic, kind)
        data = yaml.safe_load(message)
        assert tuple(data['name']) == signals.SETPOINT and len(data['position']) == len(data['name'])
    else:
        raise AssertionError(f'ros2 {verb}: no check for it')


def check(program: str, words: list[str], resolve: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """Check one command by its program (see the module docstring)."""
    for word in words:
        if REPO_PATH.match(word) and '<' not in word and '*' not in word:
            assert (REPO / word).exists(), f'{program}: no {word}'
    if program == 'hsv':
        check_hsv(words, resolve, monkeypatch)
    elif program in NODES:
        check_node(program, words, monkeypatch)
    elif program == 'ros2':
        check_ros2(words, monkeypatch)
    elif program == 'python' and words[0] == '-c':
        tree = ast.parse(words[1])
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                module = importlib.import_module(node.module)
                for alias in node.names:
                    assert hasattr(module, alias.name), f'python -c: {node.module} has no {alias.name}'
    elif program == 'python' and words[0].startswith('examples/') and words[0].endswith('.py'):
        assert (REPO / words[0]).is_file(), f'no {words[0]}'  # a node of another make: rcl parses its ROS arguments
        from rclpy.utilities import remove_ros_args
        remove_ros_args(words)
        roles = {f'__node:={node}' for node in ('hsv_controller_node', 'hsv_reference_node')}
        assert roles & set(words), f'{shlex.join(words)}: takes no suite role (-r __node:=...)'
    elif program == 'python' and words[0].startswith('bench/'):
        script = REPO / words[0]
        assert script.is_file(), f'no {words[0]}'
        module = _script(script)
        try:
            _parsed_by_main(module.main, words, monkeypatch)
        except SystemExit as exc:
            raise AssertionError(f'{shlex.join(words)}: its parser refuses it (exit {exc.code})') from None
    elif program == 'make':
        makefile = (REPO / 'Makefile').read_text()
        for target in words:
            assert re.search(rf'^{target}:', makefile, re.M), f'make {target}: no such target'
        if words == ['demo']:
            recipe = re.search(r'^demo:.*\n\t\$\(VENV\)/bin/hsv (.*)$', makefile, re.M)
            assert recipe, 'make demo no longer runs hsv'
            check_hsv(shlex.split(recipe.group(1).replace('$(RUN_DIR)', 'runs/x')), resolve, monkeypatch)
    elif program == 'source':
        assert words == ['install/setup.bash'], words  # what colcon build writes
    elif program in ('colcon', 'pytest', 'dask'):
        assert (Path(sys.prefix) / 'bin' / program).exists(), f'{program} is not installed in the venv'
    else:
        raise AssertionError(f'{program}: no check for it')


def test_every_command_is_checked(monkeypatch: pytest.MonkeyPatch) -> None:
    unchecked, failed = [], []
    found = every_command()
    assert len(found) > 30
    for page, words in found:
        command = key(words)
        program = command.split()[0]
        resolve = page.name != 'controllers.md'  # its plugin controllers exist only in test_examples
        if program in STATIC_ONLY and command not in RUN_BY and command not in HAND_CHECKED and resolve:
            unchecked.append(f'{page.relative_to(REPO)}: {command}')
        try:
            check(program, words[1:], resolve, monkeypatch)
        except Exception as exc:
            failed.append(f'{page.relative_to(REPO)}: {command}\n    {type(exc).__name__}: {exc}')
    assert not failed, '\n'.join(failed)
    assert not unchecked, 'neither checked nor in RUN_BY or HAND_CHECKED:\n' + '\n'.join(unchecked)


def _options(parser: argparse.ArgumentParser) -> set[str]:
    return set(parser._option_string_actions)


def _bench_options(script: Path) -> set[str]:
    """The option strings of a bench script's parser, read from its source (without importing it)."""
    tree = ast.parse(script.read_text())
    out = {'-h', '--help'}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'attr', '') == 'add_argument':
            out |= {a.value for a in node.args if isinstance(a, ast.Constant) and isinstance(a.value, str)
                    and a.value.startswith('-')}
    return out


def test_inline_commands_use_options_that_exist() -> None:
    """``hsv sil --jobs 2`` in a sentence: every option a parser of today's has, every file there."""
    from hsv_sil.cli import build_parser
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    bad = []
    for page in PAGES:
        for span in code_spans(page.read_text()):
            words = span.replace('.venv/bin/', '').split()
            if len(words) > 1 and words[0] == 'hsv' and words[1] in sub:
                known, what = _options(sub[words[1]]), f'hsv {words[1]}'
            elif words and re.match(r'^bench/\w+\.py$', words[0]):
                if not (REPO / words[0]).is_file():
                    bad.append(f'{page.name}: `{span}`: no {words[0]}')
                    continue
                known, what = _bench_options(REPO / words[0]), words[0]
            else:
                for word in words:
                    if (REPO_PATH.match(word) and not re.search(r'[<*{]|\.\.\.', word) and word not in NOT_FILES
                            and not (REPO / word).exists()):
                        bad.append(f'{page.name}: `{span}`: no {word}')
                continue
            for word in words:
                if re.match(r'^--?[a-zA-Z][\w-]*$', word) and word not in known:
                    bad.append(f'{page.name}: `{span}`: {what} has no option {word}')
    assert not bad, '\n'.join(bad)


def test_the_executables_table_lists_options_that_exist() -> None:
    """docs/ros-tools.md's table of executables: each row's options are options of its program today."""
    from hsv_sil.cli import build_parser
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    table = (REPO / 'docs' / 'ros-tools.md').read_text().split('## Executables', 1)[1]
    rows = [[c.strip() for c in r.replace('\\|', '/').strip().strip('|').split('|')]
            for r in table.splitlines() if r.startswith('| `')]
    assert len(rows) >= 10
    bad = []
    for program, _, options in rows:
        words = program.strip('`').split()
        if words[0] == 'hsv':
            known = _options(sub[words[1]])
        elif words[0].startswith('bench/'):
            known = _bench_options(REPO / words[0])
        else:
            continue
        for option in re.findall(r'`(--?[a-zA-Z][\w-]*)', options):
            if option not in known:
                bad.append(f'{program}: no option {option}')
    assert not bad, '\n'.join(bad)
