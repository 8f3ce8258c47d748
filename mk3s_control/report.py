"""The PDF report of an experiment: the chapter's figures, the compensator, the symbolic results.

``mk3s-control report [CONFIG] [-o PATH]`` calls :func:`build_report`.  The
PDF is made with matplotlib alone (mathtext, no LaTeX), carries fixed
metadata and no timestamps, so the same configuration gives the same
bytes, and it is written atomically.
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

import numpy as np

from .config import Config, config_lines, default_config
from .exceptions import ParameterError
from .fileio import atomic_write_bytes

__all__ = ["build_report", "DEFAULT_REPORT"]

#: Where ``mk3s-control report`` writes by default.
DEFAULT_REPORT = Path("reports") / "seed-experiment.pdf"
_PAGE = (11.69, 8.27)
#: The model-error study of the report: real servos per compensator, gain spread, seed.
ROBUST_SAMPLES = 16
ROBUST_SPREAD = 0.2
ROBUST_SEED = 0
_METADATA = {
    "Title": "mk3s_control report",
    "Author": "mk3s_control",
    "Creator": "mk3s_control",
    "Producer": "matplotlib",
    "CreationDate": None,
    "ModDate": None,
}


def _text_page(title, blocks):
    """Make a page of monospaced text blocks: [(heading, lines), ...]."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=_PAGE)
    fig.text(0.05, 0.95, title, fontsize=15, weight="bold", va="top")
    y = 0.90
    for heading, lines in blocks:
        fig.text(0.05, y, heading, fontsize=11, weight="bold", va="top")
        y -= 0.032
        for line in lines:
            fig.text(0.06, y, line, fontsize=8.5, family="monospace", va="top")
            y -= 0.0225
        y -= 0.012
    return fig


def _metrics_lines(results):
    from .metrics import summary_table

    names = [m for m in ("proposed", "conventional") if m in results]
    return summary_table({n: results[n].metrics for n in names})


def _chunks(items, n):
    return ["   " + ",  ".join(items[i : i + n]) for i in range(0, len(items), n)]


def _title_page(config, results):
    from .metrics import plan_marks

    blocks = [
        ("Configuration (SI units; * = assumption, not in the chapter)", config_lines(config)),
        (
            "Closed-loop metrics (simulated robot, saturating servos of eq. 4)",
            _metrics_lines(results),
        ),
    ]
    if "proposed" in results:
        res = results["proposed"]
        rep = res.constraints
        marks = plan_marks(rep)
        lims = tuple(round(x, 4) for x in res.planning_robot.max_joint_accel)
        ratio = np.round(rep.accel_ratio, 6).tolist()
        blocks.append(
            (
                "Proposed plan against constraints (5)-(7)",
                [
                    f"planning limits {lims} rad/s^2; max |qdd| / planning limit {ratio}",
                    f"max speed on lines {rep.max_line_speed:.6f} m/s (v_r {rep.rated_speed:g}), "
                    f"at corners {rep.max_corner_speed:.5f} m/s (bound {rep.corner_speed:g})",
                    f"max distance from the objective path {1e3 * rep.max_deviation:.4f} mm "
                    f"(rho {1e3 * rep.tolerance:g} mm); all constraints met: {rep.ok}",
                    "pieces with a joint at its planning limit (Fig. 6 arrows; j = joint, "
                    "+ accelerating, - decelerating):",
                    *_chunks(
                        [
                            f"{m.name} {m.segment} j{m.joint}{'+' if m.sign > 0 else '-'}"
                            for m in marks
                        ],
                        4,
                    ),
                ],
            )
        )
    blocks.append(
        (
            "Notes",
            [
                "The compensated servo T = G F overshoots a step by ~10.6 %: planned at the "
                "limit itself, the servo would",
                "saturate at every switch of the planned acceleration. With accel_headroom = "
                "'auto' the proposed planner plans",
                "at limit / ||h_T||_1 (L1 norm of T's impulse response), which keeps eq. (4) "
                "linear; 'none' is the chapter's literal reading.",
                "The corner arcs are tangent to the objective lines (radius "
                "rho / (1 - sin(beta/2)), half of eq. (8)); see mk3s_control.planner.",
            ],
        )
    )
    return _text_page(
        "mk3s_control: the chapter's experiment (Munasinghe & Nakamura, sec. 4)", blocks
    )


