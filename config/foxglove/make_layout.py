"""Write ``hsv_sil.json``, the Foxglove layout of a run: ``python config/foxglove/make_layout.py``.

Panels as the paper's Figs. 1-3 (V and h with their references and errors; gamma, theta
and Q with their commands, in degrees; delta_e and beta with their commands and limits),
the estimates, and /diagnostics. With a sensor model the states are also drawn true
(``/hsv/state_true``), with the navigation filter also estimated (``/hsv/navigation``, and its NIS in
a panel of its own); a run without them leaves those series empty. A label is the signal's name, then
what it is when that is not the plain ``/hsv/state``. A Plot path cannot pick a JointState entry by name, so
signals are addressed by their index in ``name`` (the publication order of
:mod:`hsv_ros.ros.topics` / :mod:`hsv_ros.signals`, and the controller's ``INTERNALS``);
the errors and limits come from a user script that looks signals up by name.
``tests/test_foxglove.py`` checks every path and the script against those orders and the
parameter table, and that this file's output is the committed layout. Messages are plotted
at their log time (``receiveTime``): simulation time both live (the bridge) and recorded.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from hsv_ros import signals
from hsv_ros.configuration import Config
from hsv_ros.control.registry import controller_class

SCRIPT_OUTPUT = '/studio_script/hsv_errors'
_C = Config()
_INTERNALS = controller_class(_C.controller).INTERNALS

SCRIPT = f'''// Errors and actuator limits by signal name (hsv_ros, config/foxglove/make_layout.py).
import {{ Input }} from "./types";

export const inputs = ["{signals.TOPIC_STATE}", "{signals.TOPIC_REFERENCE}"];
export const output = "{SCRIPT_OUTPUT}";

type Stamp = {{ sec: number; nsec?: number; nanosec?: number }};
type JointState = {{ header: {{ stamp: Stamp }}; name: string[]; position: number[] }};
type Errors = {{ e_V: number; e_h: number; e_gamma_deg: number; delta_e_min_deg: number; delta_e_max_deg: number;
  beta_min: number; beta_max: number }};

const states = new Map<string, JointState>();
const key = (m: JointState): string => `${{m.header.stamp.sec}}:${{m.header.stamp.nsec ?? m.header.stamp.nanosec}}`;
const at = (m: JointState, name: string): number => m.position[m.name.indexOf(name)] ?? NaN;

type Event = Input<"{signals.TOPIC_STATE}"> | Input<"{signals.TOPIC_REFERENCE}">;

export default function script(event: Event): Errors | undefined {{
  const m = event.message as unknown as JointState;
  if (event.topic === "{signals.TOPIC_STATE}") {{
    states.set(key(m), m);
    if (states.size > 1000) states.delete(states.keys().next().value as string);
    return undefined;
  }}
  const s = states.get(key(m));
  if (s === undefined) return undefined;
  return {{
    e_V: at(s, "V") - at(m, "V_c"),
    e_h: at(s, "h") - at(m, "h_c"),
    e_gamma_deg: (at(s, "gamma") - at(m, "gamma_c")) * 180 / Math.PI,
    delta_e_min_deg: {-_C.elevator_limit_deg!r}, delta_e_max_deg: {_C.elevator_limit_deg!r},
    beta_min: {_C.beta_min!r}, beta_max: {_C.beta_max!r},
  }};
}}
'''


def index(topic: str, signal: str) -> int:
    """Where ``signal`` sits in the ``name`` of ``topic``'s messages."""
    names = _INTERNALS if topic == signals.TOPIC_INTERNALS else signals.SIGNALS[topic]
    return names.index(signal)


#: What a state series of another topic than ``/hsv/state`` (the measurement, with a sensor model) is.
SEEN_AS = {signals.TOPIC_STATE_TRUE: 'true', signals.TOPIC_NAVIGATION: 'estimated'}


def series(topic: str, signal: str, degrees: bool = False) -> dict[str, Any]:
    path = f'{topic}.position[{index(topic, signal)}]' + ('.@degrees' if degrees else '')
    label = f'{signal} ({SEEN_AS[topic]})' if topic in SEEN_AS else signal
    return {'value': path, 'label': label, 'enabled': True, 'timestampMethod': 'receiveTime'}


