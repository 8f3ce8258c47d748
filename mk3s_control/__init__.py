"""mk3s_control: trajectory planning and delay compensation for the Performer MK-3s.

Implements the method of Munasinghe and Nakamura (Performer MK-3s
chapter): the arm's kinematics (eq. 1, 2), the saturating joint servo
(eq. 3, 4) and the Goto feedforward delay compensator (eq. 16), as
python-control systems.  All quantities are SI: m, rad, s.

Importing the package does no symbolic work; :mod:`mk3s_control.symbolic`
derives on first use and caches.
"""

from .compensator import (
    GotoCoefficients,
    compensate,
    goto_coefficients,
    goto_compensator,
    residual_lag,
    tracking_tf,
)
from .config import Config, ConfigError, default_config, load_config
from .exceptions import (
    Mk3sError,
    ParameterError,
    PlanningError,
    SingularityError,
    SingularityWarning,
    UnreachableError,
)
from .experiment import plan_experiment, run_experiment
from .kinematics import (
    end_effector_velocity,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    singularity_measure,
)
from .params import DEFAULT_LINK_LENGTHS, CompensatorPoles, RobotParams
from .planner import (
    ConstraintReport,
    ObjectivePath,
    PlannerParams,
    check_constraints,
    plan_conventional,
    plan_proposed,
    plan_trajectory,
)
from .servo import (
    arm_servo_nlsys,
    arm_servo_ss,
    sample_nlsys,
    servo_acceleration,
    servo_nlsys,
    servo_tf,
)
from .trajectory import Trajectory

__version__ = "0.1.0"

__all__ = [
    "CompensatorPoles",
    "Config",
    "ConfigError",
    "ConstraintReport",
    "ObjectivePath",
    "PlannerParams",
    "PlanningError",
    "Trajectory",
    "check_constraints",
    "plan_conventional",
    "plan_experiment",
    "plan_proposed",
    "plan_trajectory",
    "run_experiment",
    "DEFAULT_LINK_LENGTHS",
    "GotoCoefficients",
    "Mk3sError",
    "ParameterError",
    "RobotParams",
    "SingularityError",
    "SingularityWarning",
    "UnreachableError",
    "arm_servo_nlsys",
    "arm_servo_ss",
    "compensate",
    "default_config",
    "load_config",
    "end_effector_velocity",
    "forward_kinematics",
    "goto_coefficients",
    "goto_compensator",
    "inverse_kinematics",
    "jacobian",
    "residual_lag",
    "sample_nlsys",
    "servo_acceleration",
    "servo_nlsys",
    "servo_tf",
    "singularity_measure",
    "tracking_tf",
]
