"""Bounded work: estimates of a run's size, decided before anything large is allocated.

A well-typed but extreme configuration (``sample_time = 1e-8``,
``settle_time = 1e5``, ``via_spacing = 1e-9``, a sweep of 10^9 draws) would
otherwise allocate gigabytes or run for hours before failing.  Every run is
estimated first and refused, in one line naming the key, when the estimate
exceeds a documented limit; each limit has an explicit override.

The limits:

* ``[simulation] max_samples`` (default :data:`DEFAULT_MAX_SAMPLES`, CLI
  ``--max-samples N``): samples of one run, the planned motion
  (``motion time / t_s``) plus the settling (``settle_time / t_s``), and the
  via points on the lines (``segment length / via_spacing``).  The motion
  time is bounded from below before planning (:func:`estimate_work`, which
  sees the path's stop points: :func:`rest_bound`) and counted exactly once
  the plan exists, before the simulation.  About
  :data:`BYTES_PER_SAMPLE` bytes of memory per sample.
* :data:`DEFAULT_MAX_PATH_POINTS` corner points of ``[path] points``
  (override: ``max_samples`` above 200 times the points).
* :data:`DEFAULT_MAX_SETTINGS` settings of a sweep (CLI ``--max-settings``,
  ``run_sweep(..., max_settings=)``), checked before any draw is made.
* Rated speed: ``planner.rated_speed`` above the robot's rated speed
  (``robot.rated_rpm / robot.gear_ratio`` times ``L2 + L3``, constraint 6) is
  clamped to it, with a :class:`~mk3s_control.exceptions.LimitWarning`.
* Sampling: the servo's poles (eq. 4) and the compensator's poles (eq. 16)
  must lie below the Nyquist frequency ``pi / t_s``: faster ones cannot be
  realised by the sampled compensator, and the held taught data then
  saturates a servo that stiff at every sample.

Where no estimate is possible the iterative searches have iteration bounds
(the headroom refinement, the arc shrinking) and the command line catches
``MemoryError``, ``numpy.linalg.LinAlgError`` and floating-point overflow at
its boundary, naming the configuration and this estimate.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.config.tables import DEFAULT_MAX_SAMPLES
from mk3s_control.exceptions import LimitError, LimitWarning, UnreachableError
from mk3s_control.params import servo_decay_rate

if TYPE_CHECKING:
    from mk3s_control.closedloop.loop import ClosedLoopResult
    from mk3s_control.config import Config
    from mk3s_control.trajectory import Trajectory

__all__ = [
    "BYTES_PER_SAMPLE",
    "DEFAULT_MAX_PATH_POINTS",
    "DEFAULT_MAX_SAMPLES",
    "DEFAULT_MAX_SETTINGS",
    "LONG_RUN_SAMPLES",
    "PLANNING_BUDGET_S",
    "PLANNING_S_PER_POINT",
    "WorkEstimate",
    "check_finite_response",
    "check_plan_size",
    "check_settings",
    "check_work",
    "estimate_work",
    "rest_bound",
    "rest_points",
]

#: CPU time one run may plan for at the default limits [s]: one minute (issue 20: "20,000
#: points in a minute").
PLANNING_BUDGET_S = 60.0
#: Measured CPU time of planning per path point, upper end [s]: all of a run's plans (the
#: error budget's, then the checked ones of the closed-loop check) with the whole-path
#: speed planning (``planner.line_method`` "auto" above 100 points).  Measured by
#: ``benchmarks/bench_toolpaths.py`` on the 2-core CI machine: 1.6 ms a point on its
#: 20,000-point synthetic toolpath (32 s, 1.08 million samples, 1.7 GB peak), 2-7 ms a point
#: on the real toolpaths of 150-900 points, where the fixed costs and the samples weigh
#: more (a plan costs about 10-20 us a sample as well; ``max_samples`` bounds those).
PLANNING_S_PER_POINT = 0.003
#: Default bound on the corner points of a path: the points planned within
#: :data:`PLANNING_BUDGET_S` at :data:`PLANNING_S_PER_POINT`, 20,000 (a 19,851-point print
#: layer runs; a 100,000-point path is refused before any work, naming the key to raise).
#: The samples are bounded separately by ``max_samples``.
DEFAULT_MAX_PATH_POINTS = int(PLANNING_BUDGET_S / PLANNING_S_PER_POINT)
#: ``max_samples`` per path point above which the path-point limit grows with it.
_SAMPLES_PER_POINT = 200
#: Default bound on the settings of a sweep.
DEFAULT_MAX_SETTINGS = 1_000_000
#: Peak memory per sample of ``mk3s-control simulate`` (measured: trajectory, taught data,
#: response, contour error and the CSV text), in bytes.
BYTES_PER_SAMPLE = 1500
#: Estimated samples above which the command line notes that the run is long (about 15 times
#: the chapter's experiment).
LONG_RUN_SAMPLES = 100_000
#: The least share of a segment the proposed planner lets one arc use (40 % of an interior
#: segment, 80 % of an end one): the stop rule with this share finds no stop point that the
#: planner does not make (a longer arc only misses its vertex by more, so stops more).
_ARC_SHARE = 0.4
#: The planner drops interior points within 1e-3 rho of the chord from the last point kept
#: to the next point; a point whose path turns by more than ``3 (asin(e / s1) + asin(e /
#: s2))`` (``s1, s2`` its segments) cannot be within ``e`` of such a chord, and ten times the
#: planner's ``e`` is taken: ``e = _DROP_SHARE rho``.
_DROP_SHARE = 0.01
#: Every point of the path is passed within ``STOP_MISS + _PASS_MISS`` rho by the planned
#: path, in order: a rounded corner's vertex by at most ``STOP_MISS`` rho (the stop rule), a
#: dropped collinear point by its 1e-3 rho more; 1 rho is taken.
_PASS_MISS = 1.0
#: The Cartesian length bound measures chords between points this many pass distances apart.
_CHORD_SPACING = 10.0


@dataclass(frozen=True)
class WorkEstimate:
    """The estimated size of one run (before planning).

    Attributes
    ----------
    motion_time_s : float
        Lower bound on the planned motion time [s].
    samples : int
        Samples of the motion (from the lower bound) plus the settling.
    via_points : int
        Via points on the lines (segment lengths / ``via_spacing``; 0 for
        the conventional planner).
    path_points : int
        Corner points of the path.
    memory_bytes : int
        ``samples * BYTES_PER_SAMPLE``.
    """

    motion_time_s: float
    samples: int
    via_points: int
    path_points: int
    memory_bytes: int


def _max_samples(config) -> int:
    return int(config.simulation.max_samples)


def rest_points(points: np.ndarray, rho: float) -> np.ndarray:
    """Return the indices of the path's ends and of stop points the proposed planner makes.

    Parameters
    ----------
    points : ndarray, shape (m, 3)
        The path's points [m], ``m >= 2``, consecutive points distinct.
    rho : float
        Tolerance [m], > 0 (the largest the planner may plan to).

    Returns
    -------
    ndarray of int, shape (k,)
        Increasing, ``0`` and ``m - 1`` among them.

    Notes
    -----
    The stop rule is :func:`~mk3s_control.planner.corners.round_corners`'s,
    applied to each corner with its arguments moved the way that makes
    fewer stops: the arc's share of its segments at its least (40 %), and
    the angle widened by what the planner's dropping of collinear points
    may change it by.  A neighbour that may be dropped (its path turns by
    at most ``3 (asin(e / s1) + asin(e / s2))``, ``e = 0.01 rho``, ten times
    the planner's ``1e-3 rho``) starts a run of such points up to the next
    one surely kept; the planner's side of the corner then points to a
    point of that run, whose direction from the corner lies within the
    run's total turning (the chord of a polyline lies in the cone of its
    segments), so the angle widens by that sum on each side.  An exact
    reversal along collinear points (a letter's stroke) stays a rest.  So
    every point returned is a rest of the plan; a rest of the plan may be
    missing, which only weakens :func:`rest_bound`.
    """
    from mk3s_control.planner.corners import round_corners

    m = points.shape[0]
    if m < 3:
        return np.array([0, m - 1])
    d = np.diff(points, axis=0)
    seg = np.linalg.norm(d, axis=1)
    u = d / seg[:, None]
    # the corner angle of section 3.2, atan2(|u1 x u2|, u1 . u2), at all corners at once
    beta = np.arctan2(np.linalg.norm(np.cross(u[:-1], u[1:]), axis=1), -(u[:-1] * u[1:]).sum(1))
    tau = np.arcsin(np.minimum(1.0, _DROP_SHARE * rho / seg))
    bend = np.concatenate([[0.0], math.pi - beta, [0.0]])  # how far the path turns, per point
    maybe = np.concatenate([[False], bend[1:-1] <= 3.0 * (tau[:-1] + tau[1:]), [False]])
    total = np.cumsum(np.where(maybe, bend, 0.0))
    idx = np.arange(m)
    before = np.maximum.accumulate(np.where(maybe, 0, idx))  # last point surely kept, <= k
    after = np.minimum.accumulate(np.where(maybe, m - 1, idx)[::-1])[::-1]  # first, >= k
    k = idx[1:-1]
    back = total[k - 1] - total[before[k - 1]]
    ahead = total[after[k + 1] - 1] - total[k]
    widened = np.minimum(beta + back + ahead, math.pi)
    max_tl = _ARC_SHARE * np.minimum(seg[:-1], seg[1:])
    stop = round_corners(widened, rho, max_tl, "path").stop
    return np.concatenate([[0], np.flatnonzero(stop) + 1, [m - 1]])


def rest_bound(
    points: np.ndarray,
    rests: np.ndarray,
    link_lengths: tuple,
    elbow: str,
    accel_max: np.ndarray | None,
    rated_speed: float,
    rho: float,
) -> float:
    """Bound from below the motion time of a plan that rests at ``rests`` [s].

    Parameters
    ----------
    points : ndarray, shape (m, 3)
        The path's points [m].
    rests : ndarray of int, shape (k,)
        Indices of points at which the plan is at rest, increasing, with
        ``0`` and ``m - 1`` (:func:`rest_points`).
    link_lengths : tuple of 3 float
        ``L1, L2, L3`` [m], validated (a configuration's).
    elbow : {"up", "down"}
        Inverse-kinematics branch.
    accel_max : ndarray, shape (3,), or None
        The largest joint accelerations the planner may use [rad/s^2]
        (constraint 5 before any derating); None leaves the joints out (for
        a path whose rests the arm may not reach).
    rated_speed : float
        ``v_r``, the largest planned end-effector speed [m/s].
    rho : float
        Tolerance [m].

    Returns
    -------
    float
        The sum over the strokes between consecutive rests of the larger of
        ``max_j 2 sqrt(|dq_j| / a_j)`` and ``L / v_r``.

    Raises
    ------
    UnreachableError
        If a rest is outside the arm's reach (with ``accel_max`` given).

    Notes
    -----
    Joint ``j`` moving ``|dq_j|`` from rest to rest with ``|qdd_j| <= a_j``
    (constraint 5) needs at least ``2 sqrt(|dq_j| / a_j)``: half the way
    accelerating, half braking.  ``dq`` is the change of ``IK`` between the
    two rests, wrapped into ``[-pi, pi]`` (the joint's real change differs
    from it by whole turns, so is no smaller).  ``L`` bounds the planned
    path's length from below: the planned path passes within
    ``d = (STOP_MISS + 1) rho`` of every point of the path, in order, so it
    is at least the sum of ``max(0, |P_i P_{i+1}| - d_i - d_{i+1})`` over
    points ``P_i`` about ``10 d`` apart along the stroke (``d = 0`` at a
    rest); at speeds within ``v_r`` (constraint 6) that takes ``L / v_r``.
    Vectorised, ``O(m)``.
    """
    from mk3s_control.models.kinematics import Arm
    from mk3s_control.params import built
    from mk3s_control.planner.corners import STOP_MISS

    t_joint = np.zeros(len(rests) - 1)
    if accel_max is not None:
        q = built(Arm, link_lengths=tuple(link_lengths)).inverse(points[rests], elbow)
        dq = np.abs(np.angle(np.exp(1j * np.diff(q, axis=0))))  # wrapped into [-pi, pi]
        t_joint = (2.0 * np.sqrt(dq / np.asarray(accel_max, dtype=float))).max(axis=1)
    miss = (STOP_MISS + _PASS_MISS) * rho
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    with np.errstate(invalid="ignore"):  # an infinite length (a point at 1e308) marks none
        bucket = np.floor(s / (_CHORD_SPACING * miss))  # anchors: each bucket's first point
        marks = np.flatnonzero(np.diff(bucket) > 0) + 1
    anchors = np.union1d(marks, rests)
    d = np.where(np.isin(anchors, rests), 0.0, miss)
    chord = np.linalg.norm(np.diff(points[anchors], axis=0), axis=1)
    gain = np.maximum(chord - d[:-1] - d[1:], 0.0)
    stroke = np.searchsorted(rests, anchors[:-1], side="right") - 1
    length = np.bincount(stroke, weights=gain, minlength=len(rests) - 1)
    return float(np.maximum(t_joint, length / rated_speed).sum())


def estimate_work(config: Config, method: str | None = None) -> WorkEstimate:
    """Estimate the size of a run before planning it.

    Parameters
    ----------
    config : Config
        The run configuration.
    method : {"proposed", "conventional"}, optional
        Default ``config.planner.method``.

    Returns
    -------
    WorkEstimate

    Notes
    -----
    The conventional planner runs at ``conventional_speed`` along the path
    (``L / v``).  The proposed planner's motion time is bounded by
    :func:`rest_bound` between the path's ends and its stop points
    (:func:`rest_points`, the planner's own rule), at constraint (5)'s
    limits before any headroom (the planner plans to at most those) and the
    rated speed of constraint (6): a strict lower bound, so a run it
    refuses would exceed the limit.
    """
    method = config.planner.method if method is None else method
    pts = np.asarray(config.path_points, dtype=float)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    length = float(seg.sum())
    planner = config.planner
    ts = planner.sample_time
    if method == "conventional":
        t_motion = length / planner.conventional_speed
        via = 0
    else:
        rho = planner.tolerance
        rests = rest_points(pts, rho)
        robot = config.robot
        accel = np.asarray(config.servo.max_joint_accel)
        v_r = config.planner_params.rated_speed
        try:
            t_motion = rest_bound(pts, rests, robot.link_lengths, robot.elbow, accel, v_r, rho)
        except UnreachableError:  # the path's own check names the point, after this estimate
            t_motion = rest_bound(pts, rests, robot.link_lengths, robot.elbow, None, v_r, rho)
        via = int(np.ceil(seg / planner.via_spacing).sum())
    samples = t_motion / ts + config.simulation.settle_time / ts
    samples = int(min(samples, 2**62))
    return WorkEstimate(
        motion_time_s=t_motion,
        samples=samples,
        via_points=via,
        path_points=len(pts),
        memory_bytes=samples * BYTES_PER_SAMPLE,
    )


def _over(what: str, n: float, limit: int, cause: str) -> LimitError:
    return LimitError(
        f"{what} ({n:.3g}) exceed the limit simulation.max_samples = {limit:,} ({cause}); "
        "raise it with --max-samples N or [simulation] max_samples"
    )


def _check_sampling(config) -> None:
    """Refuse servo or compensator poles above the Nyquist frequency ``pi / t_s``."""
    ts = config.planner.sample_time
    nyquist = math.pi / ts
    s = config.servo
    for j, (kp, kv) in enumerate(zip(s.position_gain, s.velocity_gain, strict=True), 1):
        fastest = float(np.max(np.abs(np.roots([1.0, kv, kp * kv]))))
        if fastest > nyquist:
            raise LimitError(
                f"servo.position_gain/velocity_gain of joint {j} ({kp:g}, {kv:g} 1/s) put a "
                f"servo pole at {fastest:.3g} rad/s, above the Nyquist frequency pi / "
                f"planner.sample_time = {nyquist:.3g} rad/s: the held taught data would "
                "saturate the servo at every sample; lower the gains or the sample time"
            )
    if config.compensator.kind != "goto":
        return
    c = config.compensator
    for name, p in (
        ("compensator.regulator_poles", max(abs(complex(x)) for x in c.regulator_poles)),
        ("compensator.observer_pole", abs(c.observer_pole)),
    ):
        if p > nyquist:
            raise LimitError(
                f"{name} has a pole at {p:.3g} rad/s, above the Nyquist frequency pi / "
                f"planner.sample_time = {nyquist:.3g} rad/s: the sampled compensator cannot "
                "realise it; choose slower poles or a shorter sample time"
            )


#: The impulse response of a pole ``p`` is taken as settled after ``_SETTLE / |Re p|`` (the
#: horizon of :func:`~mk3s_control.models.frequency.impulse_l1_norm`: a tail below e^-40).
_SETTLE = 40.0


def _check_settling(config, method=None) -> None:
    """Refuse servo or compensator poles so slow that the loop cannot settle within the limit.

    With ``[planner] gain_uncertainty = g`` (the proposed method) the plan must hold on the
    box's slowest servo, ``(1 - g)`` times the gains: its poles are checked too, so a box
    that no plan within the limit covers (``g`` near 1) is refused at once.
    """
    limit_s = _max_samples(config) * config.planner.sample_time
    poles = []
    g = config.planner.gain_uncertainty
    box = (
        not isinstance(g, str) and (method or config.planner.method) == "proposed" and float(g) > 0
    )
    for table, params, scale in (
        ("servo", config.robot_params, 1.0),
        ("real_servo", config.real_robot_params, 1.0),
        ("box", config.robot_params if box else None, 1.0 - float(g) if box else 1.0),
    ):
        if params is None:
            continue
        for j, (kp, kv) in enumerate(
            zip(params.position_gain, params.velocity_gain, strict=True), 1
        ):
            kp, kv = scale * kp, scale * kv
            slow = servo_decay_rate(kp, kv)
            name = f"{table}.position_gain/velocity_gain of joint {j}"
            if table == "box":
                name = (
                    f"planner.gain_uncertainty = {float(g):g} (the box's slowest servo, joint "
                    f"{j} at Kp, Kv = {kp:.3g}, {kv:.3g} 1/s, which the plan must hold on)"
                )
            poles.append((slow, name))
    if config.compensator.kind == "goto":
        c = config.compensator
        poles.append(
            (min(abs(complex(x).real) for x in c.regulator_poles), "compensator.regulator_poles")
        )
        poles.append((abs(c.observer_pole), "compensator.observer_pole"))
    slow, name = min(poles)
    if _SETTLE / slow > limit_s:
        raise LimitError(
            f"{name} put a pole at -{slow:.3g} rad/s, whose response settles only after "
            f"{_SETTLE / slow:.3g} s (40 / |pole|), longer than simulation.max_samples x "
            f"planner.sample_time = {limit_s:.3g} s; "
            + ("lower planner.gain_uncertainty" if "gain_unc" in name else "choose faster poles")
            + " or raise --max-samples"
        )


def check_work(config: Config, method: str | None = None) -> WorkEstimate:
    """Refuse a run whose estimated size exceeds the limits (before planning).

    Parameters
    ----------
    config : Config
        The run configuration; ``[simulation] max_samples`` is the limit.
    method : {"proposed", "conventional"}, optional
        Default ``config.planner.method``.

    Returns
    -------
    WorkEstimate
        The estimate, when within the limits.

    Raises
    ------
    LimitError
        Naming the key that makes the run too large, and how to raise the
        limit.

    Warns
    -----
    LimitWarning
        When ``planner.rated_speed`` is clamped to the robot's rated speed.
    """
    _warn_clamped_speed(config)
    limit = _max_samples(config)
    n_points = len(config.path_points)
    point_limit = max(DEFAULT_MAX_PATH_POINTS, limit // _SAMPLES_PER_POINT)
    if n_points > point_limit:
        raise LimitError(
            f"path.points has {n_points} points, more than the limit {point_limit:,} (planning "
            f"takes about {PLANNING_S_PER_POINT:g} s of CPU per point: "
            f"{n_points * PLANNING_S_PER_POINT / 60:.0f} min); raise simulation.max_samples to "
            f"{_SAMPLES_PER_POINT} x the points ({_SAMPLES_PER_POINT * n_points:,}) to allow it"
        )
    _check_sampling(config)
    _check_settling(config, method)
    est = estimate_work(config, method)
    p, sim = config.planner, config.simulation
    settle = sim.settle_time / p.sample_time
    if settle > limit:
        raise _over(
            "the settling samples",
            settle,
            limit,
            f"simulation.settle_time = {sim.settle_time:g} s / planner.sample_time = "
            f"{p.sample_time:g} s",
        )
    if est.via_points > limit:
        raise _over(
            "the via points",
            est.via_points,
            limit,
            f"path length / planner.via_spacing = {p.via_spacing:g} m",
        )
    if est.samples > limit:
        method = p.method if method is None else method
        speed = (
            f"planner.conventional_speed = {p.conventional_speed:g} m/s"
            if method == "conventional"
            else f"planner.rated_speed = {p.rated_speed:g} m/s, servo.max_joint_accel"
        )
        raise _over(
            "the samples",
            est.samples,
            limit,
            f"motion time >= {est.motion_time_s:.3g} s from {speed}, at planner.sample_time = "
            f"{p.sample_time:g} s, plus simulation.settle_time",
        )
    return est


def _warn_clamped_speed(config) -> None:
    """Warn when ``planner.rated_speed`` is clamped to the robot's rated speed (constraint 6)."""
    asked, used = config.planner.rated_speed, config.planner_params.rated_speed
    if used < asked:
        warnings.warn(
            f"planner.rated_speed = {asked:g} m/s is above the robot's rated speed "
            f"{used:.6g} m/s (robot.rated_rpm / robot.gear_ratio x (L2 + L3) of "
            f"robot.link_lengths); planning at {used:.6g} m/s",
            LimitWarning,
            stacklevel=3,
        )


def check_plan_size(config: Config, trajectory: Trajectory) -> int:
    """Refuse a plan whose simulation would exceed the sample limit (after planning).

    Parameters
    ----------
    config : Config
        The run configuration.
    trajectory : Trajectory
        The plan.

    Returns
    -------
    int
        Samples of the simulation (plan plus settling).

    Raises
    ------
    LimitError
        When they exceed ``[simulation] max_samples``.
    """
    limit = _max_samples(config)
    ts = config.planner.sample_time
    n = len(trajectory) + int(config.simulation.settle_time / ts)
    if n > limit:
        raise _over(
            "the samples of the plan",
            n,
            limit,
            f"motion time {trajectory.duration:.4g} s at planner.sample_time = {ts:g} s",
        )
    return n


def check_finite_response(config: Config, loop: ClosedLoopResult) -> None:
    """Refuse a simulated run whose response overflowed (NaN or inf), naming the inputs.

    Parameters
    ----------
    config : Config
        The run configuration.
    loop : ClosedLoopResult
        The simulated run.

    Raises
    ------
    LimitError
        When the taught data, the joint response or the contour error is
        not finite: the gains, poles or limits are too extreme for float64.
    """
    r = loop.response
    for name, arr in (
        ("the taught data", loop.u),
        ("the joint angles", r.theta),
        ("the contour error", loop.contour_error),
    ):
        if not np.isfinite(arr).all():
            s, c = config.servo, config.compensator
            raise LimitError(
                f"{name} of the simulation overflowed float64 (servo.position_gain "
                f"{list(s.position_gain)}, servo.velocity_gain {list(s.velocity_gain)}, "
                f"compensator.regulator_poles {list(c.regulator_poles)}, "
                f"compensator.observer_pole {c.observer_pole:g}); use less extreme values"
            )


def check_settings(n: int, max_settings: int | None = None, what: str = "settings") -> None:
    """Refuse a sweep with more than ``max_settings`` settings, before any is made.

    Parameters
    ----------
    n : int
        Settings of the sweep (or values of one grid).
    max_settings : int, optional
        The limit; default :data:`DEFAULT_MAX_SETTINGS`.
    what : str
        What is counted, for the message.

    Raises
    ------
    LimitError
        When ``n > max_settings``.
    """
    limit = DEFAULT_MAX_SETTINGS if max_settings is None else int(max_settings)
    if n > limit:
        raise LimitError(
            f"the sweep has {n:,} {what}, more than the limit {limit:,}; "
            "raise it with --max-settings N (run_sweep(..., max_settings=N))"
        )
