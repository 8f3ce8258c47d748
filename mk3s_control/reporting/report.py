"""The PDF report of an experiment, or of several configurations side by side.

``mk3s-control report [CONFIG] [-o PATH]`` calls :func:`build_report`,
``mk3s-control report A.toml B.toml ... -o cmp.pdf`` calls
:func:`build_comparison_report`.  Every title, note and label is computed
from the configuration and the results: the title says whether this is the
chapter's experiment, an assumption is marked only while it keeps its
default, and the overshoot and headroom are measured.  Every page has a
footer with the package version, a short hash of the configuration and the
page number.  The PDF is made with matplotlib alone (mathtext, no LaTeX),
carries fixed metadata and no timestamps, so the same configuration gives
the same bytes, and it is written atomically.
"""

from __future__ import annotations

import io
import os
import sys
import textwrap
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mk3s_control.config import Config, all_keys, config_lines, default_config
from mk3s_control.exceptions import ParameterError
from mk3s_control.fileio import atomic_write_bytes
from mk3s_control.reporting.pages import optimal_lines, plan_block, robustness_table, table_pages
from mk3s_control.slack import SIM_RTOL, within

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mk3s_control.closedloop.experiment import ExperimentResult
    from mk3s_control.closedloop.model_error import RobustnessRow
    from mk3s_control.closedloop.robust_price import PriceRow

    #: ``progress`` of the report builders: print lines (True), nothing (False) or a
    #: callable called as ``progress(step, steps, what)``.
    Progress = bool | Callable[[int, int, str], object]

__all__ = [
    "DEFAULT_REPORT",
    "FALLBACK_REPORT",
    "build_comparison_report",
    "build_report",
    "changed_keys",
    "default_report_path",
    "file_labels",
    "optimal_lines",
    "report_notes",
    "robustness_table",
    "step_overshoot",
]

#: Where ``mk3s-control report`` writes the chapter's experiment (and only it) by default.
DEFAULT_REPORT = Path("reports") / "seed-experiment.pdf"
#: Where a report without a file to sit beside goes by default.
FALLBACK_REPORT = Path("mk3s-report.pdf")
#: The model-error study of the report: real servos per compensator, gain spread, seed.
ROBUST_SAMPLES = 16
ROBUST_SPREAD = 0.2
ROBUST_SEED = 0
#: Learning trials the report runs when ``[real_servo]`` differs from the model.
LEARNING_TRIALS = 6
_WIDTH = 118
_CORNER_NOTE = (
    "The proposed planner's corner arcs are tangent to the objective lines "
    "(mk3s_control.planner.corners); their radii and speeds are measured in the corner table."
)
_METADATA = {
    "Title": "mk3s_control report",
    "Author": "mk3s_control",
    "Creator": "mk3s_control",
    "Producer": "matplotlib",
    "CreationDate": None,
    "ModDate": None,
}


def default_report_path(configs: Sequence[str | os.PathLike[str]] = ()) -> Path:
    """Where ``mk3s-control report CONFIG...`` writes without ``-o``.

    Parameters
    ----------
    configs : sequence of str or os.PathLike
        The configuration files given (none: the chapter's experiment).

    Returns
    -------
    pathlib.Path
        :data:`DEFAULT_REPORT` without a configuration; ``my.pdf`` beside
        ``my.toml`` for one; :data:`FALLBACK_REPORT` (``./mk3s-report.pdf``)
        for several.

    Raises
    ------
    ParameterError
        If the one configuration file itself ends in ``.pdf`` (the report
        would replace it).
    """
    configs = [Path(c) for c in configs]
    if not configs:
        return DEFAULT_REPORT
    if len(configs) > 1:
        return FALLBACK_REPORT
    if configs[0].suffix.lower() == ".pdf":
        raise ParameterError(f"config {str(configs[0])!r} ends in .pdf; give the report's -o")
    return configs[0].with_suffix(".pdf")


