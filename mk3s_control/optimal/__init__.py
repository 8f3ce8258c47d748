"""Time-optimal motion along the proposed planner's path, by TOPP-RA (toppra).

The proposed planner (section 3) claims minimum-time motion under the
constraints of section 2.3.  This module measures that claim: it takes the
geometric path the planner follows -- the straight pieces and the rounded
corners exactly as :func:`~mk3s_control.planner.build_proposed_plan` places
them -- and computes the time-optimal motion along it under the same limits
with toppra (Pham & Pham 2018, "A new approach to time-optimal path
parameterization based on reachability analysis"):

* constraint (5), ``|thetadd_j| <= thetadd_j^max``;
* constraint (6), ``v <= v_r`` on the straight pieces and ``v <= v_t`` on
  each arc (``ProposedPlan.arc_speed_limit``), the speed free to vary along
  it within (5), as the planner's own arcs do.

The path is parameterised by its Cartesian arc length ``s`` [m], so
``|dx/ds| = 1`` and the end-effector speed is exactly the path velocity
``sdot``: constraint (6) is a bound on ``sdot`` that varies with ``s``,
imposed as a bound on toppra's state ``sdot^2``.  The joint path ``q(s)``
and its derivatives ``q'(s)``, ``q''(s)`` are exact (inverse kinematics and
eq. 2 with ``s`` in the role of time), not a spline fit.  ``q''`` jumps where
an arc meets a line (the curvature jumps), so the acceleration constraint
is imposed with both one-sided derivatives at those grid points.

toppra is optional (extra ``bench``) and is imported on first use.

Comparing in the same terms
---------------------------
Both motions are measured by :class:`Violations` on a fine resampling:
``max |qdd_j| / thetadd_j^max`` per joint and ``max v / bound(s)``.  For
toppra that is the exact motion its velocity profile defines along the exact
path (``sdot^2`` linear in ``s`` between grid points, i.e. constant path
acceleration), evaluated at ``substeps`` points per grid interval: toppra
enforces the limits only at the grid points, so the measured values can
exceed 1 between them.  toppra's own output trajectory (a cubic spline in
joint space through the grid points, ``compute_trajectory``'s default) is
measured as well, in ``spline_violations``: a C2 spline cannot follow the
jumps of a bang-bang joint acceleration, and it exceeds the limits by
15-30 % however fine the grid.  The comparison is fair only at
the *same* limits: call the planner with the same
:class:`~mk3s_control.params.RobotParams` (``run_experiment``'s default
``accel_headroom = "auto"`` plans at lowered limits).

Modules: :mod:`~mk3s_control.optimal.joint_path` (the plan's lines and
arcs as a joint path of Cartesian arc length, and the measurement of a
motion against the limits) and :mod:`~mk3s_control.optimal.solver` (toppra,
and the comparison with the planner).

Layer 4.  May import the base modules of :mod:`mk3s_control`,
:mod:`mk3s_control.io`, :mod:`mk3s_control.models` and
:mod:`mk3s_control.planner`; nothing above.
"""

from __future__ import annotations

from mk3s_control.optimal.joint_path import PathPiece, PlanPath, Violations, plan_violations
from mk3s_control.optimal.solver import (
    DEFAULT_GRIDPOINTS,
    OptimalComparison,
    TimeOptimalResult,
    compare_with_optimal,
    time_optimal,
)

__all__ = [
    "DEFAULT_GRIDPOINTS",
    "PathPiece",
    "PlanPath",
    "Violations",
    "plan_violations",
    "TimeOptimalResult",
    "time_optimal",
    "OptimalComparison",
    "compare_with_optimal",
]
