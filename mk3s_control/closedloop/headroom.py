"""Closed-loop-aware planning: limits the servo chain allows, checked by simulation.

A plan that meets constraint (5) exactly can still saturate eq. (4): the
servo that executes it demands more than the plan's acceleration.  Two
causes are physical:

* **The hold ripple.**  The taught data is held over each sample, so within
  a sample the servo's demand ``Kv (Kp (u - theta) - thetad)`` drifts by
  about ``Kp Kv |thetad| t_s`` while the joint moves on; the servo's own
  dynamics centre it, so the demand exceeds the plan's acceleration by
  about ``Kp Kv |thetad| t_s / 2`` (0.062 rad/s^2, 8.6 % of the limit, for
  the chapter's joint 3 at 0.55 rad/s) and by a factor ``1 + Kv t_s / 2``
  on the acceleration itself.  Only a shorter ``t_s`` reduces it.
* **The chain's overshoot.**  The compensated servo ``T = G F`` of the Goto
  compensator (eq. 16) overshoots an acceleration step by 10.6 % with the
  chapter's poles (the uncompensated servo by 16 %), so its demand reaches
  ``||h||_1`` (the L1 norm of the chain's impulse response, 1.212) times the
  plan's acceleration after every switch (Young's inequality bounds it by
  that).  Limited-jerk switches barely help: ``T``'s zero at -31 rad/s and
  double pole at -60 rad/s are slow, and a 30 ms ramp still leaves 9.4 %.
  The model inverse (``compensator.kind = "inverse"``) has ``T = 1``.

So ``accel_headroom = "auto"`` plans each joint against the derated,
speed-dependent limit (:func:`headroom_limits`)

    ``a_j(|thetad_j|) = (1 - delta) (a_j - Kp_j Kv_j t_s / 2 |thetad_j|)
    / (h_j (1 + Kv_j t_s / 2))``

with ``h_j`` the chain's L1 norm (1 for the model inverses), taken as the
worst over the servos the plan must run on, and ``delta = 1e-3``: a joint
near rest loses almost nothing, a fast joint the ripple it causes, and a
joint off its limit nothing at all.  The model is first order in ``t_s``;
the guarantee is the simulation: :func:`check_closed_loop` runs the plan
through each servo (the nominal model, or e.g. the corners of a gain box)
and measures the demand at both ends of every sample and at its extremum
between them (no saturation at any instant), the contour error against
``rho`` (7), and the speed against ``v_r`` and ``v_t`` (6, by the robot's
position).  :func:`plan_closed_loop` re-plans on a failed check with the
limits (and, with ``speed_headroom = "auto"``, the planned speeds; with
"auto" headroom or error budget, the planned tolerance) lowered by the
measured excess, more each time, at most :data:`MAX_REFINEMENTS` times;
then it refuses with a message that names what to change.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.closedloop.loop import ClosedLoopResult
from mk3s_control.closedloop.metrics import path_stop_points
from mk3s_control.exceptions import LimitError, PlanningError
from mk3s_control.params import CompensatorPoles, RobotParams, built
from mk3s_control.planner import AccelLimits, ObjectivePath, PlannerParams, build_proposed_plan
from mk3s_control.slack import SIM_RTOL, within

if TYPE_CHECKING:
    from mk3s_control.config import Config
    from mk3s_control.planner.proposed import ProposedPlan
    from mk3s_control.trajectory import Trajectory

#: Debug lines (``mk3s-control -vv``): one per closed-loop check.
_log = logging.getLogger(__name__)

__all__ = [
    "DELTA",
    "MAX_REFINEMENTS",
    "UNFOLLOWED_SPEED_GAIN",
    "UNFOLLOWED_SPEED_SHARE",
    "ServoCheck",
    "ClosedLoopCheck",
    "HeadroomPlan",
    "accel_headroom",
    "chain_l1_norm",
    "clear_cache",
    "headroom_limits",
    "check_closed_loop",
    "plan_closed_loop",
    "sample_plan",
]

#: Relative margin of the "auto" limits on top of the demand model.
DELTA = 1e-3
#: Re-plans after a failed closed-loop check before refusing.
MAX_REFINEMENTS = 8


def accel_headroom(config: Config) -> np.ndarray:
    """Factor per joint by which the proposed planner divides the acceleration limits.

    Parameters
    ----------
    config : Config
        Uses ``[planner] accel_headroom``, the servo gains, the compensator
        kind and its poles.

    Returns
    -------
    ndarray, shape (3,)
        ``||h_j||_1`` for ``"auto"`` (the servo chain's overshoot factor,
        :func:`chain_l1_norm`: 1 for the model
        inverses, 1.212 for Goto's eq. 16 with the chapter's poles), ones for
        ``"none"``, the given number otherwise; always ``>= 1``.

    Notes
    -----
    "auto" derates further for the hold ripple, with the joint speed
    (:func:`~mk3s_control.closedloop.experiment.planning_limits`).  See the
    module docstring; eq. (4), (5), (16).
    """
    mode = config.planner.accel_headroom
    if mode == "none":
        return np.ones(3)
    if mode != "auto":
        return np.full(3, float(mode))
    model = config.robot_params
    return chain_l1_norm(model, model, config.compensator.kind, config.poles)


@lru_cache(maxsize=256)
def _chain_l1(kp, kv, real_kp, real_kv, kind, poles):
    from mk3s_control.models.compensator import tracking_tf
    from mk3s_control.models.frequency import impulse_l1_norm
    from mk3s_control.models.servo import servo_tf

    if kind in ("inverse", "zpetc"):
        if (kp, kv) == (real_kp, real_kv):
            return 1.0  # the servo follows the plan itself: T = 1 in continuous time
        # G_real / G_model = d (1 + ((Kv_m - Kv_r) s + w_m^2 - w_r^2) / (s^2 + Kv_r s + w_r^2))
        import control

        d = (real_kp * real_kv) / (kp * kv)
        w_m, w_r = kp * kv, real_kp * real_kv
        rest = control.tf([d * (kv - real_kv), d * (w_m - w_r)], [1.0, real_kv, w_r])
        return abs(d) + impulse_l1_norm(rest)
    if kind == "goto":
        if (kp, kv) == (real_kp, real_kv):
            return impulse_l1_norm(tracking_tf(kp, kv, poles.mu1, poles.mu2, poles.gamma))
        from mk3s_control.models.compensator import goto_compensator

        f = goto_compensator(kp, kv, poles.mu1, poles.mu2, poles.gamma)
        return impulse_l1_norm(servo_tf(real_kp, real_kv) * f)
    return impulse_l1_norm(servo_tf(real_kp, real_kv))


def clear_cache() -> None:
    """Forget the chains' L1 norms computed so far (for timing a cold start)."""
    _chain_l1.cache_clear()


