"""Metrics of a closed-loop run: motion time, contour error, saturation, speed.

Keys of :meth:`Metrics.to_dict` carry their units (``max_contour_error_m``,
``motion_time_s``); ratios and fractions are dimensionless.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.exceptions import ParameterError
from mk3s_control.models.kinematics import Arm
from mk3s_control.params import built
from mk3s_control.runs import true_runs

if TYPE_CHECKING:
    from mk3s_control.closedloop.loop import ClosedLoopResult
    from mk3s_control.planner import ConstraintReport, ObjectivePath, ProposedPlan

__all__ = [
    "Interval",
    "Metrics",
    "PlanMark",
    "SUMMARY_ROWS",
    "compute_metrics",
    "path_stop_points",
    "plan_marks",
    "summary_table",
    "true_runs",
    "vertex_misses",
]


@dataclass(frozen=True)
class Interval:
    """A time interval where a condition holds for one joint.

    Attributes
    ----------
    name : str
        Mark in time order, e.g. ``"S1"`` (saturation) or ``"N1"`` (plan at limit).
    joint : int
        Joint number, 1..3.
    start_s, end_s : float
        First and last sample time of the run [s].
    """

    name: str
    joint: int
    start_s: float
    end_s: float


@dataclass(frozen=True)
class Metrics:
    """Figures of merit of one closed-loop run (all SI, units in the names).

    Attributes
    ----------
    motion_time_s : float
        Duration of the planned trajectory [s].
    max_contour_error_m, rms_contour_error_m : float
        Largest and RMS distance of the end effector from the objective
        path over the whole run, settling included [m].
    max_accel_over_limit : tuple of 3 float
        ``max |thetadd_j| / thetadd_j^max`` of the response per joint (at
        most 1: the servo saturates).
    max_demand_over_limit : tuple of 3 float
        ``max |Kv (Kp (u - theta) - thetad)| / thetadd_j^max`` over every
        sample interval (both ends and the extremum between): above 1 means
        the joint saturated.
    saturated_fraction : tuple of 3 float
        Fraction of the motion time each joint is saturated.
    max_line_speed_m_per_s, max_corner_speed_m_per_s : float
        Largest end-effector speed while the end effector is on a line or
        on an arc of the plan (nearest planned point,
        :attr:`~mk3s_control.closedloop.loop.ClosedLoopResult.where`) [m/s] (``nan`` if
        never).
    max_speed_m_per_s : float
        Largest end-effector speed [m/s].
    final_error_m : float
        Distance of the end effector from the path's last point at the end
        of the run [m].
    saturation_intervals : tuple of Interval
        Runs of saturation, marked S1, S2, ... in time order.
    vertex_misses_m : tuple of float
        Distance from each interior point of the objective path (each
        corner's vertex) to the planned path [m] (:func:`vertex_misses` on
        the planned samples): 0 at a stop point, ``|BR|`` at a rounded
        corner.
    max_vertex_miss_m : float
        The largest of them [m] (0 for a path without corners).
    stop_point_count : int
        Interior points of the objective path at which the plan comes to
        rest (reversals and sharp corners, issue 20; 0 for the conventional
        planner, which runs through its corners).
    stop_points : tuple of int
        Their indices into the objective path's points, increasing
        (:func:`path_stop_points`).
    """

    motion_time_s: float
    max_contour_error_m: float
    rms_contour_error_m: float
    max_accel_over_limit: tuple
    max_demand_over_limit: tuple
    saturated_fraction: tuple
    max_line_speed_m_per_s: float
    max_corner_speed_m_per_s: float
    max_speed_m_per_s: float
    final_error_m: float
    saturation_intervals: tuple
    vertex_misses_m: tuple = ()
    max_vertex_miss_m: float = 0.0
    stop_point_count: int = 0
    stop_points: tuple = ()

    def __repr__(self) -> str:
        from mk3s_control.display import short_repr

        fields = {f: getattr(self, f) for f in self.__dataclass_fields__}
        fields["saturation_intervals"] = f"<{len(self.saturation_intervals)} intervals>"
        del fields["vertex_misses_m"]  # the largest says what matters; the list is long
        del fields["stop_points"]  # the count is shown, when there are any
        if not self.stop_point_count:
            del fields["stop_point_count"]
        return short_repr("Metrics", fields)

    def _repr_html_(self) -> str:
        from mk3s_control.display import html_table

        return html_table(
            ("figure of merit", "value"),
            [(label, fn(self)) for label, fn in SUMMARY_ROWS],
            caption=f"Metrics ({len(self.saturation_intervals)} saturation intervals)",
        )

    def to_dict(self) -> dict:
        """Return the metrics as plain JSON-serialisable Python types."""
        d = asdict(self)
        d["saturation_intervals"] = [asdict(i) for i in self.saturation_intervals]
        for key, val in d.items():
            if isinstance(val, tuple):
                d[key] = list(val)
            elif isinstance(val, float) and not np.isfinite(val):
                d[key] = None
        return d


def _intervals(t, masks, prefix) -> tuple:
    runs = []
    for j in range(masks.shape[1]):
        for a, b in true_runs(masks[:, j]):
            runs.append((float(t[a]), float(t[b - 1]), j + 1))
    runs.sort()
    return tuple(
        Interval(name=f"{prefix}{k + 1}", joint=j, start_s=s, end_s=e)
        for k, (s, e, j) in enumerate(runs)
    )


def _max_or_nan(values) -> float:
    return float(values.max()) if values.size else float("nan")


def vertex_misses(x: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Distance from each vertex to the polyline through sampled positions [m].

    Parameters
    ----------
    x : ndarray, shape (n, 3)
        Positions along a path, in order [m] (the planned samples), ``n >= 1``.
    vertices : ndarray, shape (k, 3)
        The points to measure [m].

    Returns
    -------
    ndarray, shape (k,)
        For each vertex, the distance to the chords of ``x`` on both sides
        of its nearest sample.

    Notes
    -----
    The nearest sample is found with a k-d tree (``O((n + k) log n)``); a
    chord elsewhere can be nearer only by less than the half chord, a
    sample's travel (0.01 mm at 0.02 m/s and 1 ms).  The whole path
    counts: a vertex that another stroke passes over is drawn (the
    planner's own value,
    :attr:`~mk3s_control.planner.ProposedPlan.vertex_misses`, is its
    corner's alone, so it can be larger).
    """
    from scipy.spatial import cKDTree

    x = np.asarray(x, dtype=float)
    vertices = np.asarray(vertices, dtype=float).reshape(-1, 3)
    if vertices.shape[0] == 0:
        return np.zeros(0)
    # an unbalanced tree builds in half the time (ordered samples split well at midpoints)
    dist, idx = cKDTree(x, balanced_tree=False).query(vertices)
    best = np.asarray(dist, dtype=float)
    n = x.shape[0]
    for lo in (np.maximum(idx - 1, 0), idx):
        hi = np.minimum(lo + 1, n - 1)
        a, ab = x[lo], x[hi] - x[lo]
        den = np.einsum("ij,ij->i", ab, ab)
        with np.errstate(invalid="ignore", divide="ignore"):
            lam = np.where(den > 0, np.einsum("ij,ij->i", vertices - a, ab) / den, 0.0)
        foot = a + np.clip(lam, 0.0, 1.0)[:, None] * ab
        best = np.minimum(best, np.linalg.norm(vertices - foot, axis=1))
    return best