def file_labels(paths: Sequence[str | os.PathLike[str]]) -> list[str]:
    """Label configuration files by name, as the comparison report shows them.

    Parameters
    ----------
    paths : sequence of str or os.PathLike
        Configuration files.

    Returns
    -------
    list of str
        The file names without ``.toml`` (``"fast"`` for ``cfg/fast.toml``);
        the whole paths where two names would be equal.

    Raises
    ------
    ParameterError
        If a file is given twice.
    """
    paths = [Path(p) for p in paths]
    if len({str(p) for p in paths}) != len(paths):
        raise ParameterError("each configuration can be compared once; a file is given twice")
    stems = [p.stem for p in paths]
    return stems if len(set(stems)) == len(stems) else [str(p) for p in paths]


def changed_keys(config: Config, base: Config | None = None) -> list[tuple[str, Any, Any]]:
    """List the keys where a configuration differs from another (default: the chapter's).

    Parameters
    ----------
    config : Config
        The configuration.
    base : Config, optional
        What to compare with; default :func:`~mk3s_control.config.default_config`.

    Returns
    -------
    list of (str, object, object)
        ``(table.key, value, base value)`` in schema order.
    """
    base = default_config() if base is None else base
    return [
        (key, config.get_key(key), base.get_key(key))
        for key in all_keys()
        if config.get_key(key) != base.get_key(key)
    ]


def step_overshoot(config: Config) -> np.ndarray:
    """Measure the step overshoot of each joint's nominal chain from the plan to the servo.

    Parameters
    ----------
    config : Config
        Gains, compensator kind and poles.

    Returns
    -------
    ndarray, shape (3,)
        ``max y - 1`` of the unit step response (0 if it does not overshoot)
        of ``T = G F`` (``kind = "goto"``), of ``G`` (``"none"``), or 0 for
        the model inverses (``"inverse"``, ``"zpetc"``: the nominal chain is 1).

    Notes
    -----
    Measured on python-control's step response over ``40 / |Re p|`` of the
    slowest pole, 40001 samples; eq. (4), (16).
    """
    import control

    from mk3s_control.models.compensator import tracking_tf
    from mk3s_control.models.servo import servo_tf

    kind, p = config.compensator.kind, config.poles
    out = np.zeros(3)
    if kind in ("inverse", "zpetc"):
        return out
    for j, (kp, kv) in enumerate(
        zip(config.servo.position_gain, config.servo.velocity_gain, strict=True)
    ):
        sys = tracking_tf(kp, kv, p.mu1, p.mu2, p.gamma) if kind == "goto" else servo_tf(kp, kv)
        t = np.linspace(0.0, 40.0 / np.abs(np.real(sys.poles())).min(), 40001)
        out[j] = max(0.0, float(np.max(control.step_response(sys, t).outputs)) - 1.0)
    return out


def _per_joint(values, fmt) -> str:
    values = [fmt.format(x) for x in values]
    return values[0] if len(set(values)) == 1 else "/".join(values)


