"""Pages of the PDF report: text pages, tables, the footer, and the fixed pages.

:mod:`mk3s_control.reporting.report` assembles the pages; this module renders them
(matplotlib, imported on first use).  Every number on a page is computed
from the results given, none is quoted.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, cast

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mk3s_control.closedloop.experiment import ExperimentResult
    from mk3s_control.closedloop.model_error import RobustnessRow
    from mk3s_control.closedloop.robust_price import PriceRow
    from mk3s_control.config import Config
    from mk3s_control.params import RobotParams
    from mk3s_control.planner import PlannerParams

__all__ = [
    "PAGE_SIZE",
    "add_footer",
    "corner_lines",
    "optimal_lines",
    "optimal_page",
    "plan_block",
    "price_lines",
    "price_page",
    "robustness_page",
    "robustness_table",
    "saturation_lines",
    "symbolic_page",
    "table_pages",
    "text_pages",
]

#: A4 landscape [in].
PAGE_SIZE = (11.69, 8.27)


def text_pages(title: str, blocks: Iterable[tuple[str, Iterable[str]]]) -> list[Figure]:
    """Render blocks of monospaced text on as many pages as they need.

    Parameters
    ----------
    title : str
        Title of every page (``(continued)`` on the later ones).
    blocks : list of (str, list of str)
        ``(heading, lines)`` in order; a block longer than a page continues
        on the next one, its heading repeated.

    Returns
    -------
    list of matplotlib.figure.Figure
        At least one page.
    """
    from matplotlib.figure import Figure

    pages: list[Figure] = []
    y = 0.0
    bottom, line_h, head_h, gap = 0.05, 0.0208, 0.03, 0.01

    def new_page() -> Figure:
        nonlocal y
        page = Figure(figsize=PAGE_SIZE)
        head = title if not pages else f"{title} (continued)"
        page.text(0.05, 0.95, head, fontsize=15, weight="bold", va="top")
        pages.append(page)
        y = 0.90
        return page

    fig = new_page()
    for heading, lines in blocks:
        lines = list(lines)
        if len(lines) <= 4 and y - head_h - len(lines) * line_h < bottom:
            fig = new_page()  # a short block moves whole rather than leave a line or two behind
        first = True
        while first or lines:
            if y - head_h - line_h < bottom:
                fig = new_page()
            text = heading if first else f"{heading} (continued)"
            fig.text(0.05, y, text, fontsize=11, weight="bold", va="top")
            y -= head_h
            room = max(1, int((y - bottom) / line_h))
            chunk, lines = lines[:room], lines[room:]
            for line in chunk:
                fig.text(0.06, y, line, fontsize=8.2, family="monospace", va="top")
                y -= line_h
            y -= gap
            first = False
            if lines:
                fig = new_page()
    return pages


def add_footer(fig: Figure, text: str, page: int, pages: int) -> None:
    """Write the footer (package version, configuration hash, page number) on a page.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The page; a constrained layout is shrunk to leave room for the footer.
    text : str
        Left part of the footer, e.g. ``"mk3s_control 0.1.0 | configuration 1a2b3c4d5e6f"``.
    page, pages : int
        This page's number (1-based) and the number of pages.
    """
    engine = fig.get_layout_engine()
    if engine is not None and hasattr(engine, "set"):
        try:
            # the base LayoutEngine.set takes no rect; the constrained and tight engines' does
            engine.set(rect=(0.0, 0.03, 1.0, 0.97))  # type: ignore[call-arg]
        except TypeError:  # a layout engine without a rect: the footer sits in the margin
            pass
    fig.text(0.05, 0.012, text, fontsize=7, color="0.35", va="bottom")
    fig.text(
        0.95, 0.012, f"page {page} of {pages}", fontsize=7, color="0.35", va="bottom", ha="right"
    )


def corner_lines(results: Mapping[str, ExperimentResult]) -> list[str]:
    """Tabulate every corner of every run: angle, arc radius and speed, largest contour error.

    Parameters
    ----------
    results : dict of str to ExperimentResult
        Label to run.

    Returns
    -------
    list of str
        A header, then one line per run and corner
        (:func:`~mk3s_control.reporting.summaries.corner_rows`).
    """
    from mk3s_control.reporting.summaries import corner_rows

    width = max(5, *(len(k) for k in results))
    lines = [
        f"{'run':<{width}}  corner  {'point B [mm]':<22}{'beta [deg]':>11}{'radius [mm]':>13}"
        f"{'speed [m/s]':>13}{'max error [mm]':>16}{'/ rho':>8}"
    ]
    for label, res in results.items():
        rho = res.config.planner.tolerance
        for row in corner_rows(res):
            pt = ", ".join(f"{1e3 * c:.0f}" for c in row.point)
            radius = "-" if np.isnan(row.radius_m) else f"{1e3 * row.radius_m:.3f}"
            lines.append(
                f"{label:<{width}}  {row.corner:>6}  {'(' + pt + ')':<22}"
                f"{np.degrees(row.angle_rad):>11.2f}{radius:>13}{row.speed_m_per_s:>13.4f}"
                f"{1e3 * row.max_error_m:>16.3f}{row.max_error_m / rho:>8.2f}"
            )
    return lines


def saturation_lines(results: Mapping[str, ExperimentResult]) -> list[str]:
    """Tabulate the saturation intervals S1, S2, ... of every run with their peak demand.

    Parameters
    ----------
    results : dict of str to ExperimentResult
        Label to run.

    Returns
    -------
    list of str
        A header, one line per interval
        (:func:`~mk3s_control.reporting.summaries.saturation_rows`), or one line per
        run that does not saturate.
    """
    from mk3s_control.reporting.summaries import saturation_rows

    width = max(5, *(len(k) for k in results))
    lines = [
        f"{'run':<{width}}  {'name':<6}{'joint':>6}{'start [s]':>11}{'end [s]':>10}"
        f"{'length [ms]':>13}{'peak demand / limit':>21}"
    ]
    for label, res in results.items():
        rows = saturation_rows(res)
        if not rows:
            lines.append(
                f"{label:<{width}}  no joint saturates (demand within the limit "
                "at both ends of every sample interval)"
            )
        for r in rows:
            lines.append(
                f"{label:<{width}}  {r.name:<6}{r.joint:>6}{r.start_s:>11.3f}{r.end_s:>10.3f}"
                f"{1e3 * (r.end_s - r.start_s):>13.1f}{r.sign * r.peak_demand_over_limit:>+21.3f}"
            )
    return lines


def plan_block(res: ExperimentResult) -> tuple[str, list[str]]:
    """Describe a run's plan against constraints (5)-(7): a block of :func:`text_pages`.

    Parameters
    ----------
    res : ExperimentResult
        The run (its plan's constraint report and planning limits).

    Returns
    -------
    tuple of (str, list of str)
        ``(heading, lines)``: the planning limits and ``max |qdd|`` against
        them, the largest line and corner speeds against ``v_r`` and
        ``v_t``, the largest distance from the objective path against
        ``rho``, and the pieces with a joint at its planning limit (the
        arrows of Fig. 6).

    Notes
    -----
    Constraints (5), (6) and (7) of the chapter, as checked on the plan.
    """
    from mk3s_control.closedloop.metrics import plan_marks

    rep = res.constraints
    marks = plan_marks(rep)
    lims = tuple(round(x, 4) for x in res.planning_robot.max_joint_accel)
    ratio = np.round(rep.accel_ratio, 6).tolist()
    items = [f"{m.name} {m.segment} j{m.joint}{'+' if m.sign > 0 else '-'}" for m in marks]
    corner = "-" if np.isnan(rep.max_corner_speed) else f"{rep.max_corner_speed:.5f} m/s"
    return (
        f"The {res.method} plan against constraints (5)-(7)",
        [
            f"planning limits {lims} rad/s^2; max |qdd| / planning limit {ratio}",
            f"max speed on lines {rep.max_line_speed:.6f} m/s (v_r {rep.rated_speed:g}), "
            f"at corners {corner} (bound {rep.corner_speed:g})",
            f"max distance from the objective path {1e3 * rep.max_deviation:.4f} mm "
            f"(rho {1e3 * rep.tolerance:g} mm); all constraints met: {rep.ok}",
            "pieces with a joint at its planning limit (Fig. 6 arrows; j = joint, "
            "+ accelerating, - decelerating):",
            *["   " + ",  ".join(items[i : i + 4]) for i in range(0, len(items), 4)],
        ],
    )


def table_pages(results: Mapping[str, ExperimentResult]) -> list[Figure]:
    """Render the per-corner and saturation-interval tables of runs as text pages.

    Parameters
    ----------
    results : dict of str to ExperimentResult
        Label to run.

    Returns
    -------
    list of matplotlib.figure.Figure
        The pages of :func:`corner_lines` and :func:`saturation_lines`
        (:func:`text_pages`).

    Notes
    -----
    The saturation intervals are those of eq. (4): peak demand over the
    joint's limit, signed.
    """
    return text_pages(
        "Corners and saturation intervals",
        [
            (
                "Per corner: interior angle beta, planned arc radius and speed, largest contour "
                "error near the corner (measured)",
                corner_lines(results),
            ),
            (
                "Saturation intervals S1, S2, ... (eq. 4): peak demand / limit, signed",
                saturation_lines(results),
            ),
        ],
    )


def optimal_lines(
    config: Config, plan_robot: RobotParams, plan_params: PlannerParams | None = None
) -> list[str]:
    """Compare the proposed planner with toppra's time optimum, as text lines for the report.

    Parameters
    ----------
    config : Config
        The configuration (path, planner settings).
    plan_robot : RobotParams
        The limits the experiment planned with (accel headroom applied).
    plan_params : PlannerParams, optional
        The planner settings the experiment used (speed headroom applied);
        default ``config.planner_params``.

    Returns
    -------
    list of str
        One block per set of limits (the servo's own, and the experiment's
        planning limits): motion times at two toppra grids, the
        extrapolated optimum ``2 T(2N) - T(N)``, the ratio, and the measured
        violations of each motion (relative excesses; round-off, below
        :data:`~mk3s_control.slack.ROUNDOFF`, printed ``< 1e-9`` so that the
        page is the same on every machine); or one line saying toppra is
        missing.
    """
    from mk3s_control.exceptions import MissingDependencyError
    from mk3s_control.optimal import compare_with_optimal
    from mk3s_control.planner import ObjectivePath
    from mk3s_control.slack import format_excess as excess

    # ObjectivePath's points field is its checked array; it converts the tuple itself
    points = cast(np.ndarray, config.path_points)
    path = ObjectivePath(points, config.robot.link_lengths, elbow=config.robot.elbow)
    lines = []
    plan_params = config.planner_params if plan_params is None else plan_params
    for title, robot, params in (
        (
            "servo limits (planner called directly, no headroom)",
            config.robot_params,
            config.planner_params,
        ),
        ("the experiment's planning limits (headroom applied)", plan_robot, plan_params),
    ):
        try:
            coarse = compare_with_optimal(path, robot, params, gridpoints=2000)
            fine = compare_with_optimal(path, robot, params, gridpoints=4000)
        except MissingDependencyError as exc:
            return [str(exc)]
        best = 2 * fine.optimal_time - coarse.optimal_time
        pv = fine.planner_violations
        ov, sv = fine.optimal.violations, fine.optimal.spline_violations
        lims = ", ".join(f"{a:.4g}" for a in robot.max_joint_accel)
        lines += [
            f"{title}: {lims} rad/s^2, v_r {params.rated_speed:.5g} m/s",
            f"   planner {fine.planner_time:.4f} s;  toppra {coarse.optimal_time:.4f} s (2000 "
            f"intervals), {fine.optimal_time:.4f} s (4000);  extrapolated optimum {best:.4f} s",
            f"   planner / optimum = {fine.planner_time / best:.5f}",
            f"   max |qdd|/limit - 1:  planner {excess(pv.accel_ratio.max() - 1)},  toppra's "
            f"motion {excess(ov.accel_ratio.max() - 1)},  toppra's spline output "
            f"{excess(sv.accel_ratio.max() - 1)}",
            f"   max speed/bound - 1:  planner {excess(pv.speed_ratio - 1)},  toppra's motion "
            f"{excess(ov.speed_ratio - 1)},  toppra's spline output {excess(sv.speed_ratio - 1)}",
            "",
        ]
    return lines


def optimal_page(
    config: Config, plan_robot: RobotParams, plan_params: PlannerParams | None = None
) -> list[Figure]:
    """Render the comparison with toppra's time optimum (:func:`optimal_lines`) as pages.

    Parameters
    ----------
    config : Config
        The configuration.
    plan_robot : RobotParams
        The limits the experiment planned with.
    plan_params : PlannerParams, optional
        The planner settings the experiment used.

    Returns
    -------
    list of matplotlib.figure.Figure
    """
    return text_pages(
        "Against the time-optimal planner (toppra, same path and limits)",
        [
            (
                "The planner's lines and arcs, in Cartesian arc length, through TOPP-RA with the "
                "same joint acceleration and speed limits",
                optimal_lines(config, plan_robot, plan_params),
            ),
            (
                "Reading",
                [
                    "toppra's time converges from above at first order in its grid, so the "
                    "optimum is extrapolated from two grids.",
                    "Both motions are measured on a fine resampling; toppra's own cubic-spline "
                    "output exceeds the acceleration",
                    "limit (it cannot follow bang-bang accelerations), the motion its velocity "
                    "profile defines does not.",
                    "The remaining gap is mostly eq. (9) rounding each arc's speed down "
                    "(under 2 t_s per arc); see mk3s_control.optimal.",
                ],
            ),
        ],
    )


def robustness_table(rows: Sequence[RobustnessRow]) -> list[str]:
    """Summarise the rows of :func:`~mk3s_control.closedloop.model_error.compare_compensators`.

    Parameters
    ----------
    rows : list of RobustnessRow
        The rows, sample 0 of each kind the nominal servo.

    Returns
    -------
    list of str
        A header, then per compensator: motion time [s], nominal, median
        and worst max contour error [mm], how many perturbed servos
        saturate, and the worst saturated fraction [%].
    """
    kinds = list(dict.fromkeys(r.kind for r in rows))
    head = (
        f"{'compensator':<12}{'motion [s]':>11}{'nominal [mm]':>14}{'median [mm]':>13}"
        f"{'worst [mm]':>12}{'saturating':>12}{'worst sat [%]':>15}"
    )
    lines = [head]
    for kind in kinds:
        rr = [r for r in rows if r.kind == kind]
        err = np.array([1e3 * r.max_contour_error_m for r in rr])
        sat = np.array([r.saturated_fraction for r in rr])
        pert = sat[1:] if len(sat) > 1 else sat
        lines.append(
            f"{kind:<12}{rr[0].motion_time_s:>11.3f}{err[0]:>14.3f}"
            f"{np.median(err[1:] if len(err) > 1 else err):>13.3f}{err.max():>12.3f}"
            f"{f'{int((pert > 0).sum())}/{len(pert)}':>12}{100 * sat.max():>15.1f}"
        )
    return lines


def robustness_page(rows: Sequence[RobustnessRow], spread: float, seed: int) -> list[Figure]:
    """Render the model-error table (:func:`robustness_table`) with its reading as pages.

    Parameters
    ----------
    rows : list of RobustnessRow
        From :func:`~mk3s_control.closedloop.model_error.compare_compensators`.
    spread : float
        The relative spread of the real gains the rows were drawn with.
    seed : int
        Their seed.

    Returns
    -------
    list of matplotlib.figure.Figure
    """
    n = max(r.sample for r in rows)
    return text_pages(
        "Compensators under model error",
        [
            (
                f"Real Kp, Kv = model x U[{1 - spread:g}, {1 + spread:g}] "
                "per joint, "
                f"{n} draws (seed {seed}), the same for every compensator",
                robustness_table(rows),
            ),
            (
                "Reading",
                [
                    "Each compensator gets its own plan (accel_headroom='auto' for the nominal "
                    "servo), so motion times differ.",
                    "nominal: max contour error with the model's gains; median/worst: over the "
                    "perturbed servos; saturating: how many",
                    "perturbed servos saturate a joint at least once.  Unequal gains make the "
                    "joints lag differently, so the end effector",
                    "leaves the path on the straight lines too; a plan at the nominal limit "
                    "saturates a servo whose gains are higher.",
                    "inverse: u = q + qd/Kp + qdd/(Kp Kv); zpetc: Tomizuka's zero phase error "
                    "tracking controller for the ZOH servo.",
                ],
            ),
        ],
    )


def price_lines(rows: Sequence[PriceRow]) -> list[str]:
    """Tabulate the rows of :func:`~mk3s_control.closedloop.robust_price.price_table`.

    Parameters
    ----------
    rows : list of PriceRow
        The rows.

    Returns
    -------
    list of str
        A header, then per ``g``: motion time [s], slowdown against
        ``g = 0``, the worst contour error [mm] and demand over limit over
        the servos checked, and how many were checked; ``not covered``
        where no plan covers the box.
    """
    lines = [
        f"{'g':>6}{'motion [s]':>12}{'x nominal':>11}{'worst error [mm]':>18}"
        f"{'worst demand':>14}{'servos':>8}"
    ]
    for r in rows:
        if not r.covered:
            lines.append(f"{r.gain_uncertainty:>6.3g}{'not covered':>12}")
            continue
        lines.append(
            f"{r.gain_uncertainty:>6.3g}{r.motion_time_s:>12.3f}{r.slowdown:>11.3f}"
            f"{1e3 * r.worst_contour_error_m:>18.4f}{r.worst_demand_ratio:>14.4f}"
            f"{r.servos_checked:>8d}"
        )
    return lines


def price_page(rows: Sequence[PriceRow]) -> list[Figure]:
    """Render the price of a gain uncertainty (:func:`price_lines`) with its reading as pages.

    Parameters
    ----------
    rows : list of PriceRow
        From :func:`~mk3s_control.closedloop.robust_price.price_table`.

    Returns
    -------
    list of matplotlib.figure.Figure
    """
    return text_pages(
        "The price of a stated gain uncertainty",
        [
            (
                "Motion time of the robust plan against g ([planner] gain_uncertainty)",
                price_lines(rows),
            ),
            (
                "Reading",
                [
                    "Each row is one plan that must hold on every servo with Kp, Kv within "
                    "[1-g, 1+g] times [servo]'s, joint by joint:",
                    "no saturation at any instant, contour error <= rho, speeds within v_r "
                    "and v_t, checked on the 64 joint-corner",
                    "combinations (plus the nominal) and the worst points a search between "
                    "the corners found.  The joints lag",
                    "differently, bending the lines, so the plan slows down; see "
                    "mk3s_control.closedloop.robust.",
                ],
            ),
        ],
    )


def symbolic_page() -> Figure:
    """Render the symbolic results (sympy) and the settled misprints.

    Returns
    -------
    matplotlib.figure.Figure
        The Goto compensator derived by pole placement (eq. 16, ``F(0) = +1``),
        the Jacobian of eq. (1) and its determinant, the misprints of
        eq. (3), (10), (15) and section 4.1.
    """
    import sympy as sp
    from matplotlib.figure import Figure

    from mk3s_control.models.symbolic import (
        chapter_goto_coefficients,
        goto_derivation,
        jacobian_det_expr,
        jacobian_expr,
    )

    d = goto_derivation()
    fig = Figure(figsize=PAGE_SIZE)
    fig.text(
        0.05,
        0.95,
        "Symbolic results (sympy) and the settled misprints",
        fontsize=15,
        weight="bold",
        va="top",
    )
    y = 0.89
    fig.text(
        0.05,
        y,
        "Goto compensator, derived by pole placement with a reduced-order "
        "observer (mk3s_control.models.symbolic.goto_derivation):",
        fontsize=10,
        va="top",
    )
    y -= 0.05
    fig.text(
        0.07,
        y,
        r"$F(s) = \dfrac{a_3 s^3 + a_2 s^2 + a_1 s + a_0}"
        r"{(s-\mu_1)(s-\mu_2)(s-\gamma)}, \quad F(0) = +1$",
        fontsize=12,
        va="top",
    )
    y -= 0.075
    sym = d.symbols
    kp, kv, big_b = sym["Kp"], sym["Kv"], sp.Symbol("B")
    compact = [d.Q, big_b + d.Q / kp, big_b / kp + d.Q / (kp * kv), big_b / (kp * kv)]
    exact = all(sp.simplify(d.a[k] - compact[k].subs(big_b, d.P)) == 0 for k in range(4))
    fig.text(
        0.07,
        y,
        f"$B = P = {sp.latex(sp.collect(sp.factor_terms(d.P), kv))}$",
        fontsize=11,
        va="top",
    )
    y -= 0.05
    for k in range(4):
        tex = sp.latex(compact[k]).replace(r"\frac", r"\dfrac")
        fig.text(0.07, y, f"$a_{k} = {tex}$", fontsize=11, va="top")
        y -= 0.055
    fig.text(
        0.07,
        y,
        rf"$T(s) = G(s)F(s) = \dfrac{{P s + Q}}{{(s-\mu_1)(s-\mu_2)(s-\gamma)}},"
        rf"\quad Q = {sp.latex(d.Q)}$",
        fontsize=11,
        va="top",
    )
    y -= 0.065
    fig.text(
        0.07, y, f"(the derived a0..a3 equal these forms exactly: {exact})", fontsize=9, va="top"
    )
    y -= 0.03
    printed, sign = chapter_goto_coefficients()
    same = all(sp.simplify(a - b) == 0 for a, b in zip(d.a, printed, strict=True))
    fig.text(
        0.07,
        y,
        f"equal to the printed a0..a3 term by term: {same}; the printed leading "
        f"sign ({sign:+d}) would give F(0) = -1 and is a misprint.",
        fontsize=9,
        va="top",
    )
    y -= 0.045
    fig.text(
        0.05,
        y,
        r"Jacobian of eq. (1), $J = \partial(x, y, z)/\partial\theta$ "
        "(equals the chapter's printed matrix; the tests prove it):",
        fontsize=10,
        va="top",
    )
    y -= 0.045
    jac = jacobian_expr()
    for i in range(3):
        for j in range(3):
            fig.text(
                0.06 + 0.31 * j,
                y,
                f"$J_{{{i + 1}{j + 1}}} = {sp.latex(jac[i, j])}$",
                fontsize=8,
                va="top",
            )
        y -= 0.035
    fig.text(0.07, y, rf"$\det J = {sp.latex(jacobian_det_expr())}$", fontsize=10, va="top")
    y -= 0.05
    notes = [
        "Eq. (3) prints s^2 + 2 Kv s + Kp Kv; eq. (4) gives s^2 + Kv s + Kp Kv, the servo used "
        "here (F's numerator contains it, not eq. (3)'s).",
        "Eq. (10) for a negative step: t = (sqrt(qd^2 - 2 a dq) + qd) / a (the printed + under "
        "the root is wrong).",
        "Units of section 4.1: v_r = 0.15 m/s and v_t = 0.02 m/s (printed m/s^2). Eq. (15) lost "
        "its t: x(t) = v_r t + x(P_F).",
        "Link lengths, rated RPM, gear ratio and sample time are not in the chapter: the "
        "defaults ((0.10, 0.25, 0.25) m, 1 ms, ...) are assumptions.",
    ]
    fig.text(0.05, y, "Settled misprints and assumptions:", fontsize=10, weight="bold", va="top")
    y -= 0.035
    for line in notes:
        fig.text(0.06, y, "- " + line, fontsize=8.5, va="top")
        y -= 0.025
    return fig
