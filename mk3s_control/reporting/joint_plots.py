"""Joint-space figures: plan against servo, taught data, and the pole analysis (matplotlib).

Like :mod:`mk3s_control.reporting.plots`, every function takes results computed
elsewhere and returns a :class:`matplotlib.figure.Figure`; results come as a
dict of label to ExperimentResult with any labels, and every entry is
drawn.  Names as in the files: ``q`` the plan, ``u`` the taught data,
``theta`` the servo's angle.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.reporting.decimate import thin
from mk3s_control.reporting.plots import COLORS, labelled_results

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mk3s_control.closedloop.experiment import ExperimentResult
    from mk3s_control.closedloop.poles import PoleAnalysis

__all__ = ["plot_joint_motion", "plot_pole_analysis", "plot_taught_data"]


def _figure(size=(11.69, 8.27)):
    from matplotlib.figure import Figure

    return Figure(figsize=size, layout="constrained")


def plot_joint_motion(results: dict[str, ExperimentResult]) -> Figure:
    """Joint angles and velocities: the plan ``q`` against the simulated servo ``theta``.

    Parameters
    ----------
    results : dict of str to ExperimentResult
        Label to run (any labels, see :func:`~mk3s_control.reporting.plots.labelled_results`).

    Returns
    -------
    matplotlib.figure.Figure
        One column per joint; rows: angle [rad] (plan dashed, servo solid),
        velocity [rad/s] (likewise), and the servo's lag behind the plan
        ``theta - q`` [mrad], settling included.

    Notes
    -----
    ``q`` is the trajectory of section 3, ``theta`` the response of the
    saturating servo of eq. (4) to its taught data.
    """
    fig = _figure()
    axes = fig.subplots(3, 3, sharex=True, squeeze=False)
    for label, res, color in labelled_results(results):
        loop, traj = res.closed_loop, res.trajectory
        resp = loop.response
        n = len(traj)
        for j in range(3):
            a_ang, a_vel, a_err = axes[:, j]
            a_ang.plot(*thin(traj.t, traj.q[:, j]), color=color, lw=0.9, ls="--")
            a_ang.plot(*thin(loop.t, resp.theta[:, j]), color=color, lw=1.0, label=label)
            a_vel.plot(*thin(traj.t, traj.qd[:, j]), color=color, lw=0.9, ls="--")
            a_vel.plot(*thin(loop.t, resp.thetad[:, j]), color=color, lw=1.0)
            lag = 1e3 * (resp.theta[:, j] - loop.q[:, j])
            a_err.plot(*thin(loop.t, lag), color=color, lw=1.0)
            a_err.axvline(traj.t[n - 1], color=COLORS["plan"], lw=0.6, ls=":")
    for j in range(3):
        axes[0, j].set_title(f"joint {j + 1}")
        axes[0, j].set_ylabel(rf"$q_{j + 1}$ (dashed), $\theta_{j + 1}$ [rad]")
        axes[1, j].set_ylabel(rf"$\dot q_{j + 1}$, $\dot\theta_{j + 1}$ [rad/s]")
        axes[2, j].set_ylabel(rf"$\theta_{j + 1} - q_{j + 1}$ [mrad]")
        axes[2, j].set_xlabel("time [s]")
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="best")
    fig.suptitle(
        "Joint angles and velocities: plan q (dashed) against the simulated servo theta "
        "(solid); bottom: theta - q (dotted line: end of the plan)",
        fontsize=11,
    )
    return fig


def plot_taught_data(results: dict[str, ExperimentResult]) -> Figure:
    """Taught data ``u`` against the servo's angle ``theta``, both relative to the plan ``q``.

    Parameters
    ----------
    results : dict of str to ExperimentResult
        Label to run (any labels).

    Returns
    -------
    matplotlib.figure.Figure
        One row per joint: ``u - q`` (dotted: how far the compensator leads
        the plan) and ``theta - q`` (solid: what is left of the servo's
        lag) [mrad] against time [s].

    Notes
    -----
    Without a compensator (``kind = "none"``) ``u = q`` and ``theta - q``
    is the servo's own lag, about ``qd / Kp`` (eq. 4); the Goto compensator
    (eq. 16) makes ``u`` lead so that ``theta`` follows ``q``.
    """
    fig = _figure()
    axes = fig.subplots(3, 1, sharex=True, squeeze=False)[:, 0]
    for label, res, color in labelled_results(results):
        loop = res.closed_loop
        kind = res.config.compensator.kind
        for j, ax in enumerate(axes):
            ax.plot(
                *thin(loop.t, 1e3 * (loop.u[:, j] - loop.q[:, j])),
                color=color,
                lw=0.9,
                ls=":",
                label=f"{label}: u - q ({kind})" if j == 0 else None,
            )
            ax.plot(
                *thin(loop.t, 1e3 * (loop.response.theta[:, j] - loop.q[:, j])),
                color=color,
                lw=1.1,
                label=f"{label}: theta - q" if j == 0 else None,
            )
    for j, ax in enumerate(axes):
        ax.set_ylabel(f"joint {j + 1} [mrad]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    axes[0].legend(fontsize=8, loc="best", ncol=2)
    fig.suptitle(
        "Taught data u (dotted) against the servo's angle theta (solid), both minus the plan q",
        fontsize=11,
    )
    return fig


def plot_pole_analysis(analysis: PoleAnalysis, fig: Figure | None = None) -> Figure:
    """Draw a pole analysis: Bode plots of G, F, T, their step responses and the run's numbers.

    Parameters
    ----------
    analysis : PoleAnalysis
        From :func:`mk3s_control.closedloop.poles.analyse_poles`.
    fig : matplotlib.figure.Figure, optional
        Figure to draw into (cleared first), e.g. the one a slider redraws;
        default a new one.

    Returns
    -------
    matplotlib.figure.Figure
        Magnitude [dB] and phase [deg] of ``G``, ``F`` and ``T`` against
        frequency [rad/s]; the unit step responses of ``G`` and ``T``; and a
        text panel with the overshoot, ``||h_T||_1`` (the planner's
        acceleration headroom), the flat bandwidth, the residual lag and,
        if the analysis ran the closed loop, its contour error, saturation
        and motion time.
    """
    if fig is None:
        fig = _figure((11.69, 6.5))
    else:
        fig.clear()
    spec = fig.add_gridspec(2, 3)
    amag = fig.add_subplot(spec[0, 0])
    aph = fig.add_subplot(spec[1, 0], sharex=amag)
    astep = fig.add_subplot(spec[0, 1])
    atext = fig.add_subplot(spec[:, 2])
    aflat = fig.add_subplot(spec[1, 1])
    w = analysis.frequencies
    for name, resp, color in (
        ("G", analysis.g_response, "tab:gray"),
        ("F", analysis.f_response, "tab:green"),
        ("T", analysis.t_response, "tab:blue"),
    ):
        amag.semilogx(w, 20 * np.log10(np.abs(resp)), color=color, label=name)
        aph.semilogx(w, np.degrees(np.unwrap(np.angle(resp))), color=color)
    amag.set_ylabel("magnitude [dB]")
    amag.set_title("Bode diagram")
    amag.legend(fontsize=8)
    aph.set_ylabel("phase [deg]")
    aph.set_xlabel("frequency [rad/s]")
    for ax in (amag, aph):
        ax.grid(alpha=0.3, which="both")
    astep.plot(analysis.step_time, analysis.g_step, color="tab:gray", label="G (servo alone)")
    astep.plot(analysis.step_time, analysis.t_step, color="tab:blue", label="T = G F")
    astep.axhline(1.0, color="k", ls=":", lw=0.8)
    astep.set_xlabel("time [s]")
    astep.set_ylabel(r"$\theta$ [rad]")
    astep.set_title("unit step")
    astep.legend(fontsize=8)
    astep.grid(alpha=0.3)
    aflat.semilogx(w, 20 * np.log10(np.abs(analysis.t_response)), color="tab:blue")
    aflat.axhline(20 * np.log10(1.01), color="k", ls=":", lw=0.8)
    aflat.axhline(20 * np.log10(0.99), color="k", ls=":", lw=0.8)
    aflat.set_ylim(-1.0, 1.0)
    aflat.set_xlabel("frequency [rad/s]")
    aflat.set_ylabel("|T| [dB]")
    aflat.set_title("T within 1 % of 1 (dotted)")
    aflat.grid(alpha=0.3, which="both")
    atext.set_axis_off()
    atext.text(0.0, 1.0, "\n".join(analysis.lines()), va="top", family="monospace", fontsize=8.5)
    fig.suptitle(
        f"mu1 = mu2 = {analysis.mu:g}, gamma = {analysis.gamma:g} rad/s; "
        f"Kp = {analysis.kp:g}, Kv = {analysis.kv:g} 1/s",
        fontsize=11,
    )
    return fig
