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
"""
from __future__ import annotations

import numpy as np

from hsv_ros.filters import second_order, second_order_model, zoh


class GovernedPrefilter:
    """The paper's prefilter :func:`~hsv_ros.filters.second_order` plus the gated CRM term.

    :param wn: natural frequency, rad/s.
    :param zeta: damping ratio.
    :param gain: CRM feedback ``l`` (1/s) while governed.
    :param dt: control period, s.
    """

    def __init__(self, wn: float, zeta: float, gain: float, dt: float) -> None:
        if not gain > 0:
            raise ValueError(f'governor gain must be > 0 (got {gain})')
        self.gain = gain
        self.filter = second_order(wn, zeta, dt)
        a, b = second_order_model(wn, zeta)
        feedback = np.array([gain, gain * gain / 4.0])
        self.governed = zoh(a - np.outer(feedback, [1.0, 0.0]), np.column_stack([b, feedback]), dt)

    def reset(self, value: float, rate: float = 0.0) -> None:
        """At ``value`` moving at ``rate``."""
        self.filter.x = np.array([value, rate])

    def output(self, y: float, governed: bool) -> tuple[float, float]:
        """``(y_c, y_c')`` now, for the vehicle's value ``y``."""
        y_c, x_2 = (float(v) for v in self.filter.x)
        return y_c, x_2 + self.gain * (y - y_c) if governed else x_2

    def advance(self, u: float, y: float, governed: bool) -> None:
        """Move to the next sample with the target ``u`` and the vehicle's ``y`` held."""
        if governed:
            ad, bd = self.governed
            self.filter.x = ad @ self.filter.x + bd @ np.array([u, y])
        else:
            self.filter.advance(u)