def chain_l1_norm(
    model: RobotParams, servo: RobotParams, kind: str, poles: CompensatorPoles
) -> np.ndarray:
    """L1 norm of each joint's chain from the plan's acceleration to the servo's, shape (3,).

    Parameters
    ----------
    model : RobotParams
        The servo model the compensator inverts (gains ``Kp, Kv``).
    servo : RobotParams
        The servo that runs (its gains).
    kind : {"goto", "none", "inverse", "zpetc"}
        The compensator.
    poles : CompensatorPoles
        The Goto compensator's poles.

    Returns
    -------
    ndarray, shape (3,)
        ``||h_j||_1`` of ``G_real F`` (goto), ``G_real`` (none) or
        ``G_real / G_model`` (the model inverses; 1 when the servo is the
        model), at least 1.

    Notes
    -----
    Young's inequality: the servo's acceleration is at most ``||h||_1``
    times the largest planned acceleration.  Eq. (4), (16).
    """
    out = [
        max(1.0, _chain_l1(float(kp), float(kv), float(rp), float(rv), kind, poles))
        for kp, kv, rp, rv in zip(
            model.position_gain,
            model.velocity_gain,
            servo.position_gain,
            servo.velocity_gain,
            strict=True,
        )
    ]
    return np.array(out)


def headroom_limits(
    model: RobotParams,
    servos: Sequence[RobotParams],
    kind: str,
    poles: CompensatorPoles,
    sample_time: float,
    delta: float = DELTA,
) -> AccelLimits:
    """Return the derated, speed-dependent limits of ``accel_headroom = "auto"``.

    Parameters
    ----------
    model : RobotParams
        The servo model (gains the compensator inverts) and the limits
        ``a_j`` of constraint (5).
    servos : sequence of RobotParams
        The servos the plan must run on (at least the model).
    kind : {"goto", "none", "inverse", "zpetc"}
        The compensator.
    poles : CompensatorPoles
        The Goto compensator's poles.
    sample_time : float
        ``t_s`` [s].
    delta : float, default DELTA
        Relative margin [-].

    Returns
    -------
    AccelLimits
        ``scale_j = (1 - delta) / max_servo(h_j (1 + Kv_j t_s / 2))``,
        ``speed_coef_j = max_servo(Kp_j Kv_j t_s / 2)`` [1/s].

    Notes
    -----
    See the module docstring.  Each servo's demand is at most
    ``h_j (1 + Kv_j t_s/2) |qdd_j| + Kp_j Kv_j t_s/2 |qd_j|`` to first order
    in ``t_s``, so the limit keeps it below ``a_j``.  Eq. (4), (5), (16).
    """
    scale = np.ones(3)
    coef = np.zeros(3)
    for servo in servos:
        kv = np.asarray(servo.velocity_gain)
        kp = np.asarray(servo.position_gain)
        h = chain_l1_norm(model, servo, kind, poles) * (1.0 + 0.5 * kv * sample_time)
        scale = np.minimum(scale, (1.0 - delta) / h)
        coef = np.maximum(coef, 0.5 * kp * kv * sample_time)
    # new values computed from a validated model: built without checking them again
    return built(
        AccelLimits,
        accel_max=model.max_joint_accel,
        scale=tuple(float(x) for x in scale),
        speed_coef=tuple(float(x) for x in coef),
    )


