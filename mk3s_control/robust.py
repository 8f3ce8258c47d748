"""Planning for a stated gain uncertainty: one plan for every servo in a box of gains.

With ``[planner] gain_uncertainty = g`` the proposed plan must hold, without
saturating eq. (4) at any instant and within the tolerance ``rho`` (7) and
the speeds (6), on every real servo whose ``Kp_j`` and ``Kv_j`` lie within
``[1 - g, 1 + g]`` times ``[servo]``'s, joint by joint and independently.
The compensator keeps the nominal model.

How the box is covered:

- **Corners.**  The joints are decoupled (eq. 4 is one servo per joint),
  so a joint's response depends on its own gains only, but the end
  effector's contour error and speed combine all three: a joint that lags
  and one that leads can bend the path more than all lagging alike.  So the
  check runs every combination of the per-joint corners, ``4^3 = 64``
  servos (:func:`gain_box`).  It simulates only the 4 distinct joint
  servos and assembles the 64 runs from their joint columns
  (:func:`joint_runs`), exactly as if each had been simulated.
- **Between the corners.**  After a plan passes on the corners,
  :func:`search_box` runs the plan on a grid of ``levels x levels`` gain
  pairs per joint (edges and interior), takes each joint's largest peak
  demand, and climbs joint by joint from the worst corner combination to the
  largest contour error over the grid's combinations.  A point that breaks
  the check is added to the servos and the plan is re-planned
  (:func:`plan_in_box`).

Measured on the chapter's experiment (inverse compensator, ``g = 0.1``):
the nominal plan's worst contour error on the box is 1.96 ``rho`` at the
mixed corner (joints 1, 2 at ``(0.9, 0.9)``, joint 3 at ``(1.1, 1.1)``),
against 1.04 ``rho`` with the same corner on all joints; the largest demand
and contour error between the corners stayed at or below the corners' (the
demand grows with ``Kp Kv`` and with ``Kv``, the lag with ``1 / Kp``, all
monotone on the box), so the search confirms the corners rather than adding
servos, but it is run on every robust plan.

When no plan covers ``g`` (the refinements of
:func:`~mk3s_control.headroom.plan_closed_loop` run out),
:func:`largest_gain_uncertainty` bisects for the largest ``g`` that can be
covered and the :class:`~mk3s_control.exceptions.PlanningError` names it.
:func:`price_table` gives the cost: motion time against ``g``.
"""

from __future__ import annotations

import contextvars
import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from . import validation as v
from .closed_loop import ClosedLoopResult, evaluate, nearest_labels
from .exceptions import ParameterError, PlanningError
from .kinematics import Arm
from .params import RobotParams

__all__ = [
    "BoxSearch",
    "PriceRow",
    "box_servo",
    "gain_box",
    "gain_uncertainty",
    "joint_runs",
    "largest_gain_uncertainty",
    "plan_in_box",
    "price_table",
    "refusal",
    "search_box",
]

#: Rounds of search-and-re-plan before a box is refused.
MAX_SEARCH_ROUNDS = 3
#: Default resolution of :func:`largest_gain_uncertainty`.
RESOLUTION = 0.01
#: The gains of :func:`price_table` by default.
PRICE_GAINS = (0.0, 0.05, 0.1, 0.15, 0.2)

_PROBING = contextvars.ContextVar("mk3s_robust_probing", default=False)


def gain_uncertainty(config) -> float | None:
    """Return ``[planner] gain_uncertainty`` as a number, None for ``"none"``.

    Parameters
    ----------
    config : Config
        The run configuration.

    Returns
    -------
    float or None
        ``g`` in ``[0, 1)``.
    """
    g = config.planner.gain_uncertainty
    return None if g == "none" else float(g)


def _check_g(g) -> float:
    g = v.real_scalar("g", g)
    if not 0.0 <= g < 1.0:
        raise ParameterError(f"g must be in [0, 1), got {g!r}")
    return g


