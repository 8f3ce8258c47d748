"""Time-optimal motion along the proposed planner's path, by TOPP-RA (toppra).

The proposed planner (section 3) claims minimum-time motion under the
constraints of section 2.3.  This module measures that claim: it takes the
geometric path the planner follows -- the straight pieces and the rounded
corners exactly as :func:`~mk3s_control.planner.build_proposed_plan` places
them -- and computes the time-optimal motion along it under the same limits
with toppra (Pham & Pham 2018, "A new approach to time-optimal path
parameterization based on reachability analysis"):

* constraint (5), ``|thetadd_j| <= thetadd_j^max``;
* constraint (6), ``v <= v_r`` on the straight pieces and ``v <= v_arc`` on
  each arc, with ``v_arc = min(v_t, cap)`` the planner's speed limit of that
  arc including its constraint-(5) cap (``ProposedPlan.corner_speed_caps``).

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
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import cache

import numpy as np

from .exceptions import MissingDependencyError, ParameterError, PlanningError
from .kinematics import end_effector_velocity, forward_kinematics, inverse_kinematics
from .params import RobotParams
from .planner._joint import cartesian_to_joint
from .planner.corners import arc_points
from .planner.params import PlannerParams
from .planner.path import ObjectivePath
from .planner.proposed import ProposedPlan, build_proposed_plan
from .trajectory import Trajectory

__all__ = [
    "PlanPath",
    "plan_path",
    "Violations",
    "plan_violations",
    "TimeOptimalResult",
    "time_optimal",
    "OptimalComparison",
    "compare_with_optimal",
]

_DEFAULT_ROBOT = RobotParams()
_DEFAULT_PLANNER = PlannerParams()

#: Default number of grid intervals of toppra's discretisation.
DEFAULT_GRIDPOINTS = 2000
#: Fewest grid intervals on one piece of the path (arcs are a few mm long).
_MIN_PER_PIECE = 16
#: Evaluation points per grid interval (toppra) or per ``t_s`` (planner).
_SUBSTEPS = 8


# --------------------------------------------------------------------------- the path
@dataclass(frozen=True)
class _Piece:
    label: str
    kind: str  # "line" or "arc"
    s0: float
    length: float
    speed_bound: float
    theta1_ref: float
    start: np.ndarray  # line: p1
    direction: np.ndarray  # line: unit vector
    corner: object  # arc: CornerGeometry


class PlanPath:
    """The proposed plan's geometric path as a function of Cartesian arc length.

    Parameters
    ----------
    plan : ProposedPlan
        Output of :func:`~mk3s_control.planner.build_proposed_plan`.
    robot : RobotParams
        Link lengths (must be those the plan was built with).
    planner : PlannerParams
        ``rated_speed`` is the speed bound on the straight pieces.
    elbow : {"up", "down"}, default "up"
        Inverse-kinematics branch (the path's).
    corner_speeds : sequence of float, optional
        Speed bound on each arc [m/s]; default
        ``min(planner.corner_speed, plan.corner_speed_caps[k])``, the
        speed the planner aims at on arc ``k`` before eq. (9) rounds it
        down.

    Attributes
    ----------
    pieces : tuple
        ``line1, corner1, line2, ...`` in order, each with its start
        ``s0`` [m], ``length`` [m], ``speed_bound`` [m/s] and ``label``.
    length : float
        Total arc length ``L`` [m].
    boundaries : ndarray, shape (n_pieces + 1,)
        Arc length at the start of each piece and ``L`` [m].

    Raises
    ------
    ParameterError
        For a ``corner_speeds`` of the wrong length or with a non-positive
        value.

    Notes
    -----
    Line ``k`` runs from the path's start (or the end ``E`` of arc
    ``k - 1``) to the path's end (or the start ``D`` of arc ``k``); arc
    ``k`` from ``D`` to ``E`` of ``plan.corners[k]``.  ``x'(s)`` is the
    unit tangent, ``x''(s)`` zero on lines and the inward normal over the
    radius on arcs; ``q = IK(x)``, ``q' = J^-1 x'`` and
    ``q'' = J^-1 (x'' - Jdot(q') q')`` (eq. 1, 2 with ``s`` as time).
    """

    def __init__(self, plan, robot, planner, elbow="up", corner_speeds=None):
        if not isinstance(plan, ProposedPlan):
            raise ParameterError(f"plan must be a ProposedPlan, got {type(plan).__name__}")
        n_arc = len(plan.corners)
        if corner_speeds is None:
            corner_speeds = [min(planner.corner_speed, c) for c in plan.corner_speed_caps]
        speeds = np.asarray(corner_speeds, dtype=float).reshape(-1)
        if speeds.shape != (n_arc,) or not np.all(np.isfinite(speeds)) or np.any(speeds <= 0):
            raise ParameterError(
                f"corner_speeds must be {n_arc} finite positive speeds [m/s], "
                f"got {corner_speeds!r}"
            )
        self.link_lengths = tuple(robot.link_lengths)
        self.elbow = elbow
        self.accel_max = np.asarray(robot.max_joint_accel, dtype=float)
        pts = plan.points
        theta1 = float(
            inverse_kinematics(pts[0], self.link_lengths, elbow=elbow, on_singular="ignore")[0]
        )
        pieces, s0 = [], 0.0
        for k in range(len(plan.lines)):
            p1 = pts[0] if k == 0 else plan.corners[k - 1].E
            p2 = pts[-1] if k == len(plan.lines) - 1 else plan.corners[k].D
            length = float(np.linalg.norm(p2 - p1))
            line = _Piece(
                f"line{k + 1}",
                "line",
                s0,
                length,
                float(planner.rated_speed),
                theta1,
                np.asarray(p1, dtype=float),
                (p2 - p1) / length,
                None,
            )
            pieces.append(line)
            s0 += length
            theta1 = float(self._piece_eval(line, np.array([length]))[1][0, 0])
            if k < n_arc:
                corner = plan.corners[k]
                arc = _Piece(
                    f"corner{k + 1}",
                    "arc",
                    s0,
                    float(corner.arc_length),
                    float(speeds[k]),
                    theta1,
                    None,
                    None,
                    corner,
                )
                pieces.append(arc)
                s0 += arc.length
                theta1 = float(self._piece_eval(arc, np.array([arc.length]))[1][0, 0])
        self.pieces = tuple(pieces)
        self.length = s0
        self.boundaries = np.array([p.s0 for p in pieces] + [s0])

    # -- evaluation
    def _piece_eval(self, piece, sigma):
        """``(x, q, q', q'')`` at local arc lengths ``sigma`` (shape (n,)) of one piece."""
        sigma = np.asarray(sigma, dtype=float)
        if piece.kind == "line":
            x = piece.start + sigma[:, None] * piece.direction
            x1 = np.broadcast_to(piece.direction, x.shape)
            x2 = np.zeros_like(x)
        else:
            c = piece.corner
            x, x1, normal = arc_points(c, np.clip(sigma, 0.0, piece.length) / c.radius)
            x2 = normal / c.radius
        q, q1, q2 = cartesian_to_joint(
            x, np.ascontiguousarray(x1), x2, self.link_lengths, self.elbow, piece.theta1_ref
        )
        return x, q, q1, q2

    def piece_index(self, s, side="right") -> np.ndarray:
        """Index of the piece that contains each ``s`` (shape (n,)).

        At a boundary between two pieces, ``side="right"`` gives the later
        piece and ``side="left"`` the earlier one.
        """
        s = np.atleast_1d(np.asarray(s, dtype=float))
        idx = np.searchsorted(self.boundaries, s, side=side) - 1
        if side == "left":
            idx = np.where(s <= self.boundaries[0], 0, idx)
        return np.clip(idx, 0, len(self.pieces) - 1)

    def evaluate(self, s, side="right"):
        """Position and joint path at arc lengths ``s``.

        Parameters
        ----------
        s : array_like, shape (n,)
            Arc lengths [m] in ``[0, L]``.
        side : {"right", "left"}, default "right"
            Which piece's derivatives to use at a boundary between pieces.

        Returns
        -------
        x : ndarray, shape (n, 3)
            End-effector position [m].
        q, dq, ddq : ndarray, shape (n, 3)
            ``q(s)`` [rad], ``dq/ds`` [rad/m], ``d2q/ds2`` [rad/m^2].
        """
        s = np.atleast_1d(np.asarray(s, dtype=float))
        return self._evaluate_in(s, self.piece_index(s, side))

    def _evaluate_in(self, s, idx):
        out = [np.empty((s.shape[0], 3)) for _ in range(4)]
        for j in np.unique(idx):
            sel = idx == j
            piece = self.pieces[j]
            for o, val in zip(out, self._piece_eval(piece, s[sel] - piece.s0), strict=True):
                o[sel] = val
        return tuple(out)

    def speed_bound(self, s, side="right") -> np.ndarray:
        """Speed bound of constraint (6) at arc lengths ``s`` [m/s], shape (n,)."""
        bounds = np.array([p.speed_bound for p in self.pieces])
        return bounds[self.piece_index(s, side)]


def plan_path(
    path: ObjectivePath,
    robot: RobotParams = _DEFAULT_ROBOT,
    planner: PlannerParams = _DEFAULT_PLANNER,
    corner_speeds=None,
):
    """Plan ``path`` with the proposed planner and return the plan and its geometric path.

    Parameters
    ----------
    path : ObjectivePath
        Objective path.
    robot : RobotParams, default RobotParams()
        Arm and acceleration limits.
    planner : PlannerParams, default PlannerParams()
        Planner settings.
    corner_speeds : sequence of float, optional
        Speed bound per arc [m/s] (see :class:`PlanPath`).

    Returns
    -------
    plan : ProposedPlan
        The proposed plan.
    geometry : PlanPath
        Its lines and arcs as a function of arc length.

    Raises
    ------
    ParameterError, PlanningError, UnreachableError
        As :func:`~mk3s_control.planner.build_proposed_plan`.
    """
    plan = build_proposed_plan(path, robot, planner)
    return plan, PlanPath(plan, robot, planner, path.elbow, corner_speeds)


# --------------------------------------------------------------------------- violations
@dataclass(frozen=True)
class Violations:
    """Largest use of the limits (5) and (6) by a motion, measured on a fine resampling.

    Attributes
    ----------
    accel_ratio : ndarray, shape (3,)
        ``max |qdd_j| / thetadd_j^max`` per joint; above 1 is a violation.
    speed_ratio : float
        ``max v / bound(s)`` with ``bound = v_r`` on lines and ``v_arc``
        on arcs; above 1 is a violation.
    n_points : int
        Number of points evaluated.
    """

    accel_ratio: np.ndarray
    speed_ratio: float
    n_points: int

    @property
    def worst(self) -> float:
        """``max(accel_ratio.max(), speed_ratio)``: 1 at the limit, above 1 a violation."""
        return float(max(np.max(self.accel_ratio), self.speed_ratio))


def plan_violations(plan: ProposedPlan, geometry: PlanPath, substeps: int = _SUBSTEPS, ts=1e-3):
    """Measure the proposed plan against (5) and (6) between its samples.

    Parameters
    ----------
    plan : ProposedPlan
        The plan; its pieces are evaluated in continuous time.
    geometry : PlanPath
        Gives the limits and each arc's speed bound.
    substeps : int, default 8
        Points per ``ts`` [-].
    ts : float, default 1e-3
        Sample time the resampling refines [s].

    Returns
    -------
    Violations
        Samples labelled ``corner<k>`` are bounded by arc ``k``'s speed,
        the others by ``v_r``.
    """
    bounds = {p.label: p.speed_bound for p in geometry.pieces}
    v_r = next(p.speed_bound for p in geometry.pieces if p.kind == "line")
    acc, spd, n = np.zeros(3), 0.0, 0
    for piece in plan.pieces:
        m = max(2, math.ceil(piece.duration / ts * substeps) + 1)
        q, qd, qdd = piece.evaluate(np.linspace(0.0, piece.duration, m))
        speed = np.linalg.norm(end_effector_velocity(q, qd, geometry.link_lengths), axis=1)
        acc = np.maximum(acc, np.max(np.abs(qdd), axis=0) / geometry.accel_max)
        spd = max(spd, float(speed.max()) / bounds.get(piece.label, v_r))
        n += m
    return Violations(acc, spd, n)


# --------------------------------------------------------------------------- toppra
@cache
def _toppra():
    """Import toppra and build the constraint and path classes on first use."""
    try:
        import toppra
        import toppra.algorithm
        import toppra.constraint
        import toppra.parametrizer
    except ImportError:
        raise MissingDependencyError(
            "time_optimal needs toppra, which is not installed: pip install 'mk3s_control[bench]'"
        ) from None
    from toppra.constraint import DiscretizationType, LinearConstraint
    from toppra.interpolator import AbstractGeometricPath

    class JointPath(AbstractGeometricPath):
        """``q(s)`` of a :class:`PlanPath` for toppra (right-sided at piece boundaries)."""

        def __init__(self, geometry):
            self.geometry = geometry

        def __call__(self, path_positions, order=0):
            s = np.asarray(path_positions, dtype=float)
            out = self.geometry.evaluate(s.reshape(-1))[1 + order]
            return out[0] if s.ndim == 0 else out

        @property
        def dof(self):
            return 3

        @property
        def path_interval(self):
            return np.array([0.0, self.geometry.length])

    class OneSidedAcceleration(LinearConstraint):
        """Constraint (5), interpolation scheme, with the derivatives of each interval's piece.

        Interval ``i`` (path acceleration ``u_i``) is checked at its start
        ``s_i`` with ``(u_i, x_i)`` and the right-sided ``q', q''`` there,
        and at its end ``s_i+1`` with ``(u_i, x_i + 2 ds u_i)`` and the
        left-sided ones: where an arc meets a line (``q''`` jumps) each
        side is checked against its own curvature, nothing more.
        """

        def __init__(self, geometry):
            super().__init__()
            self.geometry = geometry
            self.dof = 3
            self.identical = True
            self.set_discretization_type(DiscretizationType.Interpolation)

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            s = np.asarray(gridpoints, dtype=float)
            _, _, a_l, b_l = self.geometry.evaluate(s, side="left")
            _, _, a_r, b_r = self.geometry.evaluate(s, side="right")
            delta = np.diff(s)[:, None]
            a = np.hstack((a_r, np.vstack((a_l[1:] + 2.0 * delta * b_l[1:], a_r[-1:]))))
            b = np.hstack((b_r, np.vstack((b_l[1:], b_r[-1:]))))
            eye = np.eye(6)
            g = np.tile(self.geometry.accel_max, 4)
            return a, b, np.zeros_like(a), np.vstack((eye, -eye)), g, None, None

    class PathSpeed(LinearConstraint):
        """Constraint (6): ``sdot^2 <= bound(s)^2`` (``|dx/ds| = 1``); the lower bound at joins."""

        def __init__(self, geometry):
            super().__init__()
            self.geometry = geometry
            self.dof = 3

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            s = np.asarray(gridpoints, dtype=float)
            vb = np.minimum(
                self.geometry.speed_bound(s, "left"), self.geometry.speed_bound(s, "right")
            )
            xbound = np.column_stack((np.zeros_like(vb), vb**2))
            return None, None, None, None, None, None, xbound

    return toppra, JointPath, OneSidedAcceleration, PathSpeed


def _grid(geometry, n_intervals):
    """Grid points [m]: every piece boundary, about uniform spacing, >= 16 per piece."""
    h = geometry.length / n_intervals
    parts = []
    for p in geometry.pieces:
        m = max(_MIN_PER_PIECE, math.ceil(p.length / h))
        parts.append(p.s0 + np.linspace(0.0, p.length, m + 1)[:-1])
    parts.append([geometry.length])
    return np.concatenate(parts)


@dataclass(frozen=True, eq=False)
class TimeOptimalResult:
    """Time-optimal motion along a plan's path (toppra), measured.

    Attributes
    ----------
    duration : float
        Motion time [s], ``sum 2 ds / (sdot_i + sdot_i+1)``.
    gridpoints : ndarray, shape (N + 1,)
        Arc lengths of toppra's grid [m].
    path_velocity : ndarray, shape (N + 1,)
        ``sdot`` at the grid points [m/s] (the end-effector speed).
    times : ndarray, shape (N + 1,)
        Time at which each grid point is reached [s].
    trajectory : Trajectory
        The motion sampled at ``planner.sample_time``; labels ``line1``,
        ``corner1``, ..., then ``rest``.
    violations : Violations
        Of the exact motion along the exact path that toppra's profile
        defines (``sdot^2`` linear in ``s`` per interval), at 8 points per
        grid interval.
    spline_violations : Violations
        Of toppra's output trajectory (cubic spline through the grid
        points in joint space), at 8 points per grid interval in time.
    solve_time : float
        Wall-clock time of toppra's setup and solution [s] (constraint
        coefficients from the exact path included).
    geometry : PlanPath
        The path and its speed bounds.
    """

    duration: float
    gridpoints: np.ndarray
    path_velocity: np.ndarray
    times: np.ndarray
    trajectory: Trajectory
    violations: Violations
    spline_violations: Violations
    solve_time: float
    geometry: PlanPath

    def time_at(self, s) -> np.ndarray:
        """Time [s] at which the optimal motion reaches arc lengths ``s`` [m], shape (n,)."""
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.geometry.length)
        g, sd = self.gridpoints, self.path_velocity
        i = np.clip(np.searchsorted(g, s, side="right") - 1, 0, g.size - 2)
        ds = s - g[i]
        u = (sd[i + 1] ** 2 - sd[i] ** 2) / (2.0 * (g[i + 1] - g[i]))
        root = np.sqrt(np.maximum(sd[i] ** 2 + 2.0 * u * ds, 0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            tau = np.where(ds > 0, 2.0 * ds / (sd[i] + root), 0.0)
        return self.times[i] + tau


def _profile_violations(geometry, grid, sd, substeps):
    """Violations of the exact constant-path-acceleration motion between grid points."""
    xs = sd**2
    delta = np.diff(grid)
    u = (xs[1:] - xs[:-1]) / (2.0 * delta)
    frac = np.linspace(0.0, 1.0, substeps + 1)
    s = (grid[:-1, None] + frac[None, :] * delta[:, None]).ravel()
    x = (xs[:-1, None] + frac[None, :] * (xs[1:] - xs[:-1])[:, None]).ravel()
    idx = np.repeat(geometry.piece_index(0.5 * (grid[:-1] + grid[1:])), substeps + 1)
    _, q, q1, q2 = geometry._evaluate_in(s, idx)
    qdd = q1 * np.repeat(u, substeps + 1)[:, None] + q2 * x[:, None]
    # |J q'| = 1 on an arc-length path; the speed is measured, not assumed
    qd = q1 * np.sqrt(np.maximum(x, 0.0))[:, None]
    speed = np.linalg.norm(end_effector_velocity(q, qd, geometry.link_lengths), axis=1)
    bound = np.array([p.speed_bound for p in geometry.pieces])[idx]
    return Violations(
        np.max(np.abs(qdd), axis=0) / geometry.accel_max,
        float(np.max(speed / bound)),
        int(s.size),
    )


def _spline_violations(geometry, spline, times, grid, substeps):
    """Violations of toppra's spline output, at ``substeps`` points per grid interval."""
    frac = np.linspace(0.0, 1.0, substeps + 1)[:-1]
    t = (times[:-1, None] + frac[None, :] * np.diff(times)[:, None]).ravel()
    t = np.append(t, times[-1])
    q, qd, qdd = spline(t, 0), spline(t, 1), spline(t, 2)
    speed = np.linalg.norm(end_effector_velocity(q, qd, geometry.link_lengths), axis=1)
    s = np.interp(t, times, grid)  # arc length reached at t, for the bound
    bound = np.minimum(geometry.speed_bound(s, "left"), geometry.speed_bound(s, "right"))
    return Violations(
        np.max(np.abs(qdd), axis=0) / geometry.accel_max,
        float(np.max(speed / bound)),
        int(t.size),
    )


def _sample(geometry, grid, sd, times, ts):
    """Sample the exact motion at ``k ts`` as a :class:`Trajectory` (at rest after the end)."""
    duration = float(times[-1])
    n = math.ceil(duration / ts - 1e-9) + 1
    t = np.arange(n) * ts
    tc = np.minimum(t, duration)
    i = np.clip(np.searchsorted(times, tc, side="right") - 1, 0, grid.size - 2)
    xs = sd**2
    u = (xs[i + 1] - xs[i]) / (2.0 * (grid[i + 1] - grid[i]))
    tau = tc - times[i]
    s = np.minimum(grid[i] + sd[i] * tau + 0.5 * u * tau**2, grid[i + 1])
    sdot = np.sqrt(np.maximum(xs[i] + 2.0 * u * (s - grid[i]), 0.0))
    rest = t > duration
    sdot[rest], u[rest] = 0.0, 0.0
    idx = geometry.piece_index(0.5 * (grid[i] + grid[i + 1]))
    _, q, q1, q2 = geometry._evaluate_in(s, idx)
    qd = q1 * sdot[:, None]
    qdd = q1 * u[:, None] + q2 * (sdot**2)[:, None]
    x = forward_kinematics(q, geometry.link_lengths)
    speed = np.linalg.norm(end_effector_velocity(q, qd, geometry.link_lengths), axis=1)
    labels = np.array([geometry.pieces[j].label for j in idx], dtype=object)
    labels[rest] = "rest"
    return Trajectory(t, q, qd, qdd, x, speed, labels.astype(str))


def time_optimal(
    path: ObjectivePath,
    robot: RobotParams = _DEFAULT_ROBOT,
    planner: PlannerParams = _DEFAULT_PLANNER,
    *,
    gridpoints: int = DEFAULT_GRIDPOINTS,
    corner_speeds=None,
    plan: ProposedPlan | None = None,
) -> TimeOptimalResult:
    """Time-optimal rest-to-rest motion along the proposed planner's path (toppra).

    Parameters
    ----------
    path : ObjectivePath
        Objective path ``O(s)``.
    robot : RobotParams, default RobotParams()
        Link lengths and the limits ``thetadd_j^max`` of constraint (5).
    planner : PlannerParams, default PlannerParams()
        ``v_r``, ``v_t``, ``rho`` (the geometry) and ``t_s`` (the output
        sampling).
    gridpoints : int, default 2000
        Approximate number of grid intervals; every piece gets at least 16
        and every piece boundary is a grid point.
    corner_speeds : sequence of float, optional
        Speed bound on each arc [m/s]; default the planner's,
        ``min(v_t, cap_k)``.
    plan : ProposedPlan, optional
        The plan of ``path`` if already built (saves planning again).

    Returns
    -------
    TimeOptimalResult

    Raises
    ------
    ParameterError
        If toppra is not installed (install the ``bench`` extra), or for
        invalid arguments.
    PlanningError
        If the planner finds no plan of ``path``, or toppra finds no
        parameterisation.

    Notes
    -----
    TOPP-RA with the seidel solver: the joint accelerations
    ``qdd = q'(s) sddot + q''(s) sdot^2`` within the limits (interpolation
    discretisation, one-sided derivatives at the joins), and
    ``0 <= sdot^2 <= bound(s)^2``.  The path is the planner's nominal
    geometry (the straight lines and arcs), not the small deviations of its
    via-point pieces (at most 1 % of ``rho``).

    toppra's time converges at first order in the grid spacing (from
    above: it halves its excess when the grid is doubled), so
    ``2 T(2N) - T(N)`` estimates the continuous optimum.

    Examples
    --------
    >>> pts = [(0.35, 0, 0.1), (0.41, 0.1, 0.15), (0.28, -0.1, 0.3), (0.35, 0, 0.35)]
    >>> res = time_optimal(ObjectivePath(pts))  # the chapter's path at 0.72 rad/s^2
    >>> round(res.duration, 2), bool(res.violations.accel_ratio.max() < 1 + 1e-6)
    (5.75, True)
    """
    toppra, JointPath, OneSidedAcceleration, PathSpeed = _toppra()
    if isinstance(gridpoints, bool) or not isinstance(gridpoints, (int, np.integer)):
        raise ParameterError(f"gridpoints must be an int, got {gridpoints!r}")
    if gridpoints < 2:
        raise ParameterError(f"gridpoints must be >= 2, got {gridpoints!r}")
    if plan is None:
        plan = build_proposed_plan(path, robot, planner)
    geometry = PlanPath(plan, robot, planner, path.elbow, corner_speeds)
    grid = _grid(geometry, int(gridpoints))

    t0 = time.perf_counter()
    instance = toppra.algorithm.TOPPRA(
        [OneSidedAcceleration(geometry), PathSpeed(geometry)],
        JointPath(geometry),
        gridpoints=grid,
        solver_wrapper="seidel",
        parametrizer="ParametrizeConstAccel",
    )
    _, sd, _ = instance.compute_parameterization(0.0, 0.0)
    solve_time = time.perf_counter() - t0
    if sd is None or not np.all(np.isfinite(sd)):
        raise PlanningError(
            f"toppra found no parameterisation of the path ({instance.problem_data.return_code})"
        )
    sd = np.maximum(np.asarray(sd, dtype=float), 0.0)
    dt = 2.0 * np.diff(grid) / (sd[:-1] + sd[1:])
    times = np.concatenate(([0.0], np.cumsum(dt)))
    spline = toppra.parametrizer.ParametrizeSpline(JointPath(geometry), grid, sd)
    return TimeOptimalResult(
        duration=float(times[-1]),
        gridpoints=grid,
        path_velocity=sd,
        times=times,
        trajectory=_sample(geometry, grid, sd, times, planner.sample_time),
        violations=_profile_violations(geometry, grid, sd, _SUBSTEPS),
        spline_violations=_spline_violations(geometry, spline, times, grid, _SUBSTEPS),
        solve_time=solve_time,
        geometry=geometry,
    )


# --------------------------------------------------------------------------- comparison
@dataclass(frozen=True, eq=False)
class OptimalComparison:
    """The proposed plan against the time optimum on the same path and limits.

    Attributes
    ----------
    planner_time : float
        Motion time of the proposed plan [s].
    optimal_time : float
        Motion time of toppra's solution [s].
    planner_violations : Violations
        Of the proposed plan, at 8 points per ``t_s``.
    optimal : TimeOptimalResult
        toppra's solution and its violations.
    pieces : tuple of (str, float, float)
        ``(label, planner_time, optimal_time)`` per piece of the plan
        (``line1/forward``, ...): the optimal time is the time toppra's
        motion takes over the same stretch of arc length [s].
    plan : ProposedPlan
        The plan.
    """

    planner_time: float
    optimal_time: float
    planner_violations: Violations
    optimal: TimeOptimalResult
    pieces: tuple
    plan: ProposedPlan

    @property
    def ratio(self) -> float:
        """``planner_time / optimal_time`` [-]."""
        return self.planner_time / self.optimal_time


def _piece_arc_lengths(plan, geometry):
    """Arc length [m] at the start and end of each plan piece."""
    by_label = {p.label: p for p in geometry.pieces}
    out = []
    for piece in plan.pieces:
        base = by_label[piece.label.split("/")[0]]
        if base.kind == "arc":
            out.append((base.s0, base.s0 + base.length))
            continue
        q = np.array([piece.start()[0], piece.end()[0]])
        x = forward_kinematics(q, geometry.link_lengths)
        sig = np.clip((x - base.start) @ base.direction, 0.0, base.length)
        out.append((base.s0 + sig[0], base.s0 + sig[1]))
    return out


def compare_with_optimal(
    path: ObjectivePath,
    robot: RobotParams = _DEFAULT_ROBOT,
    planner: PlannerParams = _DEFAULT_PLANNER,
    *,
    gridpoints: int = DEFAULT_GRIDPOINTS,
    corner_speeds=None,
) -> OptimalComparison:
    """Plan ``path`` and compare the plan with the time optimum at the same limits.

    Parameters
    ----------
    path : ObjectivePath
        Objective path.
    robot : RobotParams, default RobotParams()
        Both the planner and toppra use ``robot.max_joint_accel``.
    planner : PlannerParams, default PlannerParams()
        Planner settings.
    gridpoints : int, default 2000
        toppra's grid (see :func:`time_optimal`).
    corner_speeds : sequence of float, optional
        Speed bound per arc for toppra and for measuring the plan.

    Returns
    -------
    OptimalComparison

    Raises
    ------
    ParameterError
        If toppra is missing or an argument is invalid.
    PlanningError
        If either method finds no motion.

    Notes
    -----
    Where the planner's time exceeds the optimum, ``pieces`` shows where.
    Measured causes (``benchmarks/bench_optimal.py``): eq. (9) rounds each
    arc's speed down (``N`` rounded up), which costs less than ``2 t_s``
    per arc; and a middle piece whose line speed the planner lowered below
    ``v_r`` (:mod:`~mk3s_control.planner.lines`, departure 2: the speed the
    line's *largest* joint curvature allows, with a 5 % margin; departure
    4: short segments) runs at that speed along its whole length, where the
    optimum slows down only near the curvature peak.
    """
    plan = build_proposed_plan(path, robot, planner)
    opt = time_optimal(
        path, robot, planner, gridpoints=gridpoints, corner_speeds=corner_speeds, plan=plan
    )
    spans = _piece_arc_lengths(plan, opt.geometry)
    ends = opt.time_at(np.array(spans).ravel()).reshape(-1, 2)
    pieces = tuple(
        (p.label, float(p.duration), float(b - a))
        for p, (a, b) in zip(plan.pieces, ends, strict=True)
    )
    return OptimalComparison(
        planner_time=plan.duration,
        optimal_time=opt.duration,
        planner_violations=plan_violations(plan, opt.geometry, ts=planner.sample_time),
        optimal=opt,
        pieces=pieces,
        plan=plan,
    )
