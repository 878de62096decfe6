"""What ``ros2 launch hsv_ros sil.launch.py ARG:=VALUE ...`` starts: the launch arguments resolved, without launch.

launch and launch_ros have no wheels, so the project's tests cannot import them; the
launch file (``launch/sil.launch.py``) declares :data:`ARGUMENTS` and hands their values
to :func:`plan` through an ``OpaqueFunction``, and starts what the plan says. This
module is plain Python and tested on its own (``tests/test_launch_plan.py``).

The rule: **a launch argument wins only when it is given.** An argument left out has
the value ``''`` (its declared default), and then the node takes the parameter file's
value (``params_file``, by default the package's ``config/hsv_params.yaml``), or the
table's default when the file has none. A given argument that names a parameter of
the table becomes a node-qualified ``-p node:name:=value`` rule for every node that
declares the parameter, which the hsv nodes apply over the file's sections
(:mod:`hsv_ros.ros.command_line`). So ``params_file:=free.yaml`` alone flies
``free.yaml``; ``params_file:=free.yaml duration:=5.0`` flies it for 5 s.

The parameter file's ``navigation`` (the plant's; launch arguments do not set it) decides whether
``hsv_navigation_node`` starts: when it is not ``none`` it does, with the plant's parameter rules (it flies
the plant's values of the filter's parameters), and reference and controller get ``use_navigation:=true``.

Switches (``record``, ``live``) start nodes: ``record:=true`` the recorder (and the plant
waits for it by name), ``live:=true`` the nodes of :data:`LIVE_NODES` (none in this
version; a live-view node is added there and started under the same rule).
``uncertainty_case:=CASE`` is also handed to the controller as ``oracle_case`` (only
controller ``oracle`` reads it: the truth it flies with); left out, the file's
``oracle_case`` decides (``''``: an oracle node refuses to start, it cannot see the plant's case).
``domain_id:=N`` puts every node on ROS domain ``N`` (not leased as ``hsv sil`` leases
one: the user picks it); left out, the nodes inherit ``ROS_DOMAIN_ID``.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import yaml

from hsv_ros import configuration, parameters
from hsv_ros.configuration import known_specs
from hsv_ros.parameters import CONTROLLER, NAVIGATION, NODES, PLANT, RECORDER, REFERENCE, USE_NAVIGATION, ConfigError

NOT_GIVEN = ''  #: the declared default of every argument that may be left out
#: Parameters of the table a launch argument may set (only when given).
PARAMETERS = ('uncertainty_case', 'duration', 'controller', 'lockstep', 'real_time_factor', 'control_rate_hz')
#: Nodes started with ``live:=true``, in this order: ``{node: {its parameter: launch argument}}``, each
#: argument passed as ``-p node:parameter:=<value>`` (a live-view node adds itself here, and its arguments,
#: e.g. a port with its default, to :data:`ARGUMENTS`).
LIVE_NODES: dict[str, dict[str, str]] = {'hsv_foxglove_bridge': {'port': 'live_port'}}
DOMAIN_ID_MAX = 232  #: the largest ROS domain id rcl accepts
DEFAULT_OUTPUT = 'hsv_sil.mcap'


@dataclass(frozen=True)
class Argument:
    """One launch argument as ``DeclareLaunchArgument`` takes it."""

    name: str
    description: str
    default: str = NOT_GIVEN
    choices: tuple[str, ...] = ()


def _parameter_argument(name: str) -> Argument:
    spec = known_specs()[name]
    return Argument(name, f'{spec.description} Default: the parameter file\'s value '
                    f'(else {parameters.value_text(spec.default)}).')


#: Every argument of the launch file, by name.
ARGUMENTS: dict[str, Argument] = {a.name: a for a in (
    Argument('params_file', 'ROS 2 parameter file of the suite. Default: the package\'s config/hsv_params.yaml.'),
    *(_parameter_argument(name) for name in PARAMETERS),
    Argument('record', 'Record the topics to MCAP with hsv_recorder_node (the plant waits for it).', 'false',
             ('true', 'false')),
    Argument('output', 'MCAP file when record:=true.', DEFAULT_OUTPUT),
    Argument('live', 'Start the live-view nodes' + (f' ({", ".join(LIVE_NODES)})' if LIVE_NODES else
                                                    ' (none in this version)') + '.', 'false', ('true', 'false')),
    Argument('live_port', 'TCP port of the live view (hsv_foxglove_bridge, ws://127.0.0.1:<port>).', '8765'),
    Argument('domain_id', f'ROS domain of every node (0-{DOMAIN_ID_MAX}). Default: ROS_DOMAIN_ID as exported.'),
)}


@dataclass(frozen=True)
class NodeLaunch:
    """One node process: ``<name> <arguments> --ros-args <ros_arguments>`` (``name`` is the executable too)."""

    name: str
    arguments: tuple[str, ...] = ()
    ros_arguments: tuple[str, ...] = ()

    def argv(self) -> list[str]:
        """The node's command line as launch_ros builds it (its ``-r __node:=`` rule aside)."""
        return [self.name, *self.arguments, '--ros-args', *self.ros_arguments]