def report_notes(
    config: Config, results: Mapping[str, ExperimentResult], *, general: bool = True
) -> list[str]:
    """Write the title page's notes, computed from the configuration and the runs.

    Parameters
    ----------
    config : Config
        The configuration.
    results : dict of str to ExperimentResult
        Its runs by method (``"proposed"`` gives the headroom and outcome notes).
    general : bool, keyword-only, default True
        Add the note that does not depend on the configuration (the corner
        construction); a comparison gives it once.

    Returns
    -------
    list of str
        Sentences: the measured overshoot of the servo chain, the headroom
        the proposed planner planned with, the measured saturation, contour
        error and speed against their bounds, the corner construction.
    """
    from mk3s_control.closedloop.headroom import accel_headroom

    kind, p = config.compensator.kind, config.poles
    overshoot = _per_joint(100 * step_overshoot(config), "{:.1f}")
    notes = []
    if kind == "goto":
        notes.append(
            f"The compensated servo T = G F (mu1 = {p.mu1:g}, mu2 = {p.mu2:g}, gamma = "
            f"{p.gamma:g} rad/s) overshoots a unit step by {overshoot} % (measured): planned at "
            "the limit itself, the servo would demand more than the limit at every switch of "
            "the planned acceleration."
        )
    elif kind == "none":
        notes.append(
            f"Without a compensator the servo G overshoots a unit step by {overshoot} % "
            "(measured), so a plan at the acceleration limit would saturate at its switches."
        )
    else:
        notes.append(
            f"The model inverse ({kind}) makes the nominal chain follow the plan (T = 1): no "
            "overshoot, the headroom is only that of the sampled (held) taught data."
        )
    res = results.get("proposed")
    if res is not None:
        mode = config.planner.accel_headroom
        limits = np.asarray(config.servo.max_joint_accel)
        factor = limits / np.asarray(res.planning_robot.max_joint_accel)
        planned = _per_joint(res.planning_robot.max_joint_accel, "{:.4g}")
        if mode == "auto":
            l1 = _per_joint(accel_headroom(config), "{:.4f}")
            lim = res.plan.accel_limits
            coef = _per_joint(lim.speed_coef, "{:.4g}") if lim is not None else "-"
            notes.append(
                f"accel_headroom = 'auto': the proposed planner planned at {planned} rad/s^2 "
                f"at rest (the limit / {_per_joint(factor, '{:.4f}')}, ||h||_1 = {l1} of the "
                f"chain), less {coef} rad/s^2 per rad/s of joint speed for the held data's "
                "ripple; the plan was checked by simulating the servos."
            )
        elif mode == "none":
            notes.append(
                "accel_headroom = 'none', the chapter's literal reading: the proposed planner "
                f"planned at the limit itself ({planned} rad/s^2)."
            )
        else:
            notes.append(f"accel_headroom = {mode:g}: planned at the limit / {mode:g}.")
        m = res.metrics
        rho = config.planner.tolerance
        kept = "within" if within(m.max_contour_error_m, rho, SIM_RTOL) else "EXCEEDS"
        notes.append(
            "Measured on the proposed run: demand / limit "
            f"{_per_joint(m.max_demand_over_limit, '{:.3f}')}, "
            f"saturated {_per_joint(100 * np.asarray(m.saturated_fraction), '{:.1f}')} % of the "
            f"motion; max contour error {1e3 * m.max_contour_error_m:.3f} mm, {kept} the "
            f"tolerance rho = {1e3 * rho:g} mm; max speed on lines "
            f"{m.max_line_speed_m_per_s:.4f} m/s (v_r = {config.planner.rated_speed:g} m/s)."
        )
        params = res.plan.planner_params
        if config.planner.speed_headroom == "auto" and params is not None:
            notes.append(
                f"speed_headroom = 'auto': planned v_r = {params.rated_speed:.5g} m/s so that "
                "the simulated speed stays within the configured v_r and v_t."
            )
    if config.real_robot_params is not None:
        notes.append(
            "The servos that run ([real_servo]) differ from the model the compensator and the "
            "planner use; see the configuration above."
        )
    if general:
        notes.append(_CORNER_NOTE)
    return [line for note in notes for line in textwrap.wrap(note, _WIDTH)]


def _metrics_lines(results):
    from mk3s_control.closedloop.metrics import summary_table

    return summary_table({n: r.metrics for n, r in results.items()})


def _title(config, label):
    if config == default_config():
        return "mk3s_control: the chapter's experiment (Munasinghe & Nakamura, sec. 4)"
    name = f"'{label}'" if label else "a configuration"
    n = len(changed_keys(config))
    return f"mk3s_control: {name}, the chapter's experiment with {n} key(s) changed"


def _changed_block(config):
    from mk3s_control.config import toml_value

    rows = []
    for key, value, base in changed_keys(config):
        try:
            now, was = toml_value(value), toml_value(base)
        except ParameterError:
            now, was = repr(value), repr(base)
        rows.append(f"{key} = {now}   (chapter's experiment: {was})")
    return ("Changed from the chapter's experiment", rows)


def _title_pages(config, results, label):
    from mk3s_control.reporting.pages import text_pages

    blocks = [
        (
            "Configuration (SI units; * = an assumption of ours at its default, not in the "
            "chapter)",
            config_lines(config),
        )
    ]
    if config != default_config():
        blocks.append(_changed_block(config))
    blocks.append(
        (
            "Closed-loop metrics (simulated robot, saturating servos of eq. 4)",
            _metrics_lines(results),
        )
    )
    if "proposed" in results:
        blocks.append(plan_block(results["proposed"]))
    blocks.append(
        ("Notes (computed from this configuration and its runs)", report_notes(config, results))
    )
    return text_pages(_title(config, label), blocks)