@dataclass(frozen=True, eq=False)
class ServoCheck:
    """One servo's run of a plan, against constraints (5)-(7).

    Attributes
    ----------
    servo : RobotParams
        The servo that ran.
    demand_ratio : ndarray, shape (3,)
        Largest ``|demand_j| / a_j`` over the run, at both ends of every
        sample and at the extremum between (above 1: saturation).
    max_line_speed, max_arc_speed : float
        Largest end-effector speed off and on the arcs (by the nearest
        planned point, :attr:`~mk3s_control.closedloop.loop.ClosedLoopResult.where`)
        [m/s]; ``nan`` without arcs.
    max_contour_error : float
        Largest distance from the objective path [m].
    loop : ClosedLoopResult
        The run itself.
    """

    servo: RobotParams
    demand_ratio: np.ndarray
    max_line_speed: float
    max_arc_speed: float
    max_contour_error: float
    loop: ClosedLoopResult = field(repr=False)

    @classmethod
    def of(cls, servo: RobotParams, loop: ClosedLoopResult) -> ServoCheck:
        """Measure a closed-loop run.

        Parameters
        ----------
        servo : RobotParams
            The servo that ran.
        loop : ClosedLoopResult
            Its run (:func:`~mk3s_control.closedloop.loop.evaluate`).

        Returns
        -------
        ServoCheck
        """
        on_arc = np.char.startswith(loop.where.astype(str), "corner")
        speed = loop.speed
        return cls(
            servo,
            loop.response.peak_demand.max(axis=0) / loop.accel_max,
            float(speed[~on_arc].max()) if (~on_arc).any() else math.nan,
            float(speed[on_arc].max()) if on_arc.any() else math.nan,
            float(loop.contour_error.max()),
            loop,
        )