def box_servo(robot: RobotParams, factors) -> RobotParams:
    """Return ``robot`` with each joint's gains scaled.

    Parameters
    ----------
    robot : RobotParams
        The nominal servo.
    factors : array_like, shape (3, 2)
        ``(Kp factor, Kv factor)`` per joint, positive.

    Returns
    -------
    RobotParams
        ``Kp_j = factors[j, 0] Kp_j``, ``Kv_j = factors[j, 1] Kv_j``.
    """
    f = v.finite_array("factors", factors, last_dim=2)
    if f.shape != (3, 2) or np.any(f <= 0):
        raise ParameterError(f"factors must be 3 positive (Kp, Kv) pairs, got shape {f.shape}")
    return robot.replace(
        position_gain=tuple(float(x) for x in np.asarray(robot.position_gain) * f[:, 0]),
        velocity_gain=tuple(float(x) for x in np.asarray(robot.velocity_gain) * f[:, 1]),
    )


def gain_box(robot: RobotParams, g: float) -> list:
    """Return the servos at the corners of the gain box, every joint combination.

    Parameters
    ----------
    robot : RobotParams
        The nominal servo (``[servo]``).
    g : float
        Relative half width of the box, in ``[0, 1)``.

    Returns
    -------
    list of RobotParams
        The ``4^3 = 64`` servos whose joint ``j`` has ``(Kp_j, Kv_j)`` at
        one of ``{1 - g, 1 + g}^2`` times the nominal; only the nominal
        itself for ``g = 0``.

    Notes
    -----
    Eq. (4): each joint is its own servo, so its corners are independent of
    the other joints'.

    Examples
    --------
    >>> from mk3s_control.params import RobotParams
    >>> len(gain_box(RobotParams(), 0.1))
    64
    """
    if not isinstance(robot, RobotParams):
        raise ParameterError(f"robot must be a RobotParams, got {type(robot).__name__}")
    g = _check_g(g)
    if g == 0.0:
        return [robot]
    corners = list(itertools.product((1.0 - g, 1.0 + g), repeat=2))
    return [box_servo(robot, combo) for combo in itertools.product(corners, repeat=3)]


def _joint_key(servo: RobotParams, j: int):
    return (servo.position_gain[j], servo.velocity_gain[j], servo.max_joint_accel[j])


def joint_runs(
    trajectory,
    path,
    model: RobotParams,
    servos,
    *,
    compensator: str,
    poles,
    settle_time: float,
    engine: str = "fast",
) -> tuple:
    """Run a plan on each servo, simulating each distinct joint servo once.

    Parameters
    ----------
    trajectory : Trajectory
        The plan.
    path : ObjectivePath
        The objective path.
    model : RobotParams
        The servo model the compensator inverts.
    servos : sequence of RobotParams
        The servos to run (link lengths the model's).
    compensator : {"goto", "none", "inverse", "zpetc"}
        The compensator.
    poles : CompensatorPoles
        Its poles.
    settle_time : float
        Time simulated after the plan [s].
    engine : {"fast", "control"}, default "fast"
        Simulation engine.

    Returns
    -------
    tuple of ClosedLoopResult
        One per servo, equal to ``evaluate(..., real_robot=servo)``.

    Notes
    -----
    Eq. (4) is one servo per joint: joint ``j``'s response depends only on
    its own ``(Kp_j, Kv_j, a_j)`` and taught data.  So ``m`` simulations
    (``m`` the most distinct values any joint takes) give every joint's
    response, and each servo's run is assembled from them: its end
    effector, speed and contour error (eq. 1, 2, constraint 7) are computed
    from the assembled joint angles.
    """
    servos = list(servos)
    if not servos:
        raise ParameterError("servos must not be empty")
    for s in servos:
        if not isinstance(s, RobotParams):
            raise ParameterError(f"servos must be RobotParams, got {type(s).__name__}")
    distinct = [list(dict.fromkeys(_joint_key(s, j) for s in servos)) for j in range(3)]
    m = max(len(d) for d in distinct)
    carriers = []
    for k in range(m):
        keys = [d[min(k, len(d) - 1)] for d in distinct]
        carriers.append(
            model.replace(
                position_gain=tuple(x[0] for x in keys),
                velocity_gain=tuple(x[1] for x in keys),
                max_joint_accel=tuple(x[2] for x in keys),
            )
        )
    loops = [
        evaluate(
            trajectory,
            path,
            model,
            compensator=compensator,
            poles=poles,
            real_robot=c,
            settle_time=settle_time,
            engine=engine,
        )
        for c in carriers
    ]
    index = [{key: min(k, len(d) - 1) for k, key in enumerate(d)} for d in distinct]
    out = []
    arm = Arm(model.link_lengths)
    for s in servos:
        picks = [index[j][_joint_key(s, j)] for j in range(3)]
        if len(set(picks)) == 1:
            out.append(loops[picks[0]])
            continue
        out.append(_assemble(trajectory, path, arm, [loops[k] for k in picks]))
    return tuple(out)


