"""The proposed method's promises, checked at the end of every simulated run.

The proposed planner (section 3) promises a motion within the tolerance
``rho`` (7), without saturation of eq. (4) (the point of constraint 5) and
within the speed limits (6): ``v_r`` on the lines, ``v_t`` on the arcs.  A
plan respects them by construction, but the closed loop may not: slow
compensator poles (``regulator_poles = [-1, -60]``: 13.9 mm against 1 mm),
model error in ``[real_servo]``, an acceleration headroom of ``"none"``.
:func:`promise_violations` compares the simulated run with the promises;
``mk3s-control simulate`` prints one warning line naming what broke and by
how much, and writes ``within_constraints`` and ``constraint_violations``
into ``metrics.json``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from mk3s_control.slack import PLAN_RTOL, SIM_RTOL, within

if TYPE_CHECKING:
    from mk3s_control.closedloop.experiment import ExperimentResult

__all__ = ["promise_violations", "vertex_warnings"]


def promise_violations(result: ExperimentResult) -> tuple[str, ...]:
    """Return what a simulated run broke of the proposed method's promises.

    Parameters
    ----------
    result : ExperimentResult
        A run of :func:`~mk3s_control.closedloop.experiment.run_experiment`.

    Returns
    -------
    tuple of str
        One short phrase per broken promise with its size, e.g.
        ``"max contour error 13.9 mm > tolerance 1 mm"``; empty when all
        hold.  The conventional method makes no promises: always empty.

    Notes
    -----
    Constraints (5) (as saturation of eq. 4: demand over the limit), (6)
    and (7) of the chapter, on the simulated response, each kept within the
    simulation's slack :data:`~mk3s_control.slack.SIM_RTOL` (1e-6 relative):
    a demand of ``1 + 5e-7`` times the limit is the integration's error, not
    a saturation, though the simulated servo clipped it.  An excess is
    printed to the digits that show it above its bound (never
    ``"0.02 m/s > v_t 0.02 m/s"``).
    """
    if result.method != "proposed":
        return ()
    m = result.metrics
    p = result.config.planner
    out = []
    rho = p.tolerance
    error = m.max_contour_error_m
    if not within(error, rho, SIM_RTOL):
        out.append(
            f"max contour error {_above(1e3 * error, 1e3 * rho, 4)} mm > tolerance "
            f"{1e3 * rho:g} mm (x{_above(error / rho, 1.0, 3)})"
        )
    demand = max(m.max_demand_over_limit)
    if not within(demand, 1.0, SIM_RTOL):
        joints = [
            f"j{j}"
            for j, d in enumerate(m.max_demand_over_limit, 1)
            if not within(d, 1.0, SIM_RTOL)
        ]
        out.append(
            f"joints {'/'.join(joints)} saturate (demand up to {_above(demand, 1.0, 3)} x the "
            f"limit, {100 * max(m.saturated_fraction):.3g} % of the time)"
        )
    v_r = result.config.planner_params.rated_speed  # clamped to the robot's rated speed
    line = m.max_line_speed_m_per_s
    if not math.isnan(line) and not within(line, v_r, SIM_RTOL):
        out.append(f"line speed {_above(line, v_r, 5)} m/s > v_r {v_r:g} m/s")
    corner = m.max_corner_speed_m_per_s
    v_t = p.corner_speed
    if not isinstance(v_t, str) and not math.isnan(corner) and not within(corner, v_t, SIM_RTOL):
        out.append(f"corner speed {_above(corner, v_t, 5)} m/s > v_t {v_t:g} m/s")
    if p.corner_criterion == "vertex":
        out.extend(_missed(m.vertex_misses_m, rho, "tolerance", 1.0))
    return tuple(out)


def vertex_warnings(result: ExperimentResult) -> tuple[str, ...]:
    """Return the vertices a proposed run in ``"path"`` mode misses by far (shortened strokes).

    Parameters
    ----------
    result : ExperimentResult
        A run of :func:`~mk3s_control.closedloop.experiment.run_experiment`.

    Returns
    -------
    tuple of str
        E.g. ``("vertex 2 missed by 9.81 mm > 2.5 x tolerance 1 mm",)``: the
        corners whose planned path passes farther than
        :data:`~mk3s_control.planner.corners.STOP_MISS` ``rho`` from their
        vertex (the planner makes such corners stop points, so a miss this
        large is a stroke shortened by something else); empty in
        ``"vertex"`` mode (a miss there breaks a promise:
        :func:`promise_violations`) and for the conventional method.

    Notes
    -----
    Constraint (7) holds at such a corner (the arc is inside the tube);
    what is lost is the stroke's tip.  The misses are
    :attr:`~mk3s_control.closedloop.metrics.Metrics.vertex_misses_m`,
    planned quantities kept within :data:`~mk3s_control.slack.PLAN_RTOL`.
    """
    from mk3s_control.planner.corners import STOP_MISS

    p = result.config.planner
    if result.method != "proposed" or p.corner_criterion != "path":
        return ()
    return tuple(
        _missed(
            result.metrics.vertex_misses_m, p.tolerance, f"{STOP_MISS:g} x tolerance", STOP_MISS
        )
    )


def _missed(misses, rho: float, name: str, factor: float) -> list[str]:
    """One phrase for the vertices missed by more than ``factor rho``, the worst named."""
    bound = factor * rho
    over = [k for k, miss in enumerate(misses, 1) if not within(miss, bound, PLAN_RTOL)]
    if not over:
        return []
    worst = max(over, key=lambda k: misses[k - 1])
    more = f" (and {len(over) - 1} more)" if len(over) > 1 else ""
    return [
        f"vertex {worst} missed by {_above(1e3 * misses[worst - 1], 1e3 * bound, 3)} mm > "
        f"{name} {1e3 * rho:g} mm{more}"
    ]


def _above(value: float, bound: float, digits: int) -> str:
    """``value`` to ``digits`` significant digits, more if needed to print it above ``bound``.

    Past the slack a value is at least ``1e-6`` relative above its bound: 8 digits show it.
    """
    for n in range(digits, 9):
        text = f"{value:.{n}g}"
        if float(text) > bound:
            return text
    return text