@dataclass(frozen=True, eq=False)
class ClosedLoopCheck:
    """A plan run on several servos, against constraints (5)-(7) on the robot.

    Attributes
    ----------
    runs : tuple of ServoCheck
        One per servo, the nominal model first.
    rated_speed, corner_speed : float
        ``v_r`` and ``v_t`` of constraint (6) [m/s].
    tolerance : float
        ``rho`` of constraint (7) [m].
    """

    runs: tuple
    rated_speed: float
    corner_speed: float
    tolerance: float

    @property
    def demand_ratio(self) -> np.ndarray:
        """Worst ``demand / limit`` per joint over the servos, shape (3,)."""
        return np.max([r.demand_ratio for r in self.runs], axis=0)

    @property
    def line_speed_ratio(self) -> float:
        """Worst line speed over ``v_r``."""
        return float(np.nanmax([r.max_line_speed for r in self.runs])) / self.rated_speed

    @property
    def arc_speed_ratio(self) -> float:
        """Worst arc speed over ``v_t`` (0 without arcs)."""
        vals = [r.max_arc_speed for r in self.runs if not math.isnan(r.max_arc_speed)]
        return max(vals) / self.corner_speed if vals else 0.0

    @property
    def error_ratio(self) -> float:
        """Worst contour error over ``rho``."""
        return max(r.max_contour_error for r in self.runs) / self.tolerance

    @property
    def demand_ok(self) -> bool:
        """No servo saturates at any instant (within :data:`~mk3s_control.slack.SIM_RTOL`)."""
        return within(self.demand_ratio, 1.0, SIM_RTOL)

    @property
    def speed_ok(self) -> bool:
        """Constraint (6) holds on every servo's run (within ``SIM_RTOL``)."""
        return within([self.line_speed_ratio, self.arc_speed_ratio], 1.0, SIM_RTOL)

    @property
    def error_ok(self) -> bool:
        """Constraint (7) holds on every servo's run (within ``SIM_RTOL``)."""
        return within(self.error_ratio, 1.0, SIM_RTOL)

    @property
    def ok(self) -> bool:
        """All three hold."""
        return self.demand_ok and self.speed_ok and self.error_ok

    def violations(self) -> list:
        """One phrase per broken constraint, with how far (empty when :attr:`ok`)."""
        out = []
        for j, r in enumerate(self.demand_ratio):
            if not within(r, 1.0, SIM_RTOL):
                out.append(f"joint {j + 1} demands {r:.4g} times its acceleration limit")
        if not within(self.line_speed_ratio, 1.0, SIM_RTOL):
            out.append(f"the line speed reaches {self.line_speed_ratio:.6g} v_r")
        if not within(self.arc_speed_ratio, 1.0, SIM_RTOL):
            out.append(f"the arc speed reaches {self.arc_speed_ratio:.6g} v_t")
        if not within(self.error_ratio, 1.0, SIM_RTOL):
            out.append(f"the contour error reaches {self.error_ratio:.6g} rho")
        return out


def check_closed_loop(
    trajectory: Trajectory,
    path: ObjectivePath,
    model: RobotParams,
    servos: Sequence[RobotParams],
    *,
    compensator: str,
    poles: CompensatorPoles,
    rated_speed: float,
    corner_speed: float,
    tolerance: float,
    settle_time: float,
    engine: str = "fast",
) -> ClosedLoopCheck:
    """Run a plan through each servo and check constraints (5)-(7) on the robot.

    Parameters
    ----------
    trajectory : Trajectory
        The plan.
    path : ObjectivePath
        The objective path (constraint 7).
    model : RobotParams
        The servo model the compensator inverts.
    servos : sequence of RobotParams
        The servos to run it on (e.g. ``[model]``, or the corners of a gain
        box); their link lengths must be the model's.
    compensator : {"goto", "none", "inverse", "zpetc"}
        The compensator.
    poles : CompensatorPoles
        Its poles.
    rated_speed, corner_speed : float
        ``v_r``, ``v_t`` of constraint (6) [m/s].
    tolerance : float
        ``rho`` of constraint (7) [m].
    settle_time : float
        Time simulated after the plan [s].
    engine : {"fast", "control"}, default "fast"
        Simulation engine.

    Returns
    -------
    ClosedLoopCheck

    Notes
    -----
    Each run starts the arm at the plan's start at rest; the demand is taken
    at both ends of every held sample and at its extremum between
    (:attr:`~mk3s_control.closedloop.simulate.ServoResponse.peak_demand`).  Each
    distinct joint servo is simulated once (eq. 4 is decoupled;
    :func:`~mk3s_control.closedloop.gain_box.joint_runs`).  Eq. (4), constraints (5)-(7).
    """
    from mk3s_control.closedloop.gain_box import joint_runs

    servos = list(servos)
    loops = joint_runs(
        trajectory,
        path,
        model,
        servos,
        compensator=compensator,
        poles=poles,
        settle_time=settle_time,
        engine=engine,
    )
    runs = tuple(ServoCheck.of(servo, loop) for servo, loop in zip(servos, loops, strict=True))
    return ClosedLoopCheck(runs, float(rated_speed), float(corner_speed), float(tolerance))