def path_stop_points(plan: ProposedPlan) -> tuple[int, ...]:
    """Return the indices into the objective path of a proposed plan's stop points.

    Parameters
    ----------
    plan : ProposedPlan
        From :func:`~mk3s_control.planner.build_proposed_plan`.

    Returns
    -------
    tuple of int
        Increasing indices into ``plan.problem.path.points`` of the interior
        points at which the plan comes to rest.

    Notes
    -----
    :attr:`~mk3s_control.planner.ProposedPlan.stops` index the plan's own
    points, the path's without its collinear interior points (exact copies,
    in order); each is matched to the path's point it copies, the first
    one after the previous match.
    """
    kept = np.asarray(plan.points)
    pts = np.asarray(plan.problem.path.points)
    if kept.shape == pts.shape and np.array_equal(kept, pts):
        return tuple(int(k) for k in plan.stops)
    rows = [tuple(p) for p in pts.tolist()]
    index, j = [], 0
    for p in (tuple(p) for p in kept.tolist()):
        while rows[j] != p:
            j += 1
        index.append(j)
        j += 1
    return tuple(index[k] for k in plan.stops)


def compute_metrics(
    result: ClosedLoopResult, path: ObjectivePath, stop_points: tuple[int, ...] = ()
) -> Metrics:
    """Compute the metrics of a closed-loop run.

    Parameters
    ----------
    result : ClosedLoopResult
        Output of :func:`~mk3s_control.closedloop.loop.evaluate`.
    path : ObjectivePath
        The objective path (for the final error).
    stop_points : tuple of int, default ()
        Indices into ``path.points`` at which the plan rests
        (:func:`path_stop_points`).

    Returns
    -------
    Metrics

    Raises
    ------
    ParameterError
        If ``result`` is not a closed-loop result.

    Notes
    -----
    Constraints (5)-(7) of section 2.3 measured on the robot's response:
    (5) through the saturation figures, (6) through the speeds, (7)
    through the contour error.
    """
    from mk3s_control.closedloop.loop import ClosedLoopResult

    if not isinstance(result, ClosedLoopResult):
        raise ParameterError(f"result must be a ClosedLoopResult, got {type(result).__name__}")
    resp = result.response
    n_plan = result.planned_samples
    amax = result.accel_max
    err = result.contour_error
    labels = result.where.astype(str)  # where the robot is, not where the plan is
    is_corner = np.char.startswith(labels, "corner")
    is_line = np.char.startswith(labels, "line")
    planned = built(Arm, link_lengths=path.link_lengths).forward(result.q[:n_plan])
    misses = vertex_misses(planned, np.asarray(path.points)[1:-1])
    return Metrics(
        motion_time_s=float((n_plan - 1) * result.sample_time),
        max_contour_error_m=float(err.max()),
        rms_contour_error_m=float(np.sqrt(np.mean(err**2))),
        max_accel_over_limit=tuple(float(x) for x in np.abs(resp.thetadd).max(axis=0) / amax),
        max_demand_over_limit=tuple(float(x) for x in resp.peak_demand.max(axis=0) / amax),
        saturated_fraction=tuple(float(x) for x in resp.saturated[:n_plan].mean(axis=0)),
        max_line_speed_m_per_s=_max_or_nan(result.speed[is_line]),
        max_corner_speed_m_per_s=_max_or_nan(result.speed[is_corner]),
        max_speed_m_per_s=float(result.speed.max()),
        final_error_m=float(np.linalg.norm(result.x[-1] - path.points[-1])),
        saturation_intervals=_intervals(result.t, resp.saturated, "S"),
        vertex_misses_m=tuple(float(m) for m in misses),
        max_vertex_miss_m=_max_or_nan(misses) if misses.size else 0.0,
        stop_point_count=len(stop_points),
        stop_points=tuple(int(k) for k in stop_points),
    )


