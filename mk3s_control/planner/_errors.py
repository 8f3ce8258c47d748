"""Errors of the planner subpackage.

:class:`PlanningError` is defined here until it moves to
:mod:`mk3s_control.exceptions` (requested); import it from
:mod:`mk3s_control.planner`.
"""

from ..exceptions import Mk3sError

__all__ = ["PlanningError"]


class PlanningError(Mk3sError):
    """A valid path and valid constraints admit no plan of the requested kind.

    Raised, with the corner or segment named, when for example a straight
    segment is too short to change speed between its two corner speeds
    under the joint acceleration limits.
    """
