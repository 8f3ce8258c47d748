"""Time-optimal motion along the proposed plan's path by toppra, and the comparison.

See :mod:`mk3s_control.optimal` for what is compared and how.  toppra is
optional (extra ``bench``) and is imported on first use
(:func:`load_toppra`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control.exceptions import MissingDependencyError, ParameterError, PlanningError
from mk3s_control.optimal.joint_path import PlanPath, Violations, plan_violations
from mk3s_control.params import RobotParams
from mk3s_control.planner import ObjectivePath, PlannerParams, ProposedPlan, build_proposed_plan
from mk3s_control.trajectory import Trajectory

__all__ = [
    "DEFAULT_GRIDPOINTS",
    "load_toppra",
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
#: Evaluation points per grid interval.
_SUBSTEPS = 8


@cache
def load_toppra() -> tuple[Any, type, type, type]:
    """Import toppra and build the constraint and path classes on first use (cached).

    Returns
    -------
    tuple
        ``(toppra, JointPath, OneSidedAcceleration, PathSpeed)``: the module
        and the classes that give toppra a :class:`PlanPath` and the
        constraints (5) and (6).

    Raises
    ------
    MissingDependencyError
        If toppra is not installed (extra ``bench``).
    """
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
        """Constraint (6): ``sdot^2 <= bound(s)^2`` (``|dx/ds| = 1``); the lower bound at joins.

        At a stop point (two lines meeting without an arc) ``sdot`` is
        :data:`_STOP_SPEED` (1 um/s): the seidel solver finds a zero-width
        bound uncontrollable; the time this adds is below a microsecond.
        """

        def __init__(self, geometry):
            super().__init__()
            self.geometry = geometry
            self.dof = 3

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            s = np.asarray(gridpoints, dtype=float)
            vb = np.minimum(
                self.geometry.speed_bound(s, "left"), self.geometry.speed_bound(s, "right")
            )
            vb = np.where(
                self.geometry.at_stop(s), _STOP_SPEED, vb
            )  # a stop point: (nearly) at rest
            xbound = np.column_stack((np.zeros_like(vb), vb**2))
            return None, None, None, None, None, None, xbound

    return toppra, JointPath, OneSidedAcceleration, PathSpeed


#: Speed bound at a stop point [m/s]: at rest, but for a bound toppra can handle.
_STOP_SPEED = 1e-6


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
    plan : ProposedPlan
        The plan whose path was parameterised.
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
    plan: ProposedPlan

    def time_at(self, s: ArrayLike) -> np.ndarray:
        """Time at which the optimal motion reaches given arc lengths.

        Parameters
        ----------
        s : float or array_like, shape (n,)
            Cartesian arc lengths along the path [m], clipped to its length.

        Returns
        -------
        ndarray, shape (n,)
            Times [s]; exact for the piecewise-constant path acceleration
            between grid points.
        """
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
    _, q, q1, q2 = geometry.evaluate_pieces(s, idx)
    qdd = q1 * np.repeat(u, substeps + 1)[:, None] + q2 * x[:, None]
    # |J q'| = 1 on an arc-length path; the speed is measured, not assumed
    qd = q1 * np.sqrt(np.maximum(x, 0.0))[:, None]
    speed = np.linalg.norm(geometry.arm.velocity(q, qd), axis=1)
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
    speed = np.linalg.norm(geometry.arm.velocity(q, qd), axis=1)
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
    _, q, q1, q2 = geometry.evaluate_pieces(s, idx)
    qd = q1 * sdot[:, None]
    qdd = q1 * u[:, None] + q2 * (sdot**2)[:, None]
    x = geometry.arm.forward(q)
    speed = np.linalg.norm(geometry.arm.velocity(q, qd), axis=1)
    labels = np.array([geometry.pieces[j].label for j in idx], dtype=object)
    labels[rest] = "rest"
    return Trajectory(t, q, qd, qdd, x, speed, labels.astype(str))


def time_optimal(
    path: ObjectivePath,
    robot: RobotParams = _DEFAULT_ROBOT,
    planner: PlannerParams = _DEFAULT_PLANNER,
    *,
    gridpoints: int = DEFAULT_GRIDPOINTS,
    corner_speeds: Sequence[float] | None = None,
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
        ``plan.arc_speed_limit`` (``v_t``).
    plan : ProposedPlan, optional
        The plan of ``path`` if already built (saves planning again); it
        must have been built for this ``path``, ``robot`` and ``planner``.

    Returns
    -------
    TimeOptimalResult

    Raises
    ------
    ParameterError
        If toppra is not installed (install the ``bench`` extra), for
        invalid arguments, or a ``plan`` built for another problem.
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
    load_toppra()
    if isinstance(gridpoints, bool) or not isinstance(gridpoints, (int, np.integer)):
        raise ParameterError(f"gridpoints must be an int, got {gridpoints!r}")
    if gridpoints < 2:
        raise ParameterError(f"gridpoints must be >= 2, got {gridpoints!r}")
    if plan is None:
        plan = build_proposed_plan(path, robot, planner)
    elif not isinstance(plan, ProposedPlan):
        raise ParameterError(f"plan must be a ProposedPlan, got {type(plan).__name__}")
    elif not (
        plan.problem.path is path
        and plan.problem.robot == robot
        and plan.problem.planner == planner
    ):
        raise ParameterError("plan was built for another path, robot or planner")
    return _solve(plan, int(gridpoints), corner_speeds)


def _solve(plan: ProposedPlan, gridpoints: int, corner_speeds) -> TimeOptimalResult:
    """Run toppra on the path of a validated plan."""
    toppra, JointPath, OneSidedAcceleration, PathSpeed = load_toppra()
    geometry = PlanPath(plan, corner_speeds)
    grid = _grid(geometry, gridpoints)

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
        trajectory=_sample(geometry, grid, sd, times, plan.problem.planner.sample_time),
        violations=_profile_violations(geometry, grid, sd, _SUBSTEPS),
        spline_violations=_spline_violations(geometry, spline, times, grid, _SUBSTEPS),
        solve_time=solve_time,
        geometry=geometry,
        plan=plan,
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
        x = geometry.arm.forward(q)
        line = base.geometry
        sig = np.clip((x - line.start) @ line.direction, 0.0, base.length)
        out.append((base.s0 + sig[0], base.s0 + sig[1]))
    return out


def compare_with_optimal(
    path: ObjectivePath,
    robot: RobotParams = _DEFAULT_ROBOT,
    planner: PlannerParams = _DEFAULT_PLANNER,
    *,
    gridpoints: int = DEFAULT_GRIDPOINTS,
    corner_speeds: Sequence[float] | None = None,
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
    Measured (``benchmarks/bench_optimal.py``): the planner's middle pieces
    and arcs are themselves time-optimal profiles on grids of 1 mm and
    0.1 mm, so what remains is the via-point pieces (eq. 10-14, one joint at
    its limit per step rather than the optimal mix) and the line speed
    ``v_r (1 - 1e-5)``: a few parts in 10^4 on the chapter's path.
    """
    opt = time_optimal(path, robot, planner, gridpoints=gridpoints, corner_speeds=corner_speeds)
    plan = opt.plan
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