def _columns(arrays):
    return np.column_stack([a[:, j] for j, a in enumerate(arrays)])


def _assemble(trajectory, path, arm, loops) -> ClosedLoopResult:
    """Closed-loop run whose joint j is ``loops[j]``'s joint j."""
    base = loops[0]
    resp = base.response
    changes = {
        f.name: _columns([getattr(lp.response, f.name) for lp in loops])
        for f in dataclasses.fields(resp)
        if np.ndim(getattr(resp, f.name)) == 2
    }
    resp = dataclasses.replace(resp, **changes)
    x = arm.forward(resp.theta)
    return dataclasses.replace(
        base,
        response=resp,
        x=x,
        speed=arm.speed(resp.theta, resp.thetad),
        contour_error=path.distance(x),
        where=nearest_labels(trajectory, x),
        accel_max=np.array([lp.accel_max[j] for j, lp in enumerate(loops)]),
    )


@dataclass(frozen=True)
class BoxSearch:
    """The worst servos found on a grid of the gain box, against its corners.

    Attributes
    ----------
    g : float
        The box's relative half width.
    levels : int
        Grid points per gain and joint (``levels^2`` gain pairs per joint).
    corner_demand, worst_demand : ndarray, shape (3,)
        Largest ``|demand_j| / a_j`` per joint over the corners and over
        the whole grid.
    demand_factors : ndarray, shape (3, 2)
        ``(Kp, Kv)`` factors of each joint's worst demand.
    corner_error, worst_error : float
        Largest contour error over the 64 corner combinations and the
        largest the climb found over the grid's combinations [m].
    error_factors : ndarray, shape (3, 2)
        Gain factors of that worst contour error.
    servos : tuple of RobotParams
        The worst-demand and worst-error servos.
    """

    g: float
    levels: int
    corner_demand: np.ndarray
    worst_demand: np.ndarray
    demand_factors: np.ndarray
    corner_error: float
    worst_error: float
    error_factors: np.ndarray
    servos: tuple

    @property
    def interior_worse(self) -> bool:
        """Whether a point between the corners beat them (demand or error)."""
        return bool(
            np.any(self.worst_demand > self.corner_demand * (1 + 1e-9))
            or self.worst_error > self.corner_error * (1 + 1e-9)
        )