@dataclass(frozen=True, eq=False)
class HeadroomPlan:
    """A plan that passed its closed-loop check (or needed none).

    Attributes
    ----------
    trajectory : Trajectory
        The plan.
    limits : AccelLimits
        The acceleration limits it was planned to.
    planner : PlannerParams
        The planner settings it was planned with (rated and corner speeds,
        tolerance, after the refinements).
    check : ClosedLoopCheck or None
        The check it passed; None where nothing was to be checked.
    refinements : int
        Re-plans that were needed.
    search : BoxSearch or None
        The search between a gain box's corners
        (:func:`~mk3s_control.closedloop.robust.plan_in_box`); None without one.
    fallbacks : tuple of str
        The plan's via-point runs cut where they would have left the tube
        (:attr:`~mk3s_control.planner.proposed.ProposedPlan.fallbacks`).
    stop_points : tuple of int
        Indices into the path's points at which the plan rests
        (:func:`~mk3s_control.closedloop.metrics.path_stop_points`).
    """

    trajectory: object
    limits: AccelLimits
    planner: PlannerParams
    check: ClosedLoopCheck | None
    refinements: int
    search: object = None
    fallbacks: tuple = ()
    stop_points: tuple = ()


def sample_plan(
    plan: ProposedPlan, max_samples: int | None, settle_time: float = 0.0
) -> Trajectory:
    """Sample a plan, refusing it first if it has more samples than the run allows.

    The work estimate made before planning
    (:func:`~mk3s_control.closedloop.limits.estimate_work`) is a lower bound
    on the motion time (it sees the stop points it is sure of, each a rest,
    issue 20, but not the planned speeds); this check sees the planned
    motion time, before the arrays are built.

    Parameters
    ----------
    plan : ProposedPlan
        The plan (:func:`~mk3s_control.planner.build_proposed_plan`).
    max_samples : int or None
        Most samples of the plan and its ``settle_time`` (None: no limit).
    settle_time : float, default 0.0
        Time simulated after the plan [s].

    Returns
    -------
    Trajectory
        ``plan.sample()``.

    Raises
    ------
    LimitError
        One line naming ``simulation.max_samples``, before any sampling.
    """
    if max_samples is not None:
        ts = plan.problem.planner.sample_time
        n = (plan.duration + settle_time) / ts
        if n > max_samples:
            raise LimitError(
                f"the plan's samples ({n:.3g}: motion time {plan.duration:.4g} s with its stop "
                f"points, plus the settling, at {ts:g} s) exceed the limit "
                f"simulation.max_samples = {int(max_samples):,}; raise it with --max-samples N "
                "or [simulation] max_samples"
            )
    return plan.sample()