@dataclass(frozen=True)
class PlanMark:
    """One piece of the plan in which a joint runs at its acceleration limit (Fig. 6's N marks).

    Attributes
    ----------
    name : str
        ``"N1"``, ``"N2"``, ... in time order.
    segment : str
        The piece, e.g. ``"line1/forward"``.
    joint : int
        The joint at its limit for the longest time in the piece, 1..3.
    sign : int
        +1 accelerating, -1 decelerating (that joint's sign).
    start_s, end_s : float
        First and last at-limit sample of the piece [s].
    """

    name: str
    segment: str
    joint: int
    sign: int
    start_s: float
    end_s: float


def plan_marks(report: ConstraintReport) -> tuple[PlanMark, ...]:
    """Group a plan's at-limit intervals by piece, one mark per piece.

    Parameters
    ----------
    report : ConstraintReport
        From :func:`~mk3s_control.planner.check_constraints`.

    Returns
    -------
    tuple of PlanMark
        In time order.  The chapter's claim (arrows N1-N6 of Fig. 6) is that
        every forward and reverse piece has one.
    """
    pieces: dict[str, list] = {}
    for iv in report.at_limit:
        pieces.setdefault(iv.label, []).append(iv)
    marks = []
    for label, ivs in pieces.items():
        share: dict[tuple, float] = {}
        for iv in ivs:
            key = (iv.joint, iv.sign)
            share[key] = share.get(key, 0.0) + (iv.t_end - iv.t_start)
        joint, sign = max(share, key=share.__getitem__)
        marks.append((min(i.t_start for i in ivs), max(i.t_end for i in ivs), label, joint, sign))
    marks.sort()
    return tuple(
        PlanMark(name=f"N{k + 1}", segment=lab, joint=j, sign=sg, start_s=a, end_s=b)
        for k, (a, b, lab, j, sg) in enumerate(marks)
    )