def optimal_lines(config, plan_robot, plan_params=None) -> list[str]:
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
        violations of each motion; or one line saying toppra is missing.
    """
    from .exceptions import MissingDependencyError
    from .optimal import compare_with_optimal
    from .planner import ObjectivePath

    path = ObjectivePath(config.path.points, config.robot.link_lengths, elbow=config.robot.elbow)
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
            f"   max |qdd|/limit - 1:  planner {pv.accel_ratio.max() - 1:+.1e},  toppra's motion "
            f"{ov.accel_ratio.max() - 1:+.1e},  toppra's spline output "
            f"{sv.accel_ratio.max() - 1:+.1e}",
            f"   max speed/bound - 1:  planner {pv.speed_ratio - 1:+.1e},  toppra's motion "
            f"{ov.speed_ratio - 1:+.1e},  toppra's spline output {sv.speed_ratio - 1:+.1e}",
            "",
        ]
    return lines


def _optimal_page(config, plan_robot, plan_params=None):
    return _text_page(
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


def robustness_table(rows) -> list[str]:
    """Summarise :func:`~mk3s_control.robustness.compare_compensators` rows, one line a kind."""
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


def _robustness_page(config, rows):
    n = max(r.sample for r in rows)
    return _text_page(
        "Compensators under model error",
        [
            (
                f"Real Kp, Kv = model x U[{1 - ROBUST_SPREAD:g}, {1 + ROBUST_SPREAD:g}] "
                "per joint, "
                f"{n} draws (seed {ROBUST_SEED}), the same for every compensator",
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


def _symbolic_page():
    import sympy as sp
    from matplotlib.figure import Figure

    from .symbolic import (
        chapter_goto_coefficients,
        goto_derivation,
        jacobian_det_expr,
        jacobian_expr,
    )

    d = goto_derivation()
    fig = Figure(figsize=_PAGE)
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
        "observer (mk3s_control.symbolic.goto_derivation):",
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
        "Link lengths and sample time are not in the chapter: (0.10, 0.25, 0.25) m and 1 ms are "
        "assumptions.",
    ]
    fig.text(0.05, y, "Settled misprints and assumptions:", fontsize=10, weight="bold", va="top")
    y -= 0.035
    for line in notes:
        fig.text(0.06, y, "- " + line, fontsize=8.5, va="top")
        y -= 0.025
    return fig


def build_report(config: Config | None = None, path=DEFAULT_REPORT, *, progress=True) -> Path:
    """Run both methods on a configuration and write the PDF report.

    Parameters
    ----------
    config : Config, optional
        Default: the chapter's experiment.
    path : str or os.PathLike, default "reports/seed-experiment.pdf"
        Output file; its folder is created if missing.  Written atomically.
    progress : bool or callable, keyword-only, default True
        Print one line per step to stderr; a callable is called as
        ``progress(step, steps, what)`` instead (the CLI's tqdm bar).

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ParameterError
        For an invalid configuration or path (and the planner's errors).

    Notes
    -----
    Pages: title (configuration, metrics of both methods, the plan's
    constraints), Fig. 6, Fig. 7, the corners with the tolerance band, the
    contour error, the compensator (Bode, pole-zero map, step and ramp
    tracking of eq. 4 and eq. 16), and the symbolic results.
    """
    from matplotlib.backends.backend_pdf import PdfPages

    from . import plots
    from .experiment import run_experiment
    from .robustness import compare_compensators

    config = default_config() if config is None else config
    path = Path(path)
    if path.suffix.lower() != ".pdf":
        raise ParameterError(f"report path must end in .pdf, got {str(path)!r}")
    steps = 12

    def say(k, what):
        if callable(progress):
            progress(k, steps, what)
        elif progress:
            print(f"[{k}/{steps}] {what}", file=sys.stderr, flush=True)

    results = {}
    for k, method in enumerate(("proposed", "conventional"), start=1):
        say(k, f"planning and simulating the {method} method")
        results[method] = run_experiment(config, method=method)
    path_obj = results["proposed"].path
    say(3, f"compensators under model error ({ROBUST_SAMPLES} real servos each)")
    robust = compare_compensators(
        config, samples=ROBUST_SAMPLES, spread=ROBUST_SPREAD, seed=ROBUST_SEED
    )
    pages = [
        ("title page and metrics", lambda: _title_page(config, results)),
        ("Fig. 6: speed and joint accelerations", lambda: plots.plot_fig6(results)),
        ("Fig. 7: end-effector path", lambda: plots.plot_fig7(results, path_obj)),
        ("corners and tolerance band", lambda: plots.plot_corner_zooms(results, path_obj)),
        ("contour error", lambda: plots.plot_contour_error(results)),
        (
            "compensator",
            lambda: plots.plot_compensator(
                config.servo.position_gain[0],
                config.servo.velocity_gain[0],
                config.poles.mu1,
                config.poles.mu2,
                config.poles.gamma,
            ),
        ),
        (
            "against the time-optimal planner",
            lambda: _optimal_page(
                config,
                results["proposed"].planning_robot,
                results["proposed"].plan.planner_params,
            ),
        ),
        ("model-error table and figure", lambda: _robustness_page(config, robust)),
        ("", lambda: plots.plot_robustness(robust, config.planner.tolerance)),
        ("symbolic results", _symbolic_page),
    ]
    buf = io.BytesIO()
    with PdfPages(buf, metadata=_METADATA) as pdf:
        k = 3
        for what, make in pages:
            if what:
                k += 1
                say(k, what)
            pdf.savefig(make())
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, buf.getvalue())
    if progress and not callable(progress):
        print(f"wrote {path} ({len(pages)} pages)", file=sys.stderr, flush=True)
    return path
