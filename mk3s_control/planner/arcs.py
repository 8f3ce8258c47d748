"""Speed along the rounded corners (section 3.2): time-optimal within ``v_t`` and (5).

The chapter runs each arc at one speed ``v_t`` (eq. 9), lowered
"heuristically" where the centripetal joint accelerations would exceed (5).
Here the speed along each arc follows its joint path instead
(:func:`~mk3s_control.planner.topp.plan_profile`): as fast as (5) and
``v <= v_t`` allow at every point, so the arc slows only where its joint
curvature needs it.  The arcs are planned before the lines, because their
end speeds are the lines' ``v1`` and ``v2``: an arc's exit speed is capped
by what the next line's joint path admits at its start, its entry speed by
what the previous line admits at its end (:func:`line_end_caps`).  Eq. (9)'s
rounding of ``N`` does not arise: the arc's duration is its profile's.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from mk3s_control.planner.geometry import ArcPiece, StraightPiece
from mk3s_control.planner.limits import AccelLimits
from mk3s_control.planner.topp import (
    SpeedProfile,
    grid,
    interval_constraints,
    interval_limits,
    plan_profile,
)

if TYPE_CHECKING:
    from mk3s_control.planner.problem import PlanningProblem

__all__ = ["ARC_GRID", "arc_profile", "line_end_caps"]

#: Grid spacing of an arc's speed profile [m].
ARC_GRID = 1e-4
#: Length of the stretch at a line's end whose feasibility caps the arc speed next to it [m].
_END_STRETCH = 2.5e-4


def _joint_path(arm, elbow, geometry, theta1_ref):
    def path(s):
        return arm.joint_motion(*geometry.points(np.asarray(s, dtype=float)), elbow, theta1_ref)

    return path


def arc_profile(
    problem: PlanningProblem,
    piece: ArcPiece,
    theta1_ref: float,
    speed_cap: float,
    entry_cap2: float,
    exit_cap2: float,
) -> SpeedProfile:
    """Fastest speed profile along one arc under (5) and ``v <= speed_cap``.

    Parameters
    ----------
    problem : PlanningProblem
        Arm, elbow and the limits (:attr:`PlanningProblem.limits`).
    piece : ArcPiece
        The arc from ``D`` to ``E``.
    theta1_ref : float
        ``theta1`` on the arc is unwrapped to within pi of this [rad].
    speed_cap : float
        ``v_t`` [m/s] (constraint 6 on the arc).
    entry_cap2, exit_cap2 : float
        Largest ``sdot^2`` at ``D`` and ``E`` [m^2/s^2]: what the previous
        and the next line admit there.

    Returns
    -------
    SpeedProfile
        Along the arc's length; starts at the largest speed from which
        ``E`` can be reached within ``exit_cap2``, at most ``entry_cap2``.

    Notes
    -----
    Section 3.2 with departure: variable speed instead of eq. (9)'s
    constant ``v_t`` (see the module docstring).
    """
    s = grid(piece.length, ARC_GRID)
    path = _joint_path(problem.arm, problem.elbow, piece, theta1_ref)
    cap = np.full(s.size, speed_cap**2)
    limits = cast(AccelLimits, problem.limits)  # never None after PlanningProblem's __post_init__
    profile, _ = plan_profile(path, s, limits, cap, entry_cap2, exit_cap2)
    return profile


def line_end_caps(
    problem: PlanningProblem, line: StraightPiece, theta1_ref: float
) -> tuple[float, float]:
    """Largest ``sdot^2`` a line's joint path admits at its start and at its end [m^2/s^2].

    Parameters
    ----------
    problem : PlanningProblem
        Arm, elbow and the limits.
    line : StraightPiece
        The line.
    theta1_ref : float
        ``theta1`` on the line is unwrapped to within pi of this [rad].

    Returns
    -------
    tuple of float
        ``(start, end)``: the feasibility cap of the first and of the last
        0.25 mm of the line, the largest ``sdot^2`` at which some path
        acceleration keeps every joint within its limit at both ends of that
        stretch (speed-dependent limits evaluated at that speed, once
        refined, and the joint speed cap).

    Notes
    -----
    On a line ``q'' = J^-1 (-Jdot q')`` is not zero, so even at constant
    speed its joints accelerate by ``q'' sdot^2``; an arc must not hand the
    line a speed that this alone would take past (5).
    """
    length = line.length
    h = min(_END_STRETCH, 0.5 * length)
    s = np.array([0.0, h, length - h, length])
    _, qp4, qpp4 = _joint_path(problem.arm, problem.elbow, line, theta1_ref)(s)
    limits = cast(AccelLimits, problem.limits)  # never None after PlanningProblem's __post_init__
    ds = np.array([h])
    caps = []
    for sl in (slice(0, 2), slice(2, 4)):
        qp, qpp = qp4[sl], qpp4[sl]
        lim = interval_limits(limits.without_speed, qp, None)
        xcap = float(interval_constraints(qp, qpp, ds, lim)[2][0])
        if not limits.constant:
            x_hat = np.full(2, min(xcap, 1e6))
            lim = interval_limits(limits, qp, x_hat)
            xcap = float(interval_constraints(qp, qpp, ds, lim)[2][0])
            with np.errstate(divide="ignore"):
                joint = float(np.min((limits.max_joint_speed / np.abs(qp)) ** 2))
            xcap = min(xcap, joint)
        caps.append(xcap)
    return caps[0], caps[1]
