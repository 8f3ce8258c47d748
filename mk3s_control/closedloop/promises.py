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

if TYPE_CHECKING:
    from mk3s_control.closedloop.experiment import ExperimentResult

__all__ = ["SLACK", "promise_violations"]

#: Relative floating-point slack of the checks.
SLACK = 1e-9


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
    and (7) of the chapter, on the simulated response, with a relative
    slack of :data:`SLACK`.
    """
    if result.method != "proposed":
        return ()
    m = result.metrics
    p = result.config.planner
    out = []
    rho = p.tolerance
    if m.max_contour_error_m > rho * (1 + SLACK):
        out.append(
            f"max contour error {1e3 * m.max_contour_error_m:.4g} mm > tolerance "
            f"{1e3 * rho:g} mm (x{m.max_contour_error_m / rho:.3g})"
        )
    demand = max(m.max_demand_over_limit)
    if demand > 1 + SLACK or max(m.saturated_fraction) > 0:
        joints = [
            f"j{j}"
            for j, (d, f) in enumerate(
                zip(m.max_demand_over_limit, m.saturated_fraction, strict=True), 1
            )
            if d > 1 + SLACK or f > 0
        ]
        out.append(
            f"joints {'/'.join(joints)} saturate (demand up to {demand:.3g} x the limit, "
            f"{100 * max(m.saturated_fraction):.3g} % of the time)"
        )
    v_r = result.config.planner_params.rated_speed  # clamped to the robot's rated speed
    line = m.max_line_speed_m_per_s
    if not math.isnan(line) and line > v_r * (1 + SLACK):
        out.append(f"line speed {line:.5g} m/s > v_r {v_r:g} m/s")
    corner = m.max_corner_speed_m_per_s
    v_t = p.corner_speed
    if not isinstance(v_t, str) and not math.isnan(corner) and corner > v_t * (1 + SLACK):
        out.append(f"corner speed {corner:.5g} m/s > v_t {v_t:g} m/s")
    return tuple(out)