def search_box(
    trajectory,
    path,
    model: RobotParams,
    g: float,
    *,
    compensator: str,
    poles,
    settle_time: float,
    engine: str = "fast",
    levels: int = 5,
) -> BoxSearch:
    """Search the gain box between its corners for the worst demand and contour error.

    Parameters
    ----------
    trajectory : Trajectory
        The plan.
    path : ObjectivePath
        The objective path.
    model : RobotParams
        The nominal servo (the compensator's model).
    g : float
        Relative half width of the box, in ``[0, 1)``.
    compensator : {"goto", "none", "inverse", "zpetc"}
        The compensator.
    poles : CompensatorPoles
        Its poles.
    settle_time : float
        Time simulated after the plan [s].
    engine : {"fast", "control"}, default "fast"
        Simulation engine.
    levels : int, default 5
        Grid points per gain in ``[1 - g, 1 + g]`` (at least 2: the corners).

    Returns
    -------
    BoxSearch

    Notes
    -----
    ``levels^2`` simulations of servos with the same gains on all joints
    give every joint's response at every grid pair (eq. 4 is decoupled).
    The demand is per joint, so its maximum over the grid is exact; the
    contour error (7) couples the joints, so from the worst corner
    combination each joint in turn moves to the grid pair that raises it
    most, until no move does (a local search over the ``levels^6``
    combinations).
    """
    g = _check_g(g)
    if int(levels) != levels or levels < 2:
        raise ParameterError(f"levels must be an integer >= 2, got {levels!r}")
    levels = int(levels)
    grid = np.linspace(1.0 - g, 1.0 + g, levels)
    pairs = [(a, b) for a in grid for b in grid]
    corners = [i for i, (a, b) in enumerate(pairs) if a in grid[[0, -1]] and b in grid[[0, -1]]]
    loops = joint_runs(
        trajectory,
        path,
        model,
        [box_servo(model, [p] * 3) for p in pairs],
        compensator=compensator,
        poles=poles,
        settle_time=settle_time,
        engine=engine,
    )
    demand = np.array([lp.response.peak_demand.max(axis=0) / lp.accel_max for lp in loops])
    worst_demand_at = demand.argmax(axis=0)
    arm = Arm(model.link_lengths)
    theta = [lp.response.theta for lp in loops]

    def error(picks):
        return float(path.distance(arm.forward(_columns([theta[k] for k in picks]))).max())

    corner_errors = {c: error(c) for c in itertools.product(corners, repeat=3)}
    best = max(corner_errors, key=corner_errors.get)
    corner_error = best_error = corner_errors[best]
    best = list(best)
    for _ in range(3):
        moved = False
        for j in range(3):
            for k in range(len(pairs)):
                trial = best.copy()
                trial[j] = k
                e = error(trial)
                if e > best_error * (1 + 1e-12):
                    best, best_error, moved = trial, e, True
        if not moved:
            break
    demand_factors = np.array([pairs[k] for k in worst_demand_at])
    error_factors = np.array([pairs[k] for k in best])
    return BoxSearch(
        g=g,
        levels=levels,
        corner_demand=demand[corners].max(axis=0),
        worst_demand=demand.max(axis=0),
        demand_factors=demand_factors,
        corner_error=corner_error,
        worst_error=best_error,
        error_factors=error_factors,
        servos=(box_servo(model, demand_factors), box_servo(model, error_factors)),
    )


def plan_in_box(path, model: RobotParams, planner, limits, servos, g: float, **kwargs):
    """Plan with :func:`~mk3s_control.headroom.plan_closed_loop` until the whole box holds.

    Parameters
    ----------
    path : ObjectivePath
        The objective path.
    model : RobotParams
        The arm and the nominal servo.
    planner : PlannerParams
        The first planner settings.
    limits : AccelLimits
        The first acceleration limits.
    servos : sequence of RobotParams
        The servos to check on (the nominal first, the box's corners).
    g : float
        Relative half width of the box, in ``[0, 1)``.
    **kwargs
        The keyword arguments of
        :func:`~mk3s_control.headroom.plan_closed_loop`.

    Returns
    -------
    HeadroomPlan
        The plan, checked on ``servos`` and the worst servos the search
        found; ``search`` is set to the last :class:`BoxSearch`.

    Raises
    ------
    PlanningError
        If a check fails after the refinements, or the search still finds
        a breaking servo after :data:`MAX_SEARCH_ROUNDS` rounds.

    Notes
    -----
    The contour error of a servo off the model grows with the joint speed
    (the lag ``(1/Kp' - 1/Kp) thetad`` differs between joints and bends the
    line), which a smaller planned tolerance cannot cure.  So the error is
    refined here, not in :func:`~mk3s_control.headroom.plan_closed_loop`:
    an excess on the lines lowers the rated speed ``v_r``, one on the arcs
    the planned tolerance (and, past
    :data:`~mk3s_control.headroom.MAX_SERVO_SHARE`, the corner speed), by
    ``1 + (1 + n) (r - 1)`` at round ``n`` for a measured ratio ``r``; the
    limits refined so far are kept.  Eq. (4), constraints (5)-(7); see the
    module docstring.
    """
    from .headroom import MAX_REFINEMENTS, check_closed_loop, plan_closed_loop

    g = _check_g(g)
    servos = list(servos)
    if g == 0.0:
        return plan_closed_loop(path, model, planner, limits, servos, **kwargs)
    constraints = kwargs["constraints"]
    rho = constraints.tolerance
    target = kwargs.get("error_target") or rho
    sim = {k: kwargs[k] for k in ("compensator", "poles", "settle_time", "engine") if k in kwargs}
    inner = dict(kwargs, refine_error=False)
    for _ in range(MAX_SEARCH_ROUNDS):
        for n in range(MAX_REFINEMENTS + 1):
            res = plan_closed_loop(path, model, planner, limits, servos, **inner)
            if res.check is None or not res.check.demand_ok or res.check.error_ok:
                break
            if n == MAX_REFINEMENTS:
                raise PlanningError(
                    f"the gain box g = {g:g} still breaks its tolerance after "
                    f"{MAX_REFINEMENTS} re-plans: {'; '.join(res.check.violations())}"
                )
            planner, limits = _less_error(res, rho, target, 1.0 + n), res.limits
        if res.check is None:
            return res
        search = search_box(res.trajectory, path, model, g, **sim)
        extra = check_closed_loop(
            res.trajectory,
            path,
            model,
            search.servos,
            rated_speed=constraints.rated_speed,
            corner_speed=constraints.corner_speed_limit,
            tolerance=target,
            **sim,
        )
        if extra.ok:
            return dataclasses.replace(res, search=search)
        servos += list(search.servos)
        planner, limits = res.planner, res.limits
    raise PlanningError(
        f"the gain box g = {g:g} still breaks between its corners after "
        f"{MAX_SEARCH_ROUNDS} searches: {'; '.join(extra.violations())}"
    )


