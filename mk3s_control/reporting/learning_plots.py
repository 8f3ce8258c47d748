"""The report's page of learning over trials (matplotlib; no numerics of its own).

:func:`plot_learning` draws trial records of
:func:`mk3s_control.realarm.trials.run_trials`: the distance from the planned path,
the contour error and the tracking error against the trial, and the first
and the last trial's contour error along the path.  Matplotlib is imported
on first use, never by ``import mk3s_control``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.exceptions import ParameterError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mk3s_control.realarm.trials import TrialRecord
    from mk3s_control.trajectory import Trajectory

__all__ = ["plot_learning"]

_JOINT_COLORS = ("tab:blue", "tab:orange", "tab:green")


def plot_learning(
    records: Iterable[TrialRecord], trajectory: Trajectory, tolerance: float
) -> Figure:
    """Learning over trials: how each trial followed the plan, and where the error is.

    Parameters
    ----------
    records : sequence of TrialRecord
        From :func:`~mk3s_control.realarm.trials.run_trials`, at least one.
    trajectory : Trajectory
        The plan the trials followed (its end-effector path ``x`` gives the
        arc length).
    tolerance : float
        ``rho`` [m], drawn as a line (and ``0.1 rho`` on the deviation).

    Returns
    -------
    matplotlib.figure.Figure
        Top left: largest distance from the planned path [mm] per trial;
        top right: largest contour error [mm] per trial; bottom left:
        largest tracking error per joint [rad] per trial (log scales);
        bottom right: the first and the last trial's contour error [mm]
        against the arc length of the planned path [m] (the settle rows at
        its end).

    Raises
    ------
    ParameterError
        If ``records`` is empty.

    Notes
    -----
    The contour error is constraint (7)'s distance from the objective
    path; the planned path is the realizable trajectory of section 3.
    """
    from matplotlib.figure import Figure

    records = list(records)
    if not records:
        raise ParameterError("records must hold at least one trial")
    fig = Figure(figsize=(11.69, 8.27), layout="constrained")
    (ax_d, ax_c), (ax_t, ax_s) = fig.subplots(2, 2)
    trial = [r.trial for r in records]
    m = [r.metrics for r in records]
    rho_mm = 1e3 * tolerance
    sat = [r.trial for r in records if r.metrics.saturated]
    for ax, values, title, lines in (
        (
            ax_d,
            [1e3 * x.max_path_deviation_m for x in m],
            "distance from the planned path",
            ((0.1 * rho_mm, ":", f"0.1 rho = {0.1 * rho_mm:g} mm"),),
        ),
        (
            ax_c,
            [1e3 * x.max_contour_error_m for x in m],
            "contour error (distance from the objective path)",
            ((rho_mm, "--", f"rho = {rho_mm:g} mm"),),
        ),
    ):
        ax.semilogy(trial, values, "o-", color="tab:blue", label="max over the trial")
        if sat:
            ax.semilogy(
                sat,
                [values[trial.index(k)] for k in sat],
                "x",
                color="tab:red",
                ms=10,
                label="saturated a joint",
            )
        for y, ls, label in lines:
            ax.axhline(y, color="k", ls=ls, lw=1.0, label=label)
        ax.set_title(title)
        ax.set_ylabel("[mm]")
    for j in range(3):
        ax_t.semilogy(
            trial,
            [x.max_tracking_error_rad[j] for x in m],
            "o-",
            color=_JOINT_COLORS[j],
            label=f"joint {j + 1}",
        )
    ax_t.set_title("tracking error |q - theta|")
    ax_t.set_ylabel("max over the trial [rad]")
    for ax in (ax_d, ax_c, ax_t):
        ax.set_xlabel("trial")
        ax.set_xticks(trial if len(trial) <= 12 else trial[:: max(1, len(trial) // 12)])
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    x = np.asarray(trajectory.x)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))])
    for rec, color in ((records[0], "tab:red"), (records[-1], "tab:blue")):
        err = rec.contour_error
        arc = np.concatenate([s, np.full(max(len(err) - len(s), 0), s[-1])])[: len(err)]
        ax_s.semilogy(
            arc,
            1e3 * np.maximum(err, 1e-7),
            color=color,
            lw=0.9,
            label=f"trial {rec.trial}: max {1e3 * err.max():.3f} mm",
        )
    ax_s.axhline(rho_mm, color="k", ls="--", lw=1.0, label=f"rho = {rho_mm:g} mm")
    ax_s.set_ylim(1e-4, None)
    ax_s.set_title("contour error along the path, first and last trial")
    ax_s.set_xlabel("arc length of the planned path [m]")
    ax_s.set_ylabel("[mm]")
    ax_s.grid(alpha=0.3, which="both")
    ax_s.legend(fontsize=8, loc="lower right")
    fig.suptitle(
        f"Learning over trials: {len(records)} trials on the real servo ([real_servo]), "
        "learned on the model ([servo])",
        fontsize=12,
    )
    return fig