def plan_closed_loop(
    path: ObjectivePath,
    model: RobotParams,
    planner: PlannerParams,
    limits: AccelLimits,
    servos: Sequence[RobotParams],
    *,
    compensator: str,
    poles: CompensatorPoles,
    constraints: PlannerParams,
    refine_accel: bool,
    refine_speed: bool,
    refine_error: bool,
    error_target: float | None = None,
    settle_time: float = 0.5,
    engine: str = "fast",
    progress: Callable[[int, int], None] | None = None,
    max_samples: int | None = None,
) -> HeadroomPlan:
    """Plan, check on the servos, and re-plan with lower limits until the check holds.

    Parameters
    ----------
    path : ObjectivePath
        The objective path.
    model : RobotParams
        The arm and the servo model.
    planner : PlannerParams
        The first planner settings (the planned tolerance may be below
        ``rho``).
    limits : AccelLimits
        The first acceleration limits (:func:`headroom_limits` for "auto").
    servos : sequence of RobotParams
        The servos the plan must run on, the nominal model first.
    compensator : {"goto", "none", "inverse", "zpetc"}
        The compensator.
    poles : CompensatorPoles
        Its poles.
    constraints : PlannerParams
        The constraints to check against: ``v_r``, ``v_t`` and ``rho``.
    refine_accel, refine_speed, refine_error : bool
        Which of (5), (6), (7) to check and refine: the limits, the planned
        speeds, the planned tolerance.
    error_target : float, optional
        Contour error to stay within [m]; default ``rho``.
    settle_time : float, default 0.5
        Time simulated after the plan [s].
    engine : {"fast", "control"}, default "fast"
        Simulation engine.
    progress : callable, optional
        ``progress(done, total)`` after each line of each (re-)plan
        (:func:`~mk3s_control.planner.build_proposed_plan`).
    max_samples : int, optional
        Most samples a plan may have (with ``settle_time``'s): a longer plan
        is refused before it is sampled (:func:`sample_plan`).

    Returns
    -------
    HeadroomPlan
        A plan whose check holds for the refined constraints; with
        ``refine_accel`` off, a plan whose servo saturates is returned as it
        is (its speed and error cannot be refined).

    Raises
    ------
    PlanningError
        If the checks still fail after :data:`MAX_REFINEMENTS` re-plans, or
        the servo alone needs the whole tolerance, or a speed does not
        follow its plan (Notes); the message names what broke and what to
        change.

    Notes
    -----
    Refinement ``n`` divides the failing joint's scale (and raises its
    speed coefficient) by ``1 + (1 + n) (r - 1)`` for a measured ratio
    ``r``, likewise the planned speeds, and lowers the planned tolerance by
    ``(1 + n)`` times the measured excess: each step overshoots the measured
    excess a little more, so the loop ends (see the module docstring).  A
    speed that still fails with its planned bound below
    :data:`UNFOLLOWED_SPEED_SHARE` of the constraint, after a lowering that
    removed less than :data:`UNFOLLOWED_SPEED_GAIN` of its excess, is
    refused: the robot runs at more than twice its plan there and a lower
    plan no longer governs it, so lowering on would only lengthen the
    motion (a Goto run of a path that comes back near an earlier corner:
    2.996 then 2.994 ``v_t`` with the plan at 0.33 ``v_t``).
    """
    rho = constraints.tolerance
    target = rho if error_target is None else float(error_target)
    v_r, v_t = constraints.rated_speed, constraints.corner_speed_limit
    checking = refine_accel or refine_speed or refine_error
    before = None  # the check whose speeds the last speed re-plan lowered
    for n in range(MAX_REFINEMENTS + 1):
        plan = build_proposed_plan(path, model, planner, limits, progress=progress)
        traj, fallbacks = sample_plan(plan, max_samples, settle_time), plan.fallbacks
        kept = {"fallbacks": fallbacks, "stop_points": path_stop_points(plan)}
        if not checking:
            return HeadroomPlan(traj, limits, planner, None, 0, **kept)
        check = check_closed_loop(
            traj,
            path,
            model,
            servos,
            compensator=compensator,
            poles=poles,
            rated_speed=v_r,
            corner_speed=v_t,
            tolerance=target,
            settle_time=settle_time,
            engine=engine,
        )
        failed = (
            (refine_accel and not check.demand_ok)
            or (refine_speed and not check.speed_ok)
            or (refine_error and not check.error_ok)
        )
        _log.debug(
            "closed-loop check %d: %.3f s planned, demand/limit %s, line and arc speed/limit "
            "%.6f %.6f, error/target %.4f%s",
            n,
            traj.duration,
            " ".join(f"{r:.4f}" for r in check.demand_ratio),
            check.line_speed_ratio,
            check.arc_speed_ratio,
            check.error_ratio,
            ": re-plan" if failed and n < MAX_REFINEMENTS else "",
        )
        # a plan that saturates by choice (accel_headroom not "auto") is what was asked
        # for: a saturated servo's speed and error say nothing about the planned ones
        if not failed or (not refine_accel and not check.demand_ok):
            return HeadroomPlan(traj, limits, planner, check, n, **kept)
        if n == MAX_REFINEMENTS:
            break
        gain = 1.0 + n
        if refine_accel and not check.demand_ok:
            factor = 1.0 + gain * np.maximum(check.demand_ratio - 1.0, 0.0)
            limits = limits.derive(
                scale=tuple(np.asarray(limits.scale) / factor),
                speed_coef=tuple(np.asarray(limits.speed_coef) * factor),
            )
        if refine_speed and not check.speed_ok:
            _refuse_unfollowed_speed(check, before, planner, v_r, v_t)
            planner, before = _slower(planner, check, gain), check
        if refine_error and not check.error_ok:
            share = 1.0 - planner.tolerance / rho + gain * (check.error_ratio - 1.0) * target / rho
            if share >= MAX_SERVO_SHARE:
                raise PlanningError(
                    f"the servo's tracking error leaves no room for the path: it needs "
                    f"{share:.0%} of the tolerance rho = {rho:g} m (simulated error "
                    f"{check.error_ratio * target:.3g} m); raise planner.tolerance"
                    + _LAGS_LESS.get(compensator, "")
                )
            planner = planner.derive(tolerance=rho * (1.0 - share))
    raise PlanningError(_refusal(check, limits, model, planner))