def _less_error(res, rho: float, target: float, gain: float):
    """Planner settings with lower line speed or tolerance, by the measured excess."""
    from .headroom import MAX_SERVO_SHARE

    planner = res.planner
    line = arc = 0.0
    for run in res.check.runs:
        on_arc = np.char.startswith(run.loop.where.astype(str), "corner")
        e = run.loop.contour_error
        line = max(line, float(e[~on_arc].max(initial=0.0)))
        arc = max(arc, float(e[on_arc].max(initial=0.0)))
    changes = {}
    if line > target:
        v_r = planner.rated_speed / (1.0 + gain * (line / target - 1.0))
        changes["rated_speed"] = v_r
        if planner.corner_speed != "auto":
            changes["corner_speed"] = min(planner.corner_speed, v_r)
    if arc > target:
        share = 1.0 - planner.tolerance / rho + gain * (arc / target - 1.0) * target / rho
        if share < MAX_SERVO_SHARE:
            changes["tolerance"] = rho * (1.0 - share)
        else:
            vt = planner.corner_speed_limit / (1.0 + gain * (arc / target - 1.0))
            changes["corner_speed"] = min(vt, changes.get("corner_speed", vt))
    return planner.replace(**changes)


def refusal(config, error: PlanningError) -> PlanningError:
    """Return the error to raise when no plan covers ``[planner] gain_uncertainty``.

    Parameters
    ----------
    config : Config
        The configuration whose box could not be covered.
    error : PlanningError
        Why the plan failed.

    Returns
    -------
    PlanningError
        ``error`` itself while :func:`largest_gain_uncertainty` probes;
        otherwise one naming the largest ``g`` that can be covered.
    """
    if _PROBING.get():
        return error
    g = gain_uncertainty(config)
    try:
        best = largest_gain_uncertainty(config, high=g)
    except PlanningError:
        return PlanningError(
            f"no plan covers planner.gain_uncertainty = {g:g}, not even g = 0: {error}"
        )
    return PlanningError(
        f"no plan covers planner.gain_uncertainty = {g:g} ({error}); the largest that can be "
        f"covered is {best:g} (bisection to {RESOLUTION:g}): lower planner.gain_uncertainty "
        "to it, or relax the constraints"
    )


def _covers(config, g: float) -> bool:
    from .experiment import plan_experiment

    token = _PROBING.set(True)
    try:
        plan_experiment(config.replace_key("planner.gain_uncertainty", g), "proposed")
    except PlanningError:
        return False
    finally:
        _PROBING.reset(token)
    return True


