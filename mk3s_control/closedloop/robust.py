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
  servos (:func:`~mk3s_control.closedloop.gain_box.gain_box`).  It simulates only the
  4 distinct joint servos and assembles the 64 runs from their joint
  columns (:func:`~mk3s_control.closedloop.gain_box.joint_runs`), exactly as if each
  had been simulated.
- **Between the corners.**  After a plan passes on the corners,
  :func:`~mk3s_control.closedloop.gain_box.search_box` runs the plan on a grid of
  ``levels x levels`` gain pairs per joint (edges and interior), takes each
  joint's largest peak demand, and climbs joint by joint from the worst
  corner combination to the largest contour error over the grid's
  combinations.  A point that breaks the check is added to the servos and
  the plan is re-planned (:func:`plan_in_box`).

Measured on the chapter's experiment (inverse compensator, ``g = 0.1``,
a 5 x 5 grid per joint): the nominal plan's worst contour error on the box
is 1.962 mm (1.96 ``rho``) at the mixed corner (joints 1, 2 at ``(Kp, Kv)
= (0.9, 0.9)``, joint 3 at ``(1.1, 1.1)``), against 1.04 ``rho`` with one
corner on all joints, so the 64 combinations are needed, not 4.  The
largest demand was at a corner, ``(1.1, 1.1)``, on every joint and plan
(it grows with ``Kp Kv`` and ``Kv``).  The contour error can peak off the
corners: on the robust ``g = 0.1`` plan the climb found 0.9956 mm with
joint 2 on an edge, ``(1.1, 1.05)``, against 0.9948 mm at the worst corner
(within ``rho``, so no re-plan); on the ``g = 0.2`` plan the corners were
the worst.  The search is therefore run on every robust plan.

When no plan covers ``g`` (the refinements of
:func:`~mk3s_control.closedloop.headroom.plan_closed_loop` run out),
:func:`largest_coverable` bisects for the largest ``g`` that can be
covered and the :class:`~mk3s_control.exceptions.PlanningError` names it.
:mod:`~mk3s_control.closedloop.robust_price` gives the cost: motion time
against ``g``.  This module plans nothing itself: the planning function is
passed in by :mod:`~mk3s_control.closedloop.experiment`, the layer above.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from mk3s_control import validation as v
from mk3s_control.closedloop.gain_box import check_box, search_box
from mk3s_control.exceptions import ParameterError, PlanningError

if TYPE_CHECKING:
    from mk3s_control.closedloop.headroom import HeadroomPlan
    from mk3s_control.config import Config
    from mk3s_control.params import RobotParams
    from mk3s_control.planner import AccelLimits, ObjectivePath, PlannerParams

__all__ = [
    "gain_uncertainty",
    "largest_coverable",
    "plan_in_box",
    "probing",
    "refusal",
]

#: Rounds of search-and-re-plan before a box is refused.
MAX_SEARCH_ROUNDS = 3
#: Bisection steps that win back the rated speed the error refinements overshot.
SPEED_STEPS = 3
#: Default resolution of :func:`largest_gain_uncertainty`.
RESOLUTION = 0.01

#: ``plan(config)``: plans a configuration, raises PlanningError if it cannot.
PlanFunction = Callable[["Config"], Any]

_PROBING = contextvars.ContextVar("mk3s_robust_probing", default=False)


def gain_uncertainty(config: Config) -> float | None:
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
    g = config.planner.gain_uncertainty  # "none" or a float, as the schema validated it
    return None if isinstance(g, str) else float(g)


def plan_in_box(
    path: ObjectivePath,
    model: RobotParams,
    planner: PlannerParams,
    limits: AccelLimits,
    servos: Sequence[RobotParams],
    g: float,
    **kwargs: Any,
) -> HeadroomPlan:
    """Plan by :func:`~mk3s_control.closedloop.headroom.plan_closed_loop` until the box holds.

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
        Relative half width of the box, in ``[0, 1)``: a validated
        ``[planner] gain_uncertainty`` (not checked again).
    **kwargs
        The keyword arguments of
        :func:`~mk3s_control.closedloop.headroom.plan_closed_loop`.

    Returns
    -------
    HeadroomPlan
        The plan, checked on ``servos`` and the worst servos the search
        found; ``search`` is set to the last :class:`~mk3s_control.closedloop.gain_box.BoxSearch`.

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
    refined here, not in :func:`~mk3s_control.closedloop.headroom.plan_closed_loop`:
    an excess on the lines lowers the rated speed ``v_r``, one on the arcs
    the planned tolerance (and, past
    :data:`~mk3s_control.closedloop.headroom.MAX_SERVO_SHARE`, the corner speed), by
    ``1 + (1 + n) (r - 1)`` at round ``n`` for a measured ratio ``r``; the
    limits refined so far are kept.  Eq. (4), constraints (5)-(7); see the
    module docstring.
    """
    from mk3s_control.closedloop.headroom import (
        MAX_REFINEMENTS,
        check_closed_loop,
        plan_closed_loop,
    )

    servos = list(servos)
    if g == 0.0:
        return plan_closed_loop(path, model, planner, limits, servos, **kwargs)
    constraints = kwargs["constraints"]
    rho = constraints.tolerance
    target = kwargs.get("error_target") or rho
    sim = {k: kwargs[k] for k in ("compensator", "poles", "settle_time", "engine") if k in kwargs}
    inner: dict[str, Any] = dict(kwargs, refine_error=False)

    def attempt(planner, limits):
        return plan_closed_loop(path, model, planner, limits, servos, **inner)

    for _ in range(MAX_SEARCH_ROUNDS):
        failed = None
        for n in range(MAX_REFINEMENTS + 1):
            res = attempt(planner, limits)
            if res.check is None or not res.check.demand_ok or res.check.error_ok:
                break
            if n == MAX_REFINEMENTS:
                raise PlanningError(
                    f"the gain box g = {g:g} still breaks its tolerance after "
                    f"{MAX_REFINEMENTS} re-plans: {'; '.join(res.check.violations())}"
                )
            failed = res.planner.rated_speed
            planner, limits = _less_error(res, rho, target, 1.0 + n), res.limits
        if res.check is None:
            return res
        if failed is not None and res.check.ok:
            res = _speed_back(res, failed, attempt)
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