def _fmt_nan(x, fmt):
    return "-" if np.isnan(x) else fmt.format(x)


#: Rows of the summary table: label with units, and how to format a Metrics value.
SUMMARY_ROWS = (
    ("motion time [s]", lambda m: f"{m.motion_time_s:.3f}"),
    ("max contour error [mm]", lambda m: f"{1e3 * m.max_contour_error_m:.3f}"),
    ("RMS contour error [mm]", lambda m: f"{1e3 * m.rms_contour_error_m:.3f}"),
    (
        "saturated time j1/j2/j3 [%]",
        lambda m: "/".join(f"{100 * x:.1f}" for x in m.saturated_fraction),
    ),
    ("max accel demand / limit", lambda m: "/".join(f"{x:.2f}" for x in m.max_demand_over_limit)),
    ("max speed on lines [m/s]", lambda m: _fmt_nan(m.max_line_speed_m_per_s, "{:.4f}")),
    ("max speed at corners [m/s]", lambda m: _fmt_nan(m.max_corner_speed_m_per_s, "{:.4f}")),
    ("final error [mm]", lambda m: f"{1e3 * m.final_error_m:.4f}"),
    ("max vertex miss [mm]", lambda m: f"{1e3 * m.max_vertex_miss_m:.3f}"),
    ("stop points", lambda m: f"{m.stop_point_count}"),
)


def summary_table(metrics_by_name: dict) -> list[str]:
    """Format metrics side by side, one line per figure of merit.

    Parameters
    ----------
    metrics_by_name : dict of str to Metrics
        Column name (e.g. the method) to its metrics, in column order.

    Returns
    -------
    list of str
        Header line, then one line per row of :data:`SUMMARY_ROWS`; columns
        right-aligned to their widest cell.
    """
    names = list(metrics_by_name)
    cells = [[fn(metrics_by_name[n]) for n in names] for _, fn in SUMMARY_ROWS]
    w0 = max(len(label) for label, _ in SUMMARY_ROWS)
    widths = [max(len(n), *(len(row[i]) for row in cells)) for i, n in enumerate(names)]
    out = [" " * w0 + "".join(f"  {n:>{w}}" for n, w in zip(names, widths, strict=True))]
    for (label, _), row in zip(SUMMARY_ROWS, cells, strict=True):
        out.append(
            f"{label:<{w0}}" + "".join(f"  {c:>{w}}" for c, w in zip(row, widths, strict=True))
        )
    return out