#: Largest share of rho the servo may take before the path has no room left.
MAX_SERVO_SHARE = 0.9
#: Advice on a servo chain that lags less, by compensator; none where none is known to
#: lag less (the model inverse has T = 1; ZPETC's error is a gain, not a lag).
_LAGS_LESS = {
    "goto": ', or use a servo chain that lags less (compensator.kind = "inverse", or faster '
    "Goto poles)",
    "none": ', or compensate the servo\'s lag (compensator.kind = "inverse")',
}


#: A speed check that still fails once its planned bound is below this share of the
#: constraint, and whose excess the last lowering shrank by less than
#: :data:`UNFOLLOWED_SPEED_GAIN` of itself, is refused (:func:`plan_closed_loop`).
UNFOLLOWED_SPEED_SHARE = 0.5
#: See :data:`UNFOLLOWED_SPEED_SHARE`.
UNFOLLOWED_SPEED_GAIN = 0.01


def _refuse_unfollowed_speed(
    check: ClosedLoopCheck,
    before: ClosedLoopCheck | None,
    planner: PlannerParams,
    v_r: float,
    v_t: float,
) -> None:
    """Refuse where lowering the planned speed has stopped governing the measured one."""
    if before is None:
        return
    cases = [
        ("lines", check.line_speed_ratio, before.line_speed_ratio, planner.rated_speed / v_r),
        ("arcs", check.arc_speed_ratio, before.arc_speed_ratio, planner.corner_speed_limit / v_t),
    ]
    for where, ratio, last, planned in cases:
        if within(ratio, 1.0, SIM_RTOL) or planned >= UNFOLLOWED_SPEED_SHARE:
            continue
        if ratio - 1.0 > (1.0 - UNFOLLOWED_SPEED_GAIN) * (last - 1.0):
            raise PlanningError(
                f"the end effector's speed on the {where} stays at {ratio:.4g} times its bound "
                f"(it was {last:.4g}) although the plan's is down to {planned:.3g} times it: the "
                "robot does not follow the planned speed there (a sample is on the piece of its "
                "nearest planned point, so a path that comes back close to an earlier corner, or "
                "a servo that trails its plan, reads the speed of another piece); use a chain "
                'that stays on its plan (compensator.kind = "inverse"), or set '
                'planner.speed_headroom = "none" to plan without the speed check'
            )


def _slower(planner: PlannerParams, check: ClosedLoopCheck, gain: float) -> PlannerParams:
    changes = {}
    if not within(check.line_speed_ratio, 1.0, SIM_RTOL):
        changes["rated_speed"] = planner.rated_speed / (1.0 + gain * (check.line_speed_ratio - 1))
    if not within(check.arc_speed_ratio, 1.0, SIM_RTOL):
        vt = planner.corner_speed_limit / (1.0 + gain * (check.arc_speed_ratio - 1.0))
        changes["corner_speed"] = vt
    rated = changes.get("rated_speed", planner.rated_speed)
    if planner.corner_speed != "auto" or "corner_speed" in changes:
        changes["corner_speed"] = min(changes.get("corner_speed", planner.corner_speed), rated)
    return planner.derive(**changes)


def _refusal(check: ClosedLoopCheck, limits: AccelLimits, model: RobotParams, planner) -> str:
    """One line: what still breaks, and what to change."""
    hints = []
    if not check.demand_ok:
        ripple = np.asarray(limits.speed_coef) / np.asarray(model.max_joint_accel)
        hints.append(
            "lower planner.sample_time (the hold ripple Kp Kv t_s/2 takes "
            f"{100 * ripple.max():.3g} % of the limit per rad/s of joint speed at "
            f"t_s = {planner.sample_time:g} s) or set planner.accel_headroom to a number"
        )
    if not check.speed_ok:
        hints.append('set planner.speed_headroom = "none"')
    if not check.error_ok:
        hints.append("raise planner.tolerance or planner.error_budget")
    return (
        f"the closed loop still breaks its limits after {MAX_REFINEMENTS} re-plans: "
        f"{'; '.join(check.violations())}: {'; '.join(hints)}"
    )