@dataclass(frozen=True)
class LaunchPlan:
    """What to start: the nodes, the environment they share, and the node whose exit ends the launch."""

    nodes: tuple[NodeLaunch, ...]
    env: dict[str, str]
    ends_launch: str = PLANT

    def node(self, name: str) -> NodeLaunch:
        """The launch of node ``name``; ``KeyError`` when it is not started."""
        for node in self.nodes:
            if node.name == name:
                return node
        raise KeyError(name)


def _value(name: str, text: str) -> str:
    """A given parameter argument read as rcl reads ``-p`` (YAML), checked by the table, as ``-p`` text.

    :raises ConfigError: ``launch argument NAME:=TEXT: <why>``.
    """
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    try:
        return parameters.value_text(known_specs()[name].validate(value))
    except ValueError as exc:
        raise ConfigError(f'launch argument {name}:={text}: {exc}') from None


def _switch(name: str, text: str) -> bool:
    if text not in ('true', 'false'):
        raise ConfigError(f'launch argument {name}:={text}: must be true or false')
    return text == 'true'


def _domain(text: str) -> dict[str, str]:
    if text == NOT_GIVEN:
        return {}
    if not text.isdigit() or int(text) > DOMAIN_ID_MAX:
        raise ConfigError(f'launch argument domain_id:={text}: must be an integer from 0 to {DOMAIN_ID_MAX}')
    return {'ROS_DOMAIN_ID': str(int(text))}


def plan(given: Mapping[str, str]) -> LaunchPlan:
    """The nodes to start for the launch arguments ``given`` (``{name: text}``; ``''`` or absent: not given).

    :raises ConfigError: an unknown argument, or a bad value (one line naming the argument).
    """
    unknown = sorted(set(given) - set(ARGUMENTS))
    if unknown:
        raise ConfigError(f'unknown launch argument {unknown[0]!r} (known: {", ".join(ARGUMENTS)})')
    args = {name: given.get(name, NOT_GIVEN) for name in ARGUMENTS}
    for name, argument in ARGUMENTS.items():
        if args[name] == NOT_GIVEN:
            args[name] = argument.default
    params_file = args['params_file'] or str(configuration.default_params_file())
    rules: dict[str, list[str]] = {node: [] for node in (*NODES, RECORDER)}
    for name in PARAMETERS:
        if args[name] != NOT_GIVEN:
            section = known_specs()[name].section
            for node in NODES if section == parameters.COMMON else (section,):
                rules[node] += ['-p', f'{node}:{name}:={_value(name, args[name])}']
    if args['uncertainty_case'] != NOT_GIVEN:  # the run's case, which only controller oracle reads (oracle_case)
        rules[CONTROLLER] += ['-p', f'{CONTROLLER}:oracle_case:={_value("uncertainty_case", args["uncertainty_case"])}']
    record = _switch('record', args['record'])
    live = _switch('live', args['live'])
    port = str(args['live_port'])
    if not (port.isdigit() and int(port) <= 65535):
        raise ConfigError(f'launch argument live_port:={port}: must be a TCP port from 0 to 65535 (0: any free one)')
    if not args['output']:
        raise ConfigError('launch argument output:= must name a file')
    env = _domain(args['domain_id'])

    def suite_node(name: str, *arguments: str) -> NodeLaunch:
        return NodeLaunch(name, arguments, ('--params-file', params_file, *rules[name]))

    navigated = configuration.flies_the_filter(configuration.load_sections(params_file).get(PLANT, {}))
    if navigated:  # reference and controller read the navigation node's estimate; it flies the plant's values
        for node in (REFERENCE, CONTROLLER):
            rules[node] += ['-p', f'{node}:{USE_NAVIGATION.name}:=true']
        rules[NAVIGATION] = list(rules[PLANT])
    # By name: another subscriber cannot stand in for the recorder (without one: a peer anyway). The state's
    # subscribers among the peers: reference and controller, or the navigation node alone.
    plant = suite_node(PLANT, '--state-subscribers', str((1 if navigated else 2) + record),
                       '--wait-for', RECORDER if record else REFERENCE)
    # Reference and controller take their time from the stamps of their inputs: no /clock needed.
    nodes = [plant, *((suite_node(NAVIGATION),) if navigated else ()), suite_node(REFERENCE), suite_node(CONTROLLER)]
    if record:
        nodes.append(NodeLaunch(RECORDER, (), ('-p', f'{RECORDER}:output:={args["output"]}',
                                                '-p', f'{RECORDER}:use_sim_time:=true')))
    if live:
        if not LIVE_NODES:
            raise ConfigError('launch argument live:=true: this version has no live-view node')
        nodes += [NodeLaunch(name, (), tuple(x for parameter, argument in given_to.items()
                                             for x in ('-p', f'{name}:{parameter}:={args[argument]}')))
                  for name, given_to in LIVE_NODES.items()]
    return LaunchPlan(tuple(nodes), env)