def _corner_figures(results):
    from mk3s_control.reporting import plots

    groups: list = []
    for label, res in results.items():
        for path, members in groups:
            if path.points.shape == res.path.points.shape and np.all(
                path.points == res.path.points
            ):
                members[label] = res
                break
        else:
            groups.append((res.path, {label: res}))
    return [plots.plot_corner_zooms(members, path) for path, members in groups]


def _footer(digests: Mapping[str, str]) -> str:
    from mk3s_control.version import __version__

    if len(digests) == 1:
        return f"mk3s_control {__version__}  |  configuration {next(iter(digests.values()))}"
    inner = ", ".join(f"{label} {d}" for label, d in digests.items())
    return f"mk3s_control {__version__}  |  configurations {inner}"


def _render(
    pages: Iterable[tuple[str, Callable[[], Any]]],
    say: Callable[[int, str], None],
    first_step: int,
    path: Path,
    footer: str,
) -> int:
    """Render ``[(what, make)]`` (make -> Figure or list), number the pages, write the PDF."""
    from matplotlib.backends.backend_pdf import PdfPages

    from mk3s_control.reporting.pages import add_footer

    figs: list[Figure] = []
    k = first_step
    for what, make in pages:
        if what:
            k += 1
            say(k, what)
        out = make()
        figs += out if isinstance(out, list) else [out]
    buf = io.BytesIO()
    with PdfPages(buf, metadata=_METADATA) as pdf:
        for i, fig in enumerate(figs, start=1):
            add_footer(fig, footer, i, len(figs))
            pdf.savefig(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, buf.getvalue())
    return len(figs)


def _check_path(path: str | os.PathLike[str]) -> Path:
    path = Path(path)
    if path.suffix.lower() != ".pdf":
        raise ParameterError(f"report path must end in .pdf, got {str(path)!r}")
    return path


def _progress(progress: Progress, steps: int) -> Callable[[int, str], None]:
    def say(k: int, what: str) -> None:
        if callable(progress):
            progress(k, steps, what)
        elif progress:
            print(f"[{k}/{steps}] {what}", file=sys.stderr, flush=True)

    return say


