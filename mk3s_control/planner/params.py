"""Parameters of the trajectory planners (section 2.3 constraints and section 4.1 values).

All values are SI: speeds in m/s, lengths in m, times in s.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from mk3s_control import validation as v
from mk3s_control.choices import CORNER_CRITERIA, LINE_METHODS
from mk3s_control.exceptions import ParameterError
from mk3s_control.params import derived, replaced

__all__ = ["AUTO_VIA_POINTS", "PlannerParams"]


#: ``line_method = "auto"`` plans a path of at most this many points by section 3.3's via
#: points (the chapter's method), a longer one by the whole-path pass: the via points cost
#: about 10 ms of CPU per line and plan, the whole-path pass about 0.1 ms (bench_toolpaths).
AUTO_VIA_POINTS = 100
#: The fields that take one of a set of names.
_CHOICES = {"corner_criterion": CORNER_CRITERIA, "line_method": LINE_METHODS}


@dataclass(frozen=True)
class PlannerParams:
    """Constraints and settings of the proposed and conventional planners.

    Parameters
    ----------
    rated_speed : float, default 0.15
        ``v_r`` of constraint (6) [m/s]: the end-effector speed limit on
        straight lines and the speed of the middle pieces (eq. 15).
    corner_speed : float or "auto", default 0.02
        ``v_t^max`` of constraint (6) [m/s]: the tangential speed on the
        rounded corners (eq. 9); must not exceed ``rated_speed``.
    tolerance : float, default 0.001
        ``rho`` of constraint (7) [m]: the allowed distance from the
        objective path.
    sample_time : float, default 0.001
        ``t_s`` of eq. (9) [s].  **Assumption**: the chapter does not give
        it.
    conventional_speed : float, default 0.05
        Uniform end-effector speed of the conventional planner [m/s]
        (section 4.1).
    via_spacing : float, default 0.001
        Distance between the via points of the forward and reverse pieces
        (section 3.3.1) [m].  **Assumption**: not in the chapter.  The
        planner halves it on a segment whose joint-space pieces would
        deviate from the straight line by more than 1 % of ``tolerance``,
        while halving helps; where it does not, the middle piece replaces
        them before they would (the time-optimal fallback of
        :mod:`~mk3s_control.planner.lines`, departure 5).
    corner_criterion : {"path", "vertex"}, default "path"
        ``"path"``: the rounded corners keep the path within ``tolerance``
        (the chapter's tube, constraint 7), and miss their vertices by up
        to ``tolerance / sin(beta/2)``.  ``"vertex"``: every arc also
        passes within ``tolerance`` of its vertex (a smaller, slower arc
        at an acute corner).  In both, a corner that rounding would miss
        by more than :data:`~mk3s_control.planner.corners.STOP_MISS`
        tolerances (a reversal, a spike) is a stop point
        (:mod:`~mk3s_control.planner.corners`).
    line_method : {"auto", "via", "topp"}, default "auto"
        ``"via"``: section 3.3, each line planned apart by via-point runs
        at the joint limits (eq. 10-14) and a middle piece (eq. 15), the
        arcs' speeds first (:mod:`~mk3s_control.planner.lines`).
        ``"topp"``: the speed along the whole path in one time-optimal
        pass, every line one middle piece
        (:mod:`~mk3s_control.planner.wholepath`); its cost is linear in
        the number of points.  ``"auto"``: ``"via"`` for a path of at most
        :data:`AUTO_VIA_POINTS` points, ``"topp"`` above.

    Raises
    ------
    ParameterError
        If a value is not a finite positive number, ``corner_speed``
        exceeds ``rated_speed`` or ``corner_criterion`` is unknown; the
        message names the field.

    Notes
    -----
    Defaults are the chapter's experiment (section 4.1), with the units
    corrected to m/s (the chapter prints m/s^2 for both speeds).

    Examples
    --------
    >>> PlannerParams().rated_speed
    0.15
    >>> PlannerParams(tolerance=5e-4).tolerance
    0.0005
    """

    rated_speed: float = 0.15
    corner_speed: float = 0.02
    tolerance: float = 0.001
    sample_time: float = 0.001
    conventional_speed: float = 0.05
    via_spacing: float = 0.001
    corner_criterion: str = "path"
    line_method: str = "auto"

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _CHOICES:
                if value not in _CHOICES[f.name]:
                    raise ParameterError(
                        f"{f.name} must be one of {_CHOICES[f.name]}, got {value!r}"
                    )
                continue
            if f.name == "corner_speed" and isinstance(value, str):
                if value != "auto":
                    raise ParameterError(
                        f'corner_speed must be a positive number or "auto", got {value!r}'
                    )
                continue
            object.__setattr__(self, f.name, v.positive_scalar(f.name, value))
        if self.corner_speed != "auto" and self.corner_speed > self.rated_speed:
            raise ParameterError(
                f"corner_speed must not exceed rated_speed = {self.rated_speed!r} m/s, "
                f"got {self.corner_speed!r}"
            )

    @property
    def corner_speed_limit(self) -> float:
        """The bound ``v_t^max`` of constraint (6) on the arcs [m/s].

        ``corner_speed`` itself, or ``rated_speed`` when it is ``"auto"``:
        each arc then runs at the largest speed for which its joint
        accelerations stay within (5) (see
        :func:`~mk3s_control.planner.proposed.build_proposed_plan`), never
        above the rated speed.
        """
        return self.rated_speed if self.corner_speed == "auto" else self.corner_speed

    def line_method_for(self, points: int) -> str:
        """Return the line method for a path of ``points`` points: ``"via"`` or ``"topp"``.

        Parameters
        ----------
        points : int
            Points of the objective path.

        Returns
        -------
        str
            ``line_method`` itself, or for ``"auto"`` ``"via"`` up to
            :data:`AUTO_VIA_POINTS` points and ``"topp"`` above.
        """
        if self.line_method != "auto":
            return self.line_method
        return "via" if points <= AUTO_VIA_POINTS else "topp"

    def replace(self, **changes: Any) -> PlannerParams:
        """Return a copy with some fields changed (validated again).

        Parameters
        ----------
        **changes
            New values by field name.

        Returns
        -------
        PlannerParams
        """
        return replaced(self, **changes)

    def derive(self, **changes: Any) -> PlannerParams:
        """Return a copy with fields set to values derived from validated ones (not checked).

        Parameters
        ----------
        **changes
            New values by field name, computed by the toolbox (a re-plan's
            lower speed or tolerance); see :func:`~mk3s_control.params.derived`.

        Returns
        -------
        PlannerParams
        """
        return derived(self, **changes)
