"""Reference governor: a prefilter that waits for the vehicle while an actuator is at a limit.

The paper's prefilter (Section 4) is an open-loop reference model: it moves on
whatever the vehicle does. When the vehicle cannot follow (beta at 1.5 and the
reference asks for more acceleration than the thrust gives, or beta at 0.05 and
it asks for more deceleration than the drag gives) the tracking error grows for
as long as the saturation lasts, the adaptive laws integrate that error into
their estimates (windup), and the vehicle overshoots when the saturation ends.

A closed-loop reference model (CRM: Lavretsky, "Reference dynamics modification
in adaptive controllers for improved transient performance", AIAA GNC 2011;
Gibson, Annaswamy and Lavretsky, "On adaptive control with closed-loop reference
models: transients, oscillations, and peaking", IEEE Access 2013) feeds the
tracking error back into the reference model. Here that feedback is switched on
only while the actuator of the channel sits at a limit *and* the vehicle lags
the reference in the direction the limit forbids (a governor in the sense of
Gilbert and Kolmanovsky: the reference is modified only when the constraint is
active). For the prefilter state ``x = [y_c, x_2]`` with target ``u`` and the
vehicle's value ``y`` (``V`` or ``h``):

    y_c'  = x_2 + g l (y - y_c)
    x_2'  = -2 zeta wn x_2 - wn^2 (y_c - u) + g (l^2 / 4) (y - y_c),

``g = 1`` while governed, else ``0`` (then it is the paper's prefilter exactly).
The first row pulls the reference back to the vehicle at the rate ``l``; the
second bleeds the reference's own rate ``x_2`` down to what the vehicle achieves.
For a vehicle moving at a constant rate (a saturated actuator) and ``wn -> 0`` the
gap ``y_c - y`` obeys ``s^2 + l s + l^2/4 = (s + l/2)^2``: critically damped at
``l/2`` for any ``l > 0``. The published rate is the reference's true derivative
``y_c' = x_2 + g l (y - y_c)``.
Both forms are linear with the inputs ``u`` and ``y`` held over a period, so each is
discretised exactly under the hold, as every other filter is.

A governed prefilter's parameters are 14 numbers (:func:`prefilter_parameters`):
the paper's ``Ad`` (row-major) and ``Bd``, then the governed ``Ad`` and ``Bd``
(2 x 2, columns ``u`` and ``y``, row-major); its state is ``[y_c, x_2]``.
"""
from __future__ import annotations

import numpy as np

from hsv_ros.filters import advance, second_order_model, zoh
from hsv_ros.jit import jit
from hsv_ros.parameters import REFERENCE, ParamSpec, table

#: Offsets inside a prefilter's parameters.
AD, BD, GOVERNED_AD, GOVERNED_BD = 0, 4, 6, 10
N_PARAMS = 14


def prefilter_parameters(wn: float, zeta: float, gain: float, dt: float) -> np.ndarray:
    """The paper's prefilter and its governed form (gain ``l``, 1/s), discretised at ``dt``."""
    if not gain > 0:
        raise ValueError(f'governor gain must be > 0 (got {gain})')
    a, b = second_order_model(wn, zeta)
    ad, bd = zoh(a, b, dt)
    feedback = np.array([gain, gain * gain / 4.0])
    gad, gbd = zoh(a - np.outer(feedback, [1.0, 0.0]), np.column_stack([b, feedback]), dt)
    return np.concatenate([ad.ravel(), bd, gad.ravel(), gbd.ravel()])


@jit()
def prefilter_output(x: np.ndarray, gain: float, y: float, governed: bool) -> tuple[float, float]:
    """``(y_c, y_c')`` now, for the vehicle's value ``y``."""
    y_c, x_2 = x[0], x[1]
    return y_c, x_2 + gain * (y - y_c) if governed else x_2


@jit(inline=True)
def prefilter_advance(x: np.ndarray, p: np.ndarray, u: float, y: float, governed: bool) -> None:
    """Move ``x`` to the next sample with the target ``u`` and the vehicle's ``y`` held."""
    if governed:
        g, b = p[GOVERNED_AD:GOVERNED_BD], p[GOVERNED_BD:N_PARAMS]
        x0, x1 = x[0], x[1]
        x[0] = (g[0] * x0 + g[1] * x1) + (b[0] * u + b[1] * y)
        x[1] = (g[2] * x0 + g[3] * x1) + (b[2] * u + b[3] * y)
    else:
        advance(x, p[AD:BD], p[BD:GOVERNED_AD], u)


#: The parameters of the governor: the reference governor.
PARAMETERS = table('governor', (
    ParamSpec(name='reference_governor', default=True, section=REFERENCE,
              description='While beta (delta_e) sits at a limit and the vehicle lags, the velocity (altitude) '
                          'prefilter waits for it.'),
    ParamSpec(name='governor_gain', default=1.0, section=REFERENCE,
              description='Feedback of the governed (closed-loop) reference model (1/s).',
              positive=True),
))
