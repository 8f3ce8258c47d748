"""Figures of the chapter and of the compensator (matplotlib; no numerics of its own).

Every function takes results computed elsewhere (:mod:`mk3s_control.closedloop.experiment`)
and returns a :class:`matplotlib.figure.Figure`; nothing is shown or saved
here.  Matplotlib is imported on first use, never by ``import mk3s_control``.
Results come as a dict of label to ExperimentResult: ``{"proposed": ...,
"conventional": ...}`` as the report has them, or any labels
(``{"mu=-120": ..., "mu=-60": ...}``); every entry is drawn, none is dropped.
Colours: objective path black, conventional red, proposed blue, plan grey,
other labels from :data:`PALETTE` in the order given.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from mk3s_control.closedloop.metrics import plan_marks
from mk3s_control.reporting.decimate import thin

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mk3s_control.closedloop.experiment import ExperimentResult
    from mk3s_control.closedloop.model_error import RobustnessRow
    from mk3s_control.closedloop.robust_price import PriceRow
    from mk3s_control.planner.path import ObjectivePath

__all__ = [
    "COLORS",
    "PALETTE",
    "labelled_results",
    "plot_fig6",
    "plot_fig7",
    "plot_corner_zooms",
    "plot_contour_error",
    "plot_compensator",
    "plot_robustness",
    "plot_price",
]

COLORS = {"objective": "black", "conventional": "tab:red", "proposed": "tab:blue", "plan": "0.55"}
#: Colours of labels other than the two methods, in order.
PALETTE = (
    "tab:green",
    "tab:purple",
    "tab:orange",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
    "tab:blue",
    "tab:red",
    "tab:gray",
)
_A4_LANDSCAPE = (11.69, 8.27)


def _figure(size: tuple[float, float] = _A4_LANDSCAPE) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=size, layout="constrained")


def labelled_results(
    results: Mapping[str, ExperimentResult],
) -> list[tuple[str, ExperimentResult, str]]:
    """Order labelled results for drawing and give each a colour.

    Parameters
    ----------
    results : dict of str to ExperimentResult
        Label to run; any labels, at least one entry.

    Returns
    -------
    list of (str, ExperimentResult, str)
        ``(label, result, colour)`` for every entry: ``"conventional"``
        before ``"proposed"`` (so the proposed run is drawn on top), other
        labels in the order given, coloured from :data:`PALETTE`.

    Raises
    ------
    ParameterError
        If ``results`` is empty, not a dict, or holds something that is not
        a run (no ``closed_loop``).
    """
    from mk3s_control.exceptions import ParameterError

    if not isinstance(results, dict) or not results:
        raise ParameterError("results must be a non-empty dict of label to ExperimentResult")
    for label, res in results.items():
        if not hasattr(res, "closed_loop") or not hasattr(res, "trajectory"):
            raise ParameterError(
                f"results[{label!r}] must be an ExperimentResult, got {type(res).__name__}"
            )
    known = [m for m in ("conventional", "proposed") if m in results]
    others = [k for k in results if k not in known]
    out = [(m, results[m], COLORS[m]) for m in known]
    out += [(k, results[k], PALETTE[i % len(PALETTE)]) for i, k in enumerate(others)]
    return out


def _same_points(a: ObjectivePath, b: ObjectivePath) -> bool:
    return a.points.shape == b.points.shape and bool(np.all(a.points == b.points))


def plot_fig6(results: Mapping[str, ExperimentResult]) -> Figure:
    """Reproduce Fig. 6: end-effector speed and joint accelerations against time.

    Parameters
    ----------
    results : dict of str to ExperimentResult
        Label to run, e.g. ``{"conventional": ..., "proposed": ...}``; any
        labels (see :func:`labelled_results`).

    Returns
    -------
    matplotlib.figure.Figure
        One column per result; rows: speed [m/s], then ``thetadd_1..3``
        [rad/s^2] of the servo response (solid) and of the plan (grey),
        with the limits dotted, saturation shaded and marked S1, S2, ...,
        and the plan's at-limit pieces marked N1, N2, ... with an arrow up
        (accelerating) or down (decelerating), as in the chapter.
    """
    fig = _figure()
    cols = labelled_results(results)
    axes = fig.subplots(4, len(cols), sharex="col", squeeze=False)
    for c, (method, res, color) in enumerate(cols):
        loop, traj, cfg = res.closed_loop, res.trajectory, res.config
        ax = axes[0, c]
        ax.plot(*thin(loop.t, loop.speed), color=color, lw=1.2, label="robot (simulated)")
        ax.plot(*thin(traj.t, traj.speed), color=COLORS["plan"], lw=0.9, ls="--", label="plan")
        ax.axhline(cfg.planner.rated_speed, color="k", ls=":", lw=0.8)
        ax.text(loop.t[-1], cfg.planner.rated_speed, " $v_r$", va="center", ha="left", fontsize=8)
        ax.set_ylabel("speed [m/s]")
        ax.set_title(f"{method} ({res.metrics.motion_time_s:.2f} s)")
        ax.legend(loc="lower center", fontsize=8, frameon=False)
        limits = np.asarray(cfg.servo.max_joint_accel)
        sats = res.metrics.saturation_intervals
        marks = plan_marks(res.constraints) if res.method == "proposed" else ()
        for j in range(3):
            ax = axes[j + 1, c]
            ax.plot(*thin(traj.t, traj.qdd[:, j]), color=COLORS["plan"], lw=0.9, ls="--")
            ax.plot(*thin(loop.t, loop.response.thetadd[:, j]), color=color, lw=1.0)
            for sgn in (1, -1):
                ax.axhline(sgn * limits[j], color="k", ls=":", lw=0.8)
            ax.set_ylim(-1.45 * limits[j], 1.45 * limits[j])
            ax.set_ylabel(rf"$\ddot\theta_{j + 1}$ [rad/s$^2$]")
            span = loop.t[-1] - loop.t[0]
            for iv in (s for s in sats if s.joint == j + 1):
                ax.axvspan(iv.start_s, iv.end_s, color="orange", alpha=0.25, lw=0)
                if iv.end_s - iv.start_s > 0.015 * span:
                    ax.text(
                        0.5 * (iv.start_s + iv.end_s),
                        1.22 * limits[j],
                        iv.name,
                        ha="center",
                        va="center",
                        fontsize=7,
                        color="darkorange",
                    )
            for mk in (m for m in marks if m.joint == j + 1):
                arrow = "\u2191" if mk.sign > 0 else "\u2193"
                ax.text(
                    0.5 * (mk.start_s + mk.end_s),
                    1.22 * limits[j] * mk.sign,
                    f"{arrow}{mk.name}",
                    ha="center",
                    va="center",
                    fontsize=8,
                    color="darkgreen",
                )
        axes[-1, c].set_xlabel("time [s]")
    fig.suptitle(
        "Fig. 6 reproduced: end-effector speed and joint accelerations "
        "(dotted: limits; shaded: saturation S; N: plan at its limit)",
        fontsize=11,
    )
    return fig


def _projection_axes(fig: Figure, spec: Any) -> tuple[Any, ...]:
    ax3 = fig.add_subplot(spec[0, 0], projection="3d")
    return (
        ax3,
        fig.add_subplot(spec[0, 1]),
        fig.add_subplot(spec[1, 0]),
        fig.add_subplot(spec[1, 1]),
    )


def plot_fig7(
    results: Mapping[str, ExperimentResult], path: ObjectivePath | None = None
) -> Figure:
    """Reproduce Fig. 7: the end-effector path in 3-D and its plane projections.

    Parameters
    ----------
    results : dict of str to ExperimentResult
        Label to run (any labels, see :func:`labelled_results`).
    path : ObjectivePath, optional
        The objective path; default the first result's.  A result on
        another path has its own objective drawn too (dashed).

    Returns
    -------
    matplotlib.figure.Figure
        3-D view and X-Y, Y-Z, Z-X projections [mm] of the objective path
        and the simulated end-effector path of each result.
    """
    entries = labelled_results(results)
    path = entries[0][1].path if path is None else path
    fig = _figure()
    spec = fig.add_gridspec(2, 2)
    ax3, axy, ayz, azx = _projection_axes(fig, spec)
    pts = 1e3 * path.points
    curves = [("objective", pts, COLORS["objective"], 1.6, "-")]
    for method, res, color in entries:
        if not _same_points(res.path, path):
            curves.append((f"objective ({method})", 1e3 * res.path.points, color, 1.0, "--"))
        curves.append((method, 1e3 * res.closed_loop.x, color, 1.0, "-"))
    for name, full, color, lw, ls in curves:
        (xyz,) = thin(full)
        ax3.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], color=color, lw=lw, ls=ls, label=name)
        for ax, (i, k) in ((axy, (0, 1)), (ayz, (1, 2)), (azx, (2, 0))):
            ax.plot(xyz[:, i], xyz[:, k], color=color, lw=lw, ls=ls, label=name)
    ax3.scatter(pts[:, 0], pts[:, 1], pts[:, 2], color="k", s=12)
    ax3.set_xlabel("x [mm]")
    ax3.set_ylabel("y [mm]")
    ax3.set_zlabel("z [mm]")
    ax3.set_title("(a) 3-D")
    for ax, (lx, ly), title in (
        (axy, ("x", "y"), "(b) X-Y"),
        (ayz, ("y", "z"), "(c) Y-Z"),
        (azx, ("z", "x"), "(d) Z-X"),
    ):
        ax.set_xlabel(f"{lx} [mm]")
        ax.set_ylabel(f"{ly} [mm]")
        ax.set_title(title)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axy.legend(fontsize=8, loc="best")
    fig.suptitle("Fig. 7 reproduced: end-effector path (simulated)", fontsize=11)
    return fig


def _corner_frame(a, b, c):
    """Orthonormal in-plane axes at corner b: e1 along the bisector (outward), e2 across."""
    u1 = (a - b) / np.linalg.norm(a - b)
    u2 = (c - b) / np.linalg.norm(c - b)
    bis = u1 + u2
    e1 = -bis / np.linalg.norm(bis)  # points away from the inside of the corner
    e2 = u2 - u1
    e2 = e2 - e1 * (e2 @ e1)
    e2 /= np.linalg.norm(e2)
    return e1, e2


def plot_corner_zooms(
    results: Mapping[str, ExperimentResult],
    path: ObjectivePath | None = None,
    *,
    half_width: float | None = None,
) -> Figure:
    """Zoom on each corner, in the corner's plane, with the tolerance band.

    Parameters
    ----------
    results : dict of str to ExperimentResult
        Label to run (any labels, see :func:`labelled_results`), all on
        the same objective path.
    path : ObjectivePath, optional
        The objective path; default the first result's.
    half_width : float, optional, keyword-only
        Half size of each zoom window [m]; default ``8 rho`` (the smallest
        tolerance of the results).

    Returns
    -------
    matplotlib.figure.Figure
        One panel per interior corner: the objective lines, the band of
        width ``rho`` on either side of them (constraint 7, in the corner's
        plane), the plan of each proposed run (dashed), and the simulated
        end-effector paths projected on the plane; the title gives each
        result's largest distance from the path near that corner.

    Raises
    ------
    ParameterError
        If a result's objective path is not ``path``.
    """
    from mk3s_control.exceptions import ParameterError

    entries = labelled_results(results)
    path = entries[0][1].path if path is None else path
    for method, res, _ in entries:
        if not _same_points(res.path, path):
            raise ParameterError(
                f"results[{method!r}] runs on another objective path; draw each path's "
                "results in a call of their own"
            )
    rho = min(res.config.planner.tolerance for _, res, _ in entries)
    hw = 8 * rho if half_width is None else float(half_width)
    pts = path.points
    n_c = len(pts) - 2
    fig = _figure((11.69, 4.6 if n_c <= 3 else 8.27))
    if n_c == 0:
        ax = fig.subplots()
        ax.text(0.5, 0.5, "the path has no corners", ha="center", va="center")
        ax.set_axis_off()
        return fig
    ncol = min(n_c, 3)
    axes = np.atleast_1d(fig.subplots(int(np.ceil(n_c / ncol)), ncol, squeeze=False)).ravel()
    for k in range(n_c):
        ax = axes[k]
        a, b, c = pts[k], pts[k + 1], pts[k + 2]
        e1, e2 = _corner_frame(a, b, c)

        def proj(x, b=b, e1=e1, e2=e2):
            d = np.atleast_2d(x) - b
            return 1e3 * (d @ e2), 1e3 * (d @ e1)

        s = np.linspace(0, 3 * hw, 50)
        for end in (a, c):
            u = (end - b) / np.linalg.norm(end - b)
            line = b + s[:, None] * u
            n_in = e1 - u * (e1 @ u)
            n_in /= np.linalg.norm(n_in)
            lo, hi = line - rho * n_in, line + rho * n_in
            xs, ys = proj(line)
            ax.plot(xs, ys, color=COLORS["objective"], lw=1.4)
            x_lo, y_lo = proj(lo)
            x_hi, y_hi = proj(hi)
            ax.fill(
                np.concatenate([x_lo, x_hi[::-1]]),
                np.concatenate([y_lo, y_hi[::-1]]),
                color="0.85",
                lw=0,
            )
        near = lambda x, b=b: np.linalg.norm(x - b, axis=1) < 3 * hw  # noqa: E731
        errors = []
        n_plans = sum(res.method == "proposed" for _, res, _ in entries)
        for method, res, color in entries:
            sel = near(res.trajectory.x)
            if res.method == "proposed":
                ax.plot(
                    *proj(res.trajectory.x[sel]),
                    color=COLORS["plan"] if n_plans == 1 else color,
                    lw=1.0,
                    ls="--",
                    label=f"plan ({method})",
                )
            x = res.closed_loop.x
            sel = near(x)
            err = 1e3 * res.closed_loop.contour_error[sel].max() if sel.any() else np.nan
            ax.plot(
                *proj(x[sel]),
                color=color,
                lw=1.2,
                label=method,
            )
            errors.append(f"{method} {err:.2f} mm")
        ax.set_xlim(-1e3 * hw, 1e3 * hw)
        ax.set_ylim(-1.3e3 * hw, 0.7e3 * hw)
        ax.set_aspect("equal")
        ax.set_xlabel("across the bisector [mm]")
        ax.set_ylabel("along the bisector [mm]")
        where = ", ".join(f"{1e3 * v:.0f}" for v in b)
        ax.set_title(
            f"corner {k + 1} at ({where}) mm\nmax error: " + ", ".join(errors), fontsize=9
        )
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=9)
    for ax in axes[n_c:]:
        ax.set_axis_off()
    fig.suptitle(
        f"Corners in their planes: grey band = tolerance rho = {1e3 * rho:g} mm "
        "on either side of the objective path (black)",
        fontsize=11,
    )
    return fig


def plot_contour_error(results: Mapping[str, ExperimentResult]) -> Figure:
    """Contour error against time for each method, with the tolerance.

    Parameters
    ----------
    results : dict of str to ExperimentResult
        Label to run (any labels, see :func:`labelled_results`).

    Returns
    -------
    matplotlib.figure.Figure
        Distance from the objective path [mm] (log scale) against time [s],
        one curve per result, and each distinct tolerance ``rho`` dashed.
    """
    fig = _figure((11.69, 5.5))
    ax = fig.subplots()
    entries = labelled_results(results)
    for method, res, color in entries:
        loop = res.closed_loop
        ax.semilogy(
            loop.t,
            1e3 * np.maximum(loop.contour_error, 1e-7),
            color=color,
            lw=1.0,
            label=f"{method}: max {1e3 * res.metrics.max_contour_error_m:.3f} mm, "
            f"RMS {1e3 * res.metrics.rms_contour_error_m:.3f} mm",
        )
    for rho in sorted({res.config.planner.tolerance for _, res, _ in entries}):
        ax.axhline(
            1e3 * rho, color="k", ls="--", lw=1.0, label=f"tolerance rho = {1e3 * rho:g} mm"
        )
    ax.set_ylim(1e-4, None)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance from the objective path [mm]")
    ax.set_title("Contour error (constraint 7) of the simulated robot")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower right", fontsize=9)
    return fig


def plot_compensator(
    kp: float, kv: float, mu1: complex = -60.0, mu2: complex = -60.0, gamma: float = -200.0
) -> Figure:
    """Bode plots of G, F and T = G F, their pole-zero map, and step/ramp tracking.

    Parameters
    ----------
    kp, kv : float
        Servo gains [1/s].
    mu1, mu2, gamma : float
        Compensator poles [rad/s].

    Returns
    -------
    matplotlib.figure.Figure
        Magnitude [dB] and phase [deg] against frequency [rad/s]; poles (x)
        and zeros (o) in the s-plane [rad/s]; the response of the bare and
        the compensated servo to a unit step and to a ramp [rad].
    """
    import control

    from mk3s_control.models.compensator import goto_compensator, residual_lag, tracking_tf
    from mk3s_control.models.servo import servo_tf

    g = servo_tf(kp, kv)
    f = goto_compensator(kp, kv, mu1, mu2, gamma)
    t_sys = tracking_tf(kp, kv, mu1, mu2, gamma)
    fig = _figure()
    spec = fig.add_gridspec(2, 3)
    amag = fig.add_subplot(spec[0, 0])
    aph = fig.add_subplot(spec[1, 0], sharex=amag)
    apz = fig.add_subplot(spec[0, 1])
    astep = fig.add_subplot(spec[0, 2])
    aramp = fig.add_subplot(spec[1, 2])
    alag = fig.add_subplot(spec[1, 1])
    w = np.logspace(-1, 3.5, 600)
    systems = (
        ("G (servo)", g, "tab:gray"),
        ("F (compensator)", f, "tab:green"),
        ("T = G F", t_sys, "tab:blue"),
    )
    for name, sys, color in systems:
        resp = sys(1j * w)
        amag.semilogx(w, 20 * np.log10(np.abs(resp)), color=color, label=name)
        aph.semilogx(w, np.degrees(np.unwrap(np.angle(resp))), color=color)
    amag.set_ylabel("magnitude [dB]")
    amag.set_title("Bode diagram")
    amag.legend(fontsize=8)
    amag.grid(alpha=0.3, which="both")
    aph.set_ylabel("phase [deg]")
    aph.set_xlabel("frequency [rad/s]")
    aph.grid(alpha=0.3, which="both")
    pg, pt, zt, zf = g.poles(), t_sys.poles(), t_sys.zeros(), f.zeros()
    apz.scatter(pg.real, pg.imag, marker="x", color="tab:gray", s=60, label="poles of G")
    apz.scatter(
        zf.real,
        zf.imag,
        marker="o",
        facecolors="none",
        edgecolors="tab:green",
        s=110,
        label="zeros of F",
    )
    apz.scatter(pt.real, pt.imag, marker="x", color="tab:blue", s=60, label="poles of T (= F's)")
    apz.scatter(
        zt.real,
        zt.imag,
        marker="o",
        facecolors="none",
        edgecolors="tab:blue",
        s=50,
        label="zero of T",
    )
    apz.axhline(0, color="k", lw=0.5)
    apz.axvline(0, color="k", lw=0.5)
    apz.set_xlabel("Re s [rad/s]")
    apz.set_ylabel("Im s [rad/s]")
    apz.set_title("pole-zero map (F's zeros cancel G's poles)")
    apz.legend(fontsize=7, loc="upper left")
    apz.grid(alpha=0.3)
    t = np.linspace(0, 1.0, 2001)
    for name, sys, color in (("servo alone", g, "tab:gray"), ("compensated", t_sys, "tab:blue")):
        astep.plot(t, control.step_response(sys, t).outputs, color=color, label=name)
        ramp = control.forced_response(sys, t, t).outputs
        lag = 1.0 / kp if sys is g else residual_lag(kp, kv, mu1, mu2, gamma)
        aramp.plot(t, 1e3 * (t - ramp), color=color, label=f"{name} (lag {1e3 * lag:.2f} ms)")
    astep.axhline(1.0, color="k", ls=":", lw=0.8)
    astep.set_title("unit step")
    astep.set_xlabel("time [s]")
    astep.set_ylabel(r"$\theta$ [rad]")
    astep.legend(fontsize=8)
    astep.grid(alpha=0.3)
    aramp.set_title("ramp of 1 rad/s: tracking error")
    aramp.set_xlabel("time [s]")
    aramp.set_ylabel("tracking error [mrad]")
    aramp.legend(fontsize=8)
    aramp.grid(alpha=0.3)
    from mk3s_control.models.frequency import group_delay

    wl = np.logspace(-1, 2, 300)
    alag.semilogx(wl, 1e3 * group_delay(g, wl), color="tab:gray", label="G")
    alag.semilogx(wl, 1e3 * group_delay(t_sys, wl), color="tab:blue", label="T = G F")
    alag.set_xlabel("frequency [rad/s]")
    alag.set_ylabel("group delay [ms]")
    alag.set_title("delay of the joint response")
    alag.legend(fontsize=8)
    alag.grid(alpha=0.3, which="both")
    fig.suptitle(
        f"Goto compensator, eq. (16): Kp = {kp:g}, Kv = {kv:g} 1/s, "
        f"mu1 = {mu1:g}, mu2 = {mu2:g}, gamma = {gamma:g} rad/s",
        fontsize=11,
    )
    return fig


def plot_robustness(rows: Sequence[RobustnessRow], tolerance: float) -> Figure:
    """Compensators under model error: contour error and saturation per compensator.

    Parameters
    ----------
    rows : list of RobustnessRow
        From :func:`~mk3s_control.closedloop.model_error.compare_compensators`.
    tolerance : float
        ``rho`` [m], drawn as a line.

    Returns
    -------
    matplotlib.figure.Figure
        Left: max contour error [mm] of every real servo (dots) and of the
        nominal one (star) per compensator; right: the largest fraction of
        the motion time a joint is saturated [%].
    """
    fig = _figure((11.69, 5.2))
    ax_e, ax_s = fig.subplots(1, 2)
    kinds = list(dict.fromkeys(r.kind for r in rows))
    rng = np.random.default_rng(0)  # jitter only, for legibility
    for i, kind in enumerate(kinds):
        rr = [r for r in rows if r.kind == kind]
        err = np.array([1e3 * r.max_contour_error_m for r in rr])
        sat = np.array([100 * r.saturated_fraction for r in rr])
        jit = i + rng.uniform(-0.12, 0.12, size=len(rr) - 1)
        for ax, vals in ((ax_e, err), (ax_s, sat)):
            ax.scatter(
                jit,
                vals[1:],
                s=14,
                color="tab:blue",
                alpha=0.6,
                label="real gains off by up to the spread" if i == 0 else None,
            )
            ax.scatter(
                [i],
                vals[:1],
                marker="*",
                s=160,
                color="tab:red",
                zorder=3,
                label="nominal" if i == 0 else None,
            )
    ax_e.axhline(
        1e3 * tolerance, color="k", ls="--", lw=1, label=f"tolerance {1e3 * tolerance:g} mm"
    )
    for ax, ylabel, title in (
        (ax_e, "max contour error [mm]", "contour error"),
        (ax_s, "max saturated time of a joint [%]", "saturation"),
    ):
        ax.set_xticks(range(len(kinds)), kinds)
        ax.set_xlabel("compensator")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(alpha=0.3)
    ax_e.legend(fontsize=8, loc="upper left")
    fig.suptitle(
        "Compensators under model error: per-joint Kp, Kv of the real servos "
        "drawn uniformly around the model",
        fontsize=11,
    )
    return fig


def plot_price(rows: Sequence[PriceRow]) -> Figure:
    """Motion time of the robust plan against the gain uncertainty ``g``.

    Parameters
    ----------
    rows : list of PriceRow
        From :func:`~mk3s_control.closedloop.robust_price.price_table`.

    Returns
    -------
    matplotlib.figure.Figure
        Motion time [s] against ``g`` for the rows a plan covers.
    """
    fig = _figure((8.0, 4.8))
    ax = fig.subplots()
    covered = [r for r in rows if r.covered]
    ax.plot(
        [r.gain_uncertainty for r in covered],
        [r.motion_time_s for r in covered],
        "o-",
        color="tab:blue",
    )
    ax.set_xlabel("gain uncertainty g (Kp, Kv within [1-g, 1+g] x nominal)")
    ax.set_ylabel("motion time [s]")
    ax.set_title("The price of a stated gain uncertainty")
    ax.grid(alpha=0.3)
    return fig