def largest_gain_uncertainty(config, *, resolution: float = RESOLUTION, high=None) -> float:
    """Return the largest gain uncertainty a plan can cover, by bisection.

    Parameters
    ----------
    config : Config
        The configuration (its own ``gain_uncertainty`` is ignored).
    resolution : float, keyword-only, default RESOLUTION
        Width of the final bracket [-], in ``(0, 1)``.
    high : float, optional
        A ``g`` known not to be coverable, in ``(0, 1)``; default: tried
        from 0.99 down.

    Returns
    -------
    float
        ``g`` (a multiple of ``resolution``, rounded down) such that the
        proposed plan for ``g`` passes its box check and the bracket's
        upper end does not (or is ``high``).

    Raises
    ------
    PlanningError
        If not even ``g = 0`` (the nominal servo) can be planned.

    Notes
    -----
    The boxes are nested, so a plan for ``g`` covers every smaller ``g``;
    the bisection assumes the planner's refinements find a plan whenever
    one exists for the larger box.  Each probe plans the whole
    configuration (:func:`~mk3s_control.experiment.plan_experiment`).
    """
    resolution = v.positive_scalar("resolution", resolution)
    if resolution >= 1.0:
        raise ParameterError(f"resolution must be in (0, 1), got {resolution!r}")
    if not _covers(config, 0.0):
        raise PlanningError("not even the nominal servo (g = 0) can be planned")
    lo = 0.0
    if high is None:
        hi = 0.99
        if _covers(config, hi):
            return hi
    else:
        hi = _check_g(high)
        if hi <= 0.0:
            raise ParameterError(f"high must be in (0, 1), got {high!r}")
    while hi - lo > resolution:
        mid = math.floor((lo + hi) / 2 / resolution) * resolution
        if mid <= lo:
            mid = lo + resolution
        if mid >= hi:
            break
        if _covers(config, mid):
            lo = mid
        else:
            hi = mid
    return round(lo, 12)


@dataclass(frozen=True)
class PriceRow:
    """The cost of one gain uncertainty.

    Attributes
    ----------
    gain_uncertainty : float
        ``g`` [-].
    covered : bool
        Whether a plan covers the box (else the other figures are ``nan``).
    motion_time_s : float
        Motion time of the robust plan [s].
    slowdown : float
        Motion time over the nominal plan's (``g = 0``) [-].
    worst_contour_error_m : float
        Largest contour error over the servos checked [m].
    worst_demand_ratio : float
        Largest ``|demand| / a_j`` over the servos checked and the joints.
    servos_checked : int
        Servos the plan was checked on.
    """

    gain_uncertainty: float
    covered: bool
    motion_time_s: float
    slowdown: float
    worst_contour_error_m: float
    worst_demand_ratio: float
    servos_checked: int


def price_table(config=None, gains=PRICE_GAINS) -> list:
    """Motion time of the robust plan against the gain uncertainty.

    Parameters
    ----------
    config : Config, optional
        Base configuration; default the chapter's experiment.
    gains : sequence of float, default PRICE_GAINS
        The values of ``g`` [-], each in ``[0, 1)``.

    Returns
    -------
    list of PriceRow
        One per ``g``, in the given order.

    Notes
    -----
    Each row plans the configuration with ``[planner] gain_uncertainty =
    g``, the proposed method (sections 3, 4; eq. 4, constraints 5-7).
    """
    from .config import Config, default_config
    from .experiment import plan_experiment

    config = default_config() if config is None else config
    if not isinstance(config, Config):
        raise ParameterError(f"config must be a Config, got {type(config).__name__}")
    gains = [_check_g(g) for g in gains]
    nominal = plan_experiment(config.replace_key("planner.gain_uncertainty", 0.0), "proposed")
    t0 = nominal.trajectory.duration
    rows = []
    for g in gains:
        token = _PROBING.set(True)
        try:
            plan = plan_experiment(config.replace_key("planner.gain_uncertainty", g), "proposed")
        except PlanningError:
            rows.append(PriceRow(g, False, math.nan, math.nan, math.nan, math.nan, 0))
            continue
        finally:
            _PROBING.reset(token)
        check = plan.check
        runs = check.runs if check is not None else ()
        rows.append(
            PriceRow(
                gain_uncertainty=g,
                covered=True,
                motion_time_s=plan.trajectory.duration,
                slowdown=plan.trajectory.duration / t0,
                worst_contour_error_m=max((r.max_contour_error for r in runs), default=math.nan),
                worst_demand_ratio=float(check.demand_ratio.max()) if runs else math.nan,
                servos_checked=len(runs),
            )
        )
    return rows
