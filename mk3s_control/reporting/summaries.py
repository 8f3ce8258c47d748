"""Per-corner and per-saturation tables of a run, measured from its results (no plotting).

The report's tables (:mod:`mk3s_control.reporting.report`) and anyone who wants the
numbers in Python read them here: :func:`corner_rows` (angle, arc radius,
planned speed and largest contour error at each corner of the path) and
:func:`saturation_rows` (each saturation interval S1, S2, ... with its peak
acceleration demand).  Everything is measured on the plan and the
simulated response, nothing is quoted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from mk3s_control.closedloop.experiment import ExperimentResult

__all__ = ["CornerRow", "SaturationRow", "corner_rows", "saturation_rows"]

#: Half width of the neighbourhood of a corner, in units of the tolerance rho (the corner zooms
#: of :func:`~mk3s_control.reporting.plots.plot_corner_zooms` draw 3 x 8 rho around it).
CORNER_WINDOW_RHO = 24.0


@dataclass(frozen=True)
class CornerRow:
    """One corner of the objective path, as planned and as run.

    Attributes
    ----------
    corner : int
        Corner number, 1 for the path's second point.
    point : tuple of 3 float
        The corner point ``B`` [m].
    angle_rad : float
        Interior angle ``beta`` of the objective lines at ``B`` [rad] (section 3.2).
    radius_m : float
        Radius of the planned arc [m], measured on the plan's samples
        labelled ``corner<k>`` (circle through the first, middle and last);
        ``nan`` for a plan without an arc there (the conventional planner's
        sharp corner).
    speed_m_per_s : float
        Planned end-effector speed [m/s]: the mean over the arc's samples,
        or at the planned sample nearest to ``B`` without an arc.
    max_error_m : float
        Largest contour error of the simulated end effector near ``B`` [m]:
        over the samples within ``24 rho`` of ``B`` that are nearer to ``B``
        than to any other corner (``nan`` if none).
    """

    corner: int
    point: tuple
    angle_rad: float
    radius_m: float
    speed_m_per_s: float
    max_error_m: float


@dataclass(frozen=True)
class SaturationRow:
    """One saturation interval of a run.

    Attributes
    ----------
    name : str
        ``"S1"``, ``"S2"``, ... in time order (as Fig. 6 marks them).
    joint : int
        Joint number, 1..3.
    start_s, end_s : float
        First and last sample of the interval [s].
    peak_demand_over_limit : float
        Largest ``|Kv (Kp (u - theta) - thetad)| / thetadd_max`` of the
        joint over the interval, at both ends of each sample interval (> 1).
    sign : int
        +1 if the joint saturates at ``+thetadd_max`` at that peak, -1 at
        ``-thetadd_max``.
    """

    name: str
    joint: int
    start_s: float
    end_s: float
    peak_demand_over_limit: float
    sign: int


def _circle_radius(p0, p1, p2) -> float:
    a, b, c = np.linalg.norm(p1 - p0), np.linalg.norm(p2 - p1), np.linalg.norm(p2 - p0)
    area2 = np.linalg.norm(np.cross(p1 - p0, p2 - p0))
    return float(a * b * c / (2 * area2)) if area2 > 0 else float("nan")


def corner_rows(result: ExperimentResult) -> list[CornerRow]:
    """Measure every corner of a run: angle, planned radius and speed, largest error.

    Parameters
    ----------
    result : ExperimentResult
        A run (:func:`~mk3s_control.closedloop.experiment.run_experiment`).

    Returns
    -------
    list of CornerRow
        One per interior point of the objective path, in path order.

    Notes
    -----
    Section 3.2 (the arcs of the proposed planner) and constraint (7) (the
    contour error).
    """
    pts = result.path.points
    traj, loop = result.trajectory, result.closed_loop
    corners = pts[1:-1]
    if corners.shape[0] == 0:
        return []
    rho = result.config.planner.tolerance
    dist = np.linalg.norm(loop.x[:, None, :] - corners[None, :, :], axis=2)
    nearest = np.argmin(dist, axis=1)
    arcs = {lab: (a, b) for lab, a, b in traj.segments() if lab.startswith("corner")}
    rows = []
    for k, (b_pt, beta) in enumerate(zip(corners, result.path.corner_angles, strict=True)):
        span = arcs.get(f"corner{k + 1}")
        if span is not None and span[1] - span[0] >= 3:
            a, b = span
            mid = a + (b - a) // 2
            radius = _circle_radius(traj.x[a], traj.x[mid], traj.x[b - 1])
            speed = float(np.mean(traj.speed[a:b]))
        else:
            radius = float("nan")
            speed = float(traj.speed[np.argmin(np.linalg.norm(traj.x - b_pt, axis=1))])
        sel = (nearest == k) & (dist[:, k] <= CORNER_WINDOW_RHO * rho)
        err = float(loop.contour_error[sel].max()) if sel.any() else float("nan")
        rows.append(
            CornerRow(
                corner=k + 1,
                point=tuple(float(c) for c in b_pt),
                angle_rad=float(beta),
                radius_m=radius,
                speed_m_per_s=speed,
                max_error_m=err,
            )
        )
    return rows


def saturation_rows(result: ExperimentResult) -> list[SaturationRow]:
    """List the saturation intervals of a run with their peak demand.

    Parameters
    ----------
    result : ExperimentResult
        A run.

    Returns
    -------
    list of SaturationRow
        One per :attr:`Metrics.saturation_intervals` entry, in time order.

    Notes
    -----
    Eq. (4): the joint saturates where the demand exceeds its limit.
    """
    loop = result.closed_loop
    resp = loop.response
    t = loop.t
    rows = []
    for iv in result.metrics.saturation_intervals:
        j = iv.joint - 1
        sel = (t >= iv.start_s) & (t <= iv.end_s)
        both = np.concatenate([resp.demand[sel, j], resp.demand_end[sel, j]])
        k = int(np.argmax(np.abs(both)))
        rows.append(
            SaturationRow(
                name=iv.name,
                joint=iv.joint,
                start_s=iv.start_s,
                end_s=iv.end_s,
                peak_demand_over_limit=float(abs(both[k]) / loop.accel_max[j]),
                sign=1 if both[k] > 0 else -1,
            )
        )
    return rows