def build_report(
    config: Config | None = None,
    path: str | os.PathLike[str] | None = None,
    *,
    progress: Progress = True,
    label: str | None = None,
) -> Path:
    """Run both methods on a configuration and write the PDF report.

    Parameters
    ----------
    config : Config, optional
        Default: the chapter's experiment.
    path : str or os.PathLike, optional
        Output file, ``.pdf``; its folder is created if missing.  Written
        atomically.  Default :data:`DEFAULT_REPORT` for the chapter's
        experiment and :data:`FALLBACK_REPORT` for any other configuration.
    progress : bool or callable, keyword-only, default True
        Print one line per step to stderr; a callable is called as
        ``progress(step, steps, what)`` instead (e.g. a progress bar).
    label : str, optional, keyword-only
        Name of the configuration in the title (the CLI gives the file name).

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
    Pages: title (configuration, what differs from the chapter's
    experiment, metrics of both methods, the plan's constraints, notes
    computed from the configuration), Fig. 6, Fig. 7, the corners with the
    tolerance band, the per-corner and saturation-interval tables, the
    contour error, joint angles and velocities (plan ``q`` against servo
    ``theta``), the taught data ``u`` against ``theta``, the compensator
    (Bode, pole-zero map, step and ramp tracking of eq. 4 and eq. 16), the
    time-optimal comparison, the model-error study, with ``[planner]
    gain_uncertainty = g`` set the price of the box (motion time for 0,
    ``g/2`` and ``g``, :func:`~mk3s_control.closedloop.robust_price.price_table`), when
    ``[real_servo]`` differs from the model the learning over
    :data:`LEARNING_TRIALS` trials (:func:`~mk3s_control.realarm.trials.run_trials`),
    and the symbolic results; a footer on every page.
    """
    from mk3s_control.closedloop.experiment import run_experiment
    from mk3s_control.closedloop.model_error import compare_compensators
    from mk3s_control.closedloop.robust_price import price_table
    from mk3s_control.outputs.metadata import config_digest
    from mk3s_control.realarm.trials import real_servo_differs
    from mk3s_control.reporting import joint_plots, plots
    from mk3s_control.reporting.pages import (
        optimal_page,
        price_page,
        robustness_page,
        symbolic_page,
    )

    config = default_config() if config is None else config
    if not isinstance(config, Config):
        raise ParameterError(f"config must be a Config, got {type(config).__name__}")
    if path is None:
        path = DEFAULT_REPORT if config == default_config() else FALLBACK_REPORT
    out = _check_path(path)
    s = config.servo
    # filled below, before _render calls the pages
    results: dict[str, ExperimentResult] = {}
    robust: list[RobustnessRow] = []
    price: list[PriceRow] = []
    pages: list[tuple[str, Callable[[], Any]]] = [
        ("title page and metrics", lambda: _title_pages(config, results, label)),
        ("Fig. 6: speed and joint accelerations", lambda: plots.plot_fig6(results)),
        ("Fig. 7: end-effector path", lambda: plots.plot_fig7(results)),
        ("corners and tolerance band", lambda: _corner_figures(results)),
        ("corner and saturation tables", lambda: table_pages(results)),
        ("contour error", lambda: plots.plot_contour_error(results)),
        ("joint angles and velocities", lambda: joint_plots.plot_joint_motion(results)),
        ("taught data", lambda: joint_plots.plot_taught_data(results)),
        (
            "compensator",
            lambda: plots.plot_compensator(
                s.position_gain[0], s.velocity_gain[0], *_real_poles(config)
            ),
        ),
        (
            "against the time-optimal planner",
            lambda: optimal_page(
                config,
                results["proposed"].planning_robot,
                results["proposed"].plan.planner_params,
            ),
        ),
        (
            "model-error table and figure",
            lambda: robustness_page(robust, ROBUST_SPREAD, ROBUST_SEED),
        ),
        ("", lambda: plots.plot_robustness(robust, config.planner.tolerance)),
        ("symbolic results", symbolic_page),
    ]
    g = config.planner.gain_uncertainty
    if not isinstance(
        g, str
    ):  # the price of the stated box: plans for 0, g/2 and g ("none": a str)
        pages[-1:-1] = [
            ("price of the gain uncertainty", lambda: price_page(price)),
            ("", lambda: plots.plot_price(price)),
        ]
    if real_servo_differs(config):
        pages.insert(-1, (f"learning over {LEARNING_TRIALS} trials", lambda: _learning(config)))
    steps = 3 + sum(1 for what, _ in pages if what)
    say = _progress(progress, steps)
    for k, method in enumerate(("proposed", "conventional"), start=1):
        say(k, f"planning and simulating the {method} method")
        results[method] = run_experiment(config, method=method)
    say(3, f"compensators under model error ({ROBUST_SAMPLES} real servos each)")
    robust[:] = compare_compensators(
        config, samples=ROBUST_SAMPLES, spread=ROBUST_SPREAD, seed=ROBUST_SEED
    )
    price[:] = [] if isinstance(g, str) else price_table(config, gains=(0.0, g / 2, g))
    n = _render(pages, say, 3, out, _footer({"": config_digest(config)}))
    if progress and not callable(progress):
        print(f"wrote {out} ({n} pages)", file=sys.stderr, flush=True)
    return out


def _learning(config):
    from mk3s_control.realarm.trials import run_trials, trial_setup
    from mk3s_control.reporting.learning_plots import plot_learning

    setup = trial_setup(config)
    records = run_trials(config, LEARNING_TRIALS, setup=setup)
    return plot_learning(records, setup.plan.trajectory, config.planner.tolerance)


def _real_poles(config):
    p = config.poles
    return p.mu1, p.mu2, p.gamma