def _speed_back(res, failed: float, attempt, steps: int = SPEED_STEPS):
    """Bisect the rated speed between a passing plan and a failing one (refinements overshoot)."""
    hi = failed
    for _ in range(steps):
        v_r = 0.5 * (res.planner.rated_speed + hi)
        try:
            trial = attempt(res.planner.derive(rated_speed=v_r), res.limits)
        except PlanningError:
            trial = None
        if trial is not None and trial.check is not None and trial.check.ok:
            res = trial
        else:
            hi = v_r
    return res


def _less_error(res, rho: float, target: float, gain: float):
    """Planner settings with lower line speed or tolerance, by the measured excess."""
    from mk3s_control.closedloop.headroom import MAX_SERVO_SHARE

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
    return planner.derive(**changes)


def refusal(config: Config, error: PlanningError, plan: PlanFunction) -> PlanningError:
    """Return the error to raise when no plan covers ``[planner] gain_uncertainty``.

    Parameters
    ----------
    config : Config
        The configuration whose box could not be covered.
    error : PlanningError
        Why the plan failed.
    plan : callable
        ``plan(config)`` plans a configuration with the proposed method and
        raises :class:`~mk3s_control.exceptions.PlanningError` if it cannot
        (:func:`~mk3s_control.closedloop.experiment.plan_experiment`, passed
        in by the layer above).

    Returns
    -------
    PlanningError
        ``error`` itself while :func:`largest_coverable` probes;
        otherwise one naming the largest ``g`` that can be covered.
    """
    if _PROBING.get():
        return error
    g = gain_uncertainty(config)
    try:
        best = largest_coverable(config, plan, resolution=RESOLUTION, high=g)
    except PlanningError:
        return PlanningError(
            f"the planner finds no plan that covers planner.gain_uncertainty = {g:g}, "
            f"not even g = 0: {error}"
        )
    return PlanningError(
        f"the planner finds no plan that covers planner.gain_uncertainty = {g:g} ({error}); "
        f"the largest that can be covered is {best:g} (bisection to {RESOLUTION:g}): lower "
        "planner.gain_uncertainty to it, or relax the constraints (planner.rated_speed, "
        "planner.tolerance)"
    )


def _covers(config, g: float, plan: PlanFunction) -> bool:
    token = _PROBING.set(True)
    try:
        plan(config.replace_key("planner.gain_uncertainty", g))
    except PlanningError:
        return False
    finally:
        _PROBING.reset(token)
    return True


def largest_coverable(
    config: Config,
    plan: PlanFunction,
    *,
    resolution: float = RESOLUTION,
    high: float | None = None,
) -> float:
    """Return the largest gain uncertainty a plan can cover, by bisection.

    Parameters
    ----------
    config : Config
        The configuration (its own ``gain_uncertainty`` is ignored).
    plan : callable
        ``plan(config)`` plans a configuration and raises
        :class:`~mk3s_control.exceptions.PlanningError` if it cannot.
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
    configuration with ``plan``;
    :func:`~mk3s_control.closedloop.robust_price.largest_gain_uncertainty`
    passes :func:`~mk3s_control.closedloop.experiment.plan_experiment`.
    """
    resolution = v.positive_scalar("resolution", resolution)
    if resolution >= 1.0:
        raise ParameterError(f"resolution must be in (0, 1), got {resolution!r}")
    if not _covers(config, 0.0, plan):
        raise PlanningError("not even the nominal servo (g = 0) can be planned")
    lo = 0.0
    if high is None:
        hi = 0.99
        if _covers(config, hi, plan):
            return hi
    else:
        hi = check_box(high)
        if hi <= 0.0:
            raise ParameterError(f"high must be in (0, 1), got {high!r}")
    while hi - lo > resolution:
        mid = math.floor((lo + hi) / 2 / resolution) * resolution
        if mid <= lo:
            mid = lo + resolution
        if mid >= hi:
            break
        if _covers(config, mid, plan):
            lo = mid
        else:
            hi = mid
    return round(lo, 12)


@contextlib.contextmanager
def probing() -> Iterator[None]:
    """Within this block, :func:`refusal` returns the planner's own error (no bisection).

    Yields
    ------
    None
        Used by the probes of
        :func:`~mk3s_control.closedloop.robust_price.price_table`, which
        expect refusals.
    """
    token = _PROBING.set(True)
    try:
        yield
    finally:
        _PROBING.reset(token)
