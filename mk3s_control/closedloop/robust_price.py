"""The price of robustness: motion time against ``[planner] gain_uncertainty``.

:func:`largest_gain_uncertainty` bisects for the largest gain box a plan
can cover, and :func:`price_table` plans the configuration for several
``g`` and tabulates the motion time.  Both plan whole configurations
(:func:`~mk3s_control.closedloop.experiment.plan_experiment`), so they sit
above the experiment; :mod:`~mk3s_control.closedloop.robust` has the
bisection itself.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from mk3s_control.closedloop.experiment import plan_experiment
from mk3s_control.closedloop.gain_box import check_box
from mk3s_control.closedloop.robust import RESOLUTION, largest_coverable, probing
from mk3s_control.config import Config, default_config
from mk3s_control.exceptions import ParameterError, PlanningError

__all__ = ["PRICE_GAINS", "PriceRow", "largest_gain_uncertainty", "price_table"]

#: The gains of :func:`price_table` by default.
PRICE_GAINS = (0.0, 0.05, 0.1, 0.15, 0.2)


def _plan(config: Config) -> object:
    return plan_experiment(config, "proposed")


def largest_gain_uncertainty(
    config: Config, *, resolution: float = RESOLUTION, high: float | None = None
) -> float:
    """Return the largest gain uncertainty a proposed plan can cover, by bisection.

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
    :func:`~mk3s_control.closedloop.robust.largest_coverable` with
    :func:`~mk3s_control.closedloop.experiment.plan_experiment` (the
    proposed method, sections 3, 4; eq. 4, constraints 5-7).
    """
    if not isinstance(config, Config):
        raise ParameterError(f"config must be a Config, got {type(config).__name__}")
    return largest_coverable(config, _plan, resolution=resolution, high=high)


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


def price_table(
    config: Config | None = None, gains: Sequence[float] = PRICE_GAINS
) -> list[PriceRow]:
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
    config = default_config() if config is None else config
    if not isinstance(config, Config):
        raise ParameterError(f"config must be a Config, got {type(config).__name__}")
    gains = [check_box(g) for g in gains]
    nominal = plan_experiment(config.replace_key("planner.gain_uncertainty", 0.0), "proposed")
    t0 = nominal.trajectory.duration
    rows = []
    for g in gains:
        try:
            with probing():
                plan = plan_experiment(
                    config.replace_key("planner.gain_uncertainty", g), "proposed"
                )
        except PlanningError:
            rows.append(PriceRow(g, False, math.nan, math.nan, math.nan, math.nan, 0))
            continue
        check = plan.check
        duration = plan.trajectory.duration
        runs = check.runs if check is not None else ()
        rows.append(
            PriceRow(
                gain_uncertainty=g,
                covered=True,
                motion_time_s=duration,
                slowdown=duration / t0,
                worst_contour_error_m=max((r.max_contour_error for r in runs), default=math.nan),
                worst_demand_ratio=(
                    float(check.demand_ratio.max()) if check is not None and runs else math.nan
                ),
                servos_checked=len(runs),
            )
        )
    return rows