def build_comparison_report(
    configs: Mapping[str, Config],
    path: str | os.PathLike[str] = FALLBACK_REPORT,
    *,
    progress: Progress = True,
) -> Path:
    """Run several configurations and write one PDF that compares them.

    Parameters
    ----------
    configs : dict of str to Config
        Label (e.g. the file name, :func:`file_labels`) to configuration, in
        the order to show; at least two.  Each runs its own
        ``[planner] method``.
    path : str or os.PathLike, default "mk3s-report.pdf"
        Output file, ``.pdf``; written atomically.
    progress : bool or callable, keyword-only, default True
        Print one line per step to stderr; a callable is called as
        ``progress(step, steps, what)`` instead.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ParameterError
        For fewer than two configurations, a bad path, or a run that fails
        (the message names its label).

    Notes
    -----
    Pages: the configurations (their digests and the keys in which they
    differ), the metrics side by side and each one's notes; Fig. 6 and
    Fig. 7 with one entry per configuration; the corners (one page per
    objective path); the per-corner and saturation tables; the contour
    error; joint angles and velocities; taught data.
    """
    from mk3s_control.closedloop.experiment import run_experiment
    from mk3s_control.exceptions import Mk3sError
    from mk3s_control.outputs.metadata import config_digest
    from mk3s_control.reporting import joint_plots, plots

    if not isinstance(configs, dict) or len(configs) < 2:
        raise ParameterError("a comparison needs a dict of at least two labelled configurations")
    for label, cfg in configs.items():
        if not isinstance(cfg, Config):
            raise ParameterError(f"configs[{label!r}] must be a Config, got {type(cfg).__name__}")
    out = _check_path(path)
    results: dict[str, ExperimentResult] = {}  # filled below, before _render calls the pages
    pages: list[tuple[str, Callable[[], Any]]] = [
        ("comparison title page", lambda: _comparison_title(configs, results)),
        ("Fig. 6: speed and joint accelerations", lambda: plots.plot_fig6(results)),
        ("Fig. 7: end-effector path", lambda: plots.plot_fig7(results)),
        ("corners and tolerance band", lambda: _corner_figures(results)),
        ("corner and saturation tables", lambda: table_pages(results)),
        ("contour error", lambda: plots.plot_contour_error(results)),
        ("joint angles and velocities", lambda: joint_plots.plot_joint_motion(results)),
        ("taught data", lambda: joint_plots.plot_taught_data(results)),
    ]
    steps = len(configs) + len(pages)
    say = _progress(progress, steps)
    for k, (label, cfg) in enumerate(configs.items(), start=1):
        say(k, f"planning and simulating {label} ({cfg.planner.method})")
        try:
            results[label] = run_experiment(cfg)
        except Mk3sError as exc:
            raise type(exc)(f"{label}: {exc}") from None
    digests = {label: config_digest(cfg) for label, cfg in configs.items()}
    n = _render(pages, say, len(configs), out, _footer(digests))
    if progress and not callable(progress):
        print(f"wrote {out} ({n} pages)", file=sys.stderr, flush=True)
    return out


def _comparison_title(configs, results):
    from mk3s_control.config import toml_value
    from mk3s_control.outputs.metadata import config_digest
    from mk3s_control.reporting.pages import text_pages

    labels = list(configs)
    cfgs = list(configs.values())
    info = [
        f"{label}: configuration {config_digest(cfg)}, {cfg.planner.method} planner, "
        f"{cfg.compensator.kind} compensator"
        + (" (the chapter's experiment)" if cfg == default_config() else "")
        for label, cfg in configs.items()
    ]
    differ = []
    for key in all_keys():
        values = [c.get_key(key) for c in cfgs]
        if any(v != values[0] for v in values[1:]):
            shown = []
            for label, value in zip(labels, values, strict=True):
                try:
                    shown.append(f"{label} = {toml_value(value)}")
                except ParameterError:
                    shown.append(f"{label} = {value!r}")
            differ += textwrap.wrap(f"{key}: " + ";  ".join(shown), _WIDTH)
    blocks = [
        ("Configurations", info),
        ("Keys that differ", differ or ["none: the configurations are equal"]),
        (
            "Closed-loop metrics (simulated robot, saturating servos of eq. 4)",
            _metrics_lines(results),
        ),
    ]
    for label, cfg in configs.items():
        res = results[label]
        notes = report_notes(cfg, {res.method: res}, general=False)
        blocks.append((f"Notes on {label}", notes))
    blocks.append(("Note", textwrap.wrap(_CORNER_NOTE, _WIDTH)))
    return text_pages("mk3s_control: comparison of " + ", ".join(labels), blocks)
