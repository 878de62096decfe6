"""I&I adaptive controller of the paper's Section 3."""
from hsv_ros.control.controller import ActuatorCommand, ControllerParams, IIController

__all__ = ['ActuatorCommand', 'ControllerParams', 'IIController']
