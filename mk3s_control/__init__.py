"""mk3s_control: trajectory planning and delay compensation for the Performer MK-3s.

Implements the method of Munasinghe and Nakamura (Performer MK-3s
chapter): the arm's kinematics (eq. 1, 2), the saturating joint servo
(eq. 3, 4) and the Goto feedforward delay compensator (eq. 16), as
python-control systems.  All quantities are SI: m, rad, s.

The pipeline ``path -> plan -> compensate -> simulate -> metrics ->
report`` is laid out in layers, each a subpackage that may import only the
layers below it (held by ``tests/test_layers.py``, type-only imports
included):

Layers, bottom to top: base, io, models, planner, optimal, config,
closedloop, realarm, outputs, reporting, sweep, cli.

- *base*: the loose modules of this package: :mod:`~mk3s_control.exceptions`,
  :mod:`~mk3s_control.choices`, :mod:`~mk3s_control.validation`,
  :mod:`~mk3s_control.params`, :mod:`~mk3s_control.trajectory`,
  :mod:`~mk3s_control.runs`, :mod:`~mk3s_control.display`,
  :mod:`~mk3s_control.fileio`, :mod:`~mk3s_control.version`,
  :mod:`~mk3s_control.slack` (when a computed value keeps its bound);
- :mod:`mk3s_control.io`: files read from outside (run logs);
- :mod:`mk3s_control.models`: kinematics, servos, compensators, symbolic work;
- :mod:`mk3s_control.planner`: the trajectory planners of section 3;
- :mod:`mk3s_control.optimal`: the time-optimal reference (toppra);
- :mod:`mk3s_control.config`: the TOML configuration;
- :mod:`mk3s_control.closedloop`: simulation, metrics, promises, the experiment;
- :mod:`mk3s_control.realarm`: identification and learning on a real arm;
- :mod:`mk3s_control.outputs`: sidecars, metrics documents, exports;
- :mod:`mk3s_control.reporting`: figures and the PDF (matplotlib);
- :mod:`mk3s_control.sweep`: parameter sweeps;
- :mod:`mk3s_control.cli`: the command line.

This namespace sits above them all and re-exports the public names below.
Importing it does no symbolic work; :mod:`mk3s_control.models.symbolic`
derives on first use and caches.
"""

from mk3s_control.closedloop.experiment import plan_experiment, run_experiment
from mk3s_control.config import Config, ConfigError, default_config, load_config
from mk3s_control.exceptions import (
    Mk3sError,
    ParameterError,
    PlanningError,
    SingularityError,
    SingularityWarning,
    UnreachableError,
)
from mk3s_control.models.compensator import (
    GotoCoefficients,
    compensate,
    goto_coefficients,
    goto_compensator,
    residual_lag,
    tracking_tf,
)
from mk3s_control.models.kinematics import (
    end_effector_velocity,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    singularity_measure,
)
from mk3s_control.models.servo import (
    arm_servo_nlsys,
    arm_servo_ss,
    sample_nlsys,
    servo_acceleration,
    servo_nlsys,
    servo_tf,
)
from mk3s_control.params import DEFAULT_LINK_LENGTHS, CompensatorPoles, RobotParams
from mk3s_control.planner import (
    ConstraintReport,
    ObjectivePath,
    PlannerParams,
    check_constraints,
    plan_conventional,
    plan_proposed,
    plan_trajectory,
)
from mk3s_control.trajectory import Trajectory
from mk3s_control.version import __version__ as __version__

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
    "commission",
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


def __getattr__(name: str) -> object:
    """Import the lazy exports on first use (``commission``: the real-arm layer).

    Parameters
    ----------
    name : str
        The attribute asked for.

    Returns
    -------
    object
        :func:`mk3s_control.realarm.commission.commission` for ``"commission"``.

    Raises
    ------
    AttributeError
        For any other name.
    """
    if name == "commission":
        from mk3s_control.realarm.commission import commission

        return commission
    raise AttributeError(f"module 'mk3s_control' has no attribute {name!r}")


def __dir__() -> list[str]:
    """List the package's names, the lazy exports included.

    Returns
    -------
    list of str
        The module's globals and ``commission``.
    """
    return sorted(set(globals()) | {"commission"})
