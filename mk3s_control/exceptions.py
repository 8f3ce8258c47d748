"""Typed errors and warnings of mk3s_control.

Every error the toolbox raises on bad input is a :class:`ValueError`
subclass defined here, so callers can catch ``ValueError`` or the specific
class.  Messages name the offending parameter and its value in one line.
"""

__all__ = [
    "Mk3sError",
    "ParameterError",
    "UnreachableError",
    "SingularityError",
    "SingularityWarning",
    "PlanningError",
    "MissingDependencyError",
    "LimitError",
    "LimitWarning",
]


class Mk3sError(ValueError):
    """Base class of all errors raised by mk3s_control on bad input."""


class ParameterError(Mk3sError):
    """A parameter has the wrong type, shape or value."""


class UnreachableError(Mk3sError):
    """A Cartesian point lies outside the arm's reachable workspace."""


class SingularityError(Mk3sError):
    """A configuration is (numerically) singular where a regular one is needed."""


class SingularityWarning(UserWarning):
    """A configuration is close to a kinematic singularity (small ``|det J|``)."""


class PlanningError(Mk3sError):
    """A valid path and valid constraints admit no plan of the requested kind.

    Raised, with the corner or segment named, when for example a straight
    segment is too short to change speed between its two corner speeds
    under the joint acceleration limits.
    """


class MissingDependencyError(Mk3sError, ImportError):
    """An optional dependency (an extra of the package) is needed but not installed."""


class LimitError(ParameterError):
    """A run's estimated work (samples, via points, path points, settings) exceeds a limit.

    The message names the key that makes the run so large and how to raise
    the limit (see :mod:`mk3s_control.closedloop.limits`).
    """


class LimitWarning(UserWarning):
    """A setting was clamped to a limit (``planner.rated_speed`` to the robot's rated speed)."""