def states(signal: str, degrees: bool = False) -> list[dict[str, Any]]:
    """``signal`` as measured (``/hsv/state``), true and estimated."""
    return [series(topic, signal, degrees)
            for topic in (signals.TOPIC_STATE, signals.TOPIC_STATE_TRUE, signals.TOPIC_NAVIGATION)]


def scripted(field: str) -> dict[str, Any]:
    return {'value': f'{SCRIPT_OUTPUT}.{field}', 'label': field, 'enabled': True, 'timestampMethod': 'receiveTime'}


def plot(title: str, paths: list[dict[str, Any]]) -> dict[str, Any]:
    return {'title': title, 'paths': paths, 'showXAxisLabels': True, 'showYAxisLabels': True, 'showLegend': True,
            'legendDisplay': 'floating', 'showPlotValuesInLegend': True, 'isSynced': True, 'xAxisVal': 'timestamp',
            'sidebarDimension': 240}


def stack(ids: list[str], direction: str = 'column') -> Any:
    """A mosaic split tree of ``ids``, equal shares."""
    if len(ids) == 1:
        return ids[0]
    return {'first': ids[0], 'second': stack(ids[1:], direction), 'direction': direction,
            'splitPercentage': round(100 / len(ids), 1)}


def layout() -> dict[str, Any]:
    S, R, C, INT = signals.TOPIC_STATE, signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND, signals.TOPIC_INTERNALS
    NAV = signals.TOPIC_NAVIGATION
    panels = {
        'Plot!fig1_V': plot('Fig. 1: V and V_c (m/s)', [*states('V'), series(R, 'V_c')]),
        'Plot!fig1_h': plot('Fig. 1: h and h_c (m)', [*states('h'), series(R, 'h_c')]),
        'Plot!fig1_errors': plot('Fig. 1: errors V - V_c (m/s), h - h_c (m)', [scripted('e_V'), scripted('e_h')]),
        'Plot!fig2_gamma': plot('Fig. 2: gamma and gamma_c (deg)',
                                [*states('gamma', True), series(R, 'gamma_c', True), scripted('e_gamma_deg')]),
        'Plot!fig2_theta': plot('Fig. 2: theta and theta_c (deg)', [*states('theta', True),
                                                                    series(INT, 'theta_c', True)]),
        'Plot!fig2_Q': plot('Fig. 2: Q and Q_c (deg/s)', [*states('Q', True), series(INT, 'Q_c', True)]),
        'Plot!fig3_delta_e': plot('Fig. 3: delta_e, its command and limits (deg)', [
            series(S, 'delta_e', True), series(C, 'delta_e_cmd', True),
            scripted('delta_e_min_deg'), scripted('delta_e_max_deg')]),
        'Plot!fig3_beta': plot('Fig. 3: beta, its command and limits', [
            series(S, 'beta'), series(C, 'beta_cmd'), scripted('beta_min'), scripted('beta_max')]),
        'Plot!estimates_V': plot('estimates P_V + delta', [series(INT, f'P_V_{i}') for i in range(5)]),
        'Plot!estimates_gamma_Q': plot('estimates P_gamma, P_Q + delta', [
            series(INT, 'P_gamma_0'), *(series(INT, f'P_Q_{i}') for i in range(7))]),
        'Plot!navigation_nis': plot('navigation: NIS (5 degrees of freedom)', [series(NAV, 'nis')]),
        'DiagnosticSummary!diagnostics': {'minLevel': 0, 'pinnedIds': [], 'hardwareIdFilter': '',
                                          'topicToRender': '/diagnostics', 'sortByLevel': True},
    }
    columns = [stack(['Plot!fig1_V', 'Plot!fig1_h', 'Plot!fig1_errors']),
               stack(['Plot!fig2_gamma', 'Plot!fig2_theta', 'Plot!fig2_Q']),
               stack(['Plot!fig3_delta_e', 'Plot!fig3_beta']),
               stack(['Plot!estimates_V', 'Plot!estimates_gamma_Q', 'Plot!navigation_nis',
                      'DiagnosticSummary!diagnostics'])]
    return {'configById': panels, 'globalVariables': {},
            'userNodes': {'hsv_errors': {'name': 'hsv errors and limits', 'sourceCode': SCRIPT}},
            'playbackConfig': {'speed': 1}, 'layout': stack(columns, 'row')}


def text() -> str:
    return json.dumps(layout(), indent=2) + '\n'


if __name__ == '__main__':
    (Path(__file__).parent / 'hsv_sil.json').write_text(text())
