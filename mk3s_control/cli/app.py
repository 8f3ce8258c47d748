"""Command line interface ``mk3s-control``.

Exit status: 0 success; 1 a plan that cannot be made (``PlanningError``,
the reason on stderr) or learning trials that broke their promise
(``learn --trials``); 2 bad input or usage (a wrong key or value, a run
over a limit of :mod:`mk3s_control.closedloop.limits`, an output path that cannot be
written; also out of memory or a numerical breakdown, naming the input);
3 an output could not be written at the end (e.g. a full disk); 130 Ctrl-C;
143 SIGTERM.  Every error is one line on stderr, never a traceback.  Every
subcommand takes ``-q`` (errors only, no progress) and ``-v`` / ``-vv``
(info / debug lines, through :mod:`logging`); progress bars show only when
stderr is a terminal.
"""

from __future__ import annotations

import argparse
import re
import signal
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NoReturn, cast

from mk3s_control.choices import METHODS
from mk3s_control.cli import learn as learn_cli
from mk3s_control.cli.console import SIGNAL as _SIGNAL
from mk3s_control.cli.console import install_signals, log, setup_logging
from mk3s_control.exceptions import Mk3sError, ParameterError, PlanningError
from mk3s_control.outputs.export import EXPORT_FORMATS, SIGNALS

if TYPE_CHECKING:
    from mk3s_control.config import Config

__all__ = ["EXIT_CODES", "main"]

#: Exit status of ``mk3s-control`` -> meaning.
EXIT_CODES = {
    0: "success",
    1: "a plan that cannot be made (PlanningError), or learning trials that broke a promise",
    2: "bad input or usage",
    3: "an output could not be written (e.g. disk full)",
    130: "interrupted (Ctrl-C)",
    143: "terminated (SIGTERM)",
}


def _cmd_models(args) -> int:
    import numpy as np

    from mk3s_control.models.compensator import goto_coefficients, residual_lag, tracking_tf
    from mk3s_control.models.frequency import flat_bandwidth
    from mk3s_control.models.servo import servo_tf

    kp, kv, mu1, mu2, gamma = args.kp, args.kv, args.mu1, args.mu2, args.gamma
    given = f"--kp {kp:g} --kv {kv:g} --mu1 {mu1:g} --mu2 {mu2:g} --gamma {gamma:g}"
    try:
        with np.errstate(all="raise"):
            c = goto_coefficients(kp, kv, mu1, mu2, gamma)  # validates the inputs first
            g = servo_tf(kp, kv)
            t = tracking_tf(kp, kv, mu1, mu2, gamma)
            zeta = np.sqrt(kv / kp) / 2
            lag = residual_lag(kp, kv, mu1, mu2, gamma)
            bands = flat_bandwidth(t), flat_bandwidth(g)
            numbers = [kp * kv, c.a0, c.a1, c.a2, c.a3, c.P, c.Q, lag, zeta, *bands]
    except (OverflowError, FloatingPointError, ZeroDivisionError, np.linalg.LinAlgError) as exc:
        raise ParameterError(
            f"the models of {given} cannot be computed in float64 ({exc}); use gains and "
            "poles of moderate size"
        ) from None
    if not all(np.isfinite(x) or np.isinf(x) and x > 0 for x in numbers):
        raise ParameterError(f"the models of {given} overflow float64; use smaller values")
    if args.json:
        from mk3s_control.outputs.metadata import models_document

        _print_json(models_document(kp, kv, mu1, mu2, gamma))
        return 0
    lines = [
        f"Joint servo, eq. (4):  G(s) = {kp * kv:g} / (s^2 + {kv:g} s + {kp * kv:g})",
        f"  natural frequency {np.sqrt(kp * kv):.4g} rad/s, damping ratio {zeta:.4g}, "
        f"low-frequency lag 1/Kp = {1e3 / kp:.4g} ms",
        f"Goto compensator, eq. (16), mu1 = {mu1:g}, mu2 = {mu2:g}, gamma = {gamma:g} rad/s:",
        f"  a3 = {c.a3:.6g}   a2 = {c.a2:.6g}   a1 = {c.a1:.6g}   a0 = {c.a0:.6g}",
        "  F(0) = +1 (the chapter's leading minus is a misprint, see "
        "mk3s_control.models.symbolic)",
        f"Tracking system T = G F = ({c.P:.6g} s + {c.Q:.6g}) / ((s - mu1)(s - mu2)(s - gamma))",
        f"  zero at {-c.Q / c.P:.4g} rad/s, residual lag {1e3 * lag:.4g} ms, "
        f"|T(jw)| within 1 % of 1 up to {bands[0]:.4g} rad/s "
        f"(servo alone: {bands[1]:.4g} rad/s)",
    ]
    print("\n".join(lines))
    return 0


def _json_text(doc) -> str:
    import json

    return json.dumps(doc, indent=2) + "\n"


def _print_json(doc) -> None:
    sys.stdout.write(_json_text(doc))


def _write_sidecar(folder, res) -> None:
    from mk3s_control.outputs.export import trajectory_sidecar

    doc = trajectory_sidecar(res.trajectory, config=res.config, method=res.method)
    (folder / "trajectory.json").write_text(_json_text(doc), encoding="utf-8")


def _method(args, config):
    return args.method if args.method is not None else config.planner.method


def _load(args):
    from mk3s_control.config import default_config, load_config

    config = default_config() if args.config is None else load_config(args.config)
    if getattr(args, "max_samples", None) is not None:
        config = config.replace_key("simulation.max_samples", args.max_samples)
    args.loaded_config = config  # for the messages of main()
    return config


def _cmd_config(args) -> int:
    from mk3s_control.config import config_to_toml

    sys.stdout.write(config_to_toml())
    return 0


def _estimate(config, method):
    from mk3s_control.closedloop.limits import LONG_RUN_SAMPLES, check_work

    est = check_work(config, method)
    if est.samples > LONG_RUN_SAMPLES:
        log.warning(
            "note: a long run (%s): >= %s samples, %.0f x the chapter's experiment",
            method,
            f"{est.samples:,}",
            est.samples / 6_800,
        )
    log.info(
        "%s: estimated >= %d samples, %d via points, %d path points, >= %.3g MB",
        method,
        est.samples,
        est.via_points,
        est.path_points,
        est.memory_bytes / 1e6,
    )
    return est


def _cmd_plan(args) -> int:
    from mk3s_control.closedloop.experiment import plan_experiment
    from mk3s_control.fileio import prepare_output_folder

    config = _load(args)
    method = _method(args, config)
    out = prepare_output_folder(
        args.output,
        ("trajectory.csv", "trajectory.json"),
        command="plan",
        force=args.force,
        invalidates=("response.csv", "metrics.json"),
    )
    _estimate(config, method)
    res = plan_experiment(config, method=method)
    with out.write() as tmp:
        res.trajectory.to_csv(tmp / "trajectory.csv", taught=res.taught)
        _write_sidecar(tmp, res)
    print(
        f"{method}: {len(res.trajectory)} samples, motion time {res.trajectory.duration:.3f} s, "
        f"max path deviation {1e3 * res.constraints.max_deviation:.4f} mm "
        f"-> {args.output}/trajectory.csv"
    )
    if res.fallbacks:
        print(
            f"time-optimal fallback for {len(res.fallbacks)} via-point run(s) that would have "
            f"left the tube: {', '.join(res.fallbacks)}"
        )
    return 0


def _report_progress(args):
    """Return a tqdm bar with an ETA over the report's steps (quiet off a terminal)."""
    if args.quiet:
        return False, None
    from tqdm import tqdm

    bar = tqdm(total=1, desc="report", unit="step", file=sys.stderr, disable=None, leave=False)

    def step(k, steps, what):
        bar.total = steps
        bar.n = k - 1
        bar.set_postfix_str(what, refresh=False)
        bar.refresh()
        log.info("[%d/%d] %s", k, steps, what)

    return step, bar


def _cmd_report(args) -> int:
    from pathlib import Path

    from mk3s_control.config import load_config
    from mk3s_control.fileio import check_writable, clean_stale_temporaries
    from mk3s_control.reporting.report import (
        build_comparison_report,
        build_report,
        default_report_path,
        file_labels,
    )

    path = Path(args.output) if args.output else default_report_path(args.config)
    if path.suffix.lower() != ".pdf":
        raise ParameterError(f"report path must end in .pdf, got {str(path)!r}")
    folder = check_writable(path.parent if str(path.parent) else Path("."), what="report folder")
    clean_stale_temporaries(folder, path.name)
    configs: dict[str | None, Config]  # one unlabelled configuration: the chapter's
    if len(args.config) > 1:
        labels = file_labels(args.config)
        configs = {k: load_config(c) for k, c in zip(labels, args.config, strict=True)}
    else:
        args.config = args.config[0] if args.config else None
        label = Path(args.config).name if args.config else None
        configs = {label: _load(args)}
    for config in configs.values():
        _estimate(config, "proposed")
        _estimate(config, "conventional")
    step, bar = _report_progress(args)
    try:
        if len(configs) > 1:
            # file_labels gives every configuration a str label
            out = build_comparison_report(cast("dict[str, Config]", configs), path, progress=step)
        else:
            ((label, config),) = configs.items()
            out = build_report(config, path, progress=step, label=label)
    finally:
        if bar is not None:
            bar.close()
    print(out)
    return 0


def _summary_table(results) -> str:
    from mk3s_control.closedloop.metrics import summary_table

    return "\n".join(summary_table({r.method: r.metrics for r in results}))


def _cmd_simulate(args) -> int:
    from mk3s_control.closedloop.experiment import run_experiment
    from mk3s_control.closedloop.promises import promise_violations
    from mk3s_control.fileio import prepare_output_folder
    from mk3s_control.outputs.metadata import metrics_document, response_csv

    config = _load(args)
    method = _method(args, config)
    files = ("trajectory.csv", "trajectory.json", "response.csv", "metrics.json")
    out = prepare_output_folder(args.output, files, command="simulate", force=args.force)
    other = "conventional" if method == "proposed" else "proposed"
    methods = (method,) if args.no_compare else (method, other)
    for m in methods:
        _estimate(config, m)
    results = [run_experiment(config, method=m) for m in methods]
    res = results[0]
    broken = promise_violations(res)
    metrics = metrics_document(
        results,
        extra={"within_constraints": not broken, "constraint_violations": list(broken)},
    )
    with out.write() as tmp:
        taught = res.closed_loop.u[: len(res.trajectory)]
        res.trajectory.to_csv(tmp / "trajectory.csv", taught=taught)
        _write_sidecar(tmp, res)
        (tmp / "response.csv").write_text(response_csv(res), encoding="utf-8")
        (tmp / "metrics.json").write_text(_json_text(metrics), encoding="utf-8")
    if broken:
        log.warning("warning: the %s run broke its constraints: %s", method, "; ".join(broken))
    if args.json:
        _print_json(metrics)
        return 0
    results.sort(key=lambda r: r.method != "proposed")
    print(
        f"compensator: {config.compensator.kind}, tolerance "
        f"{1e3 * config.planner.tolerance:g} mm; files for {method} in {args.output}/"
    )
    print(_summary_table(results))
    return 0


def _cmd_identify(args) -> int:
    from mk3s_control.cli.identify import identify_file

    out, lines = identify_file(args.log, args.config, args.output, max_delay=args.max_delay)
    print(f"identified from {args.log}:")
    print("\n".join(lines))
    print(f"wrote {out}")
    return 0


def _cmd_export(args) -> int:
    from mk3s_control.outputs.export import export_trajectory

    names = args.joint_names.split(",") if args.joint_names else None
    out = export_trajectory(
        args.trajectory, args.output, fmt=args.format, signal=args.signal, joint_names=names
    )
    print(out)
    return 0


def _positive_int(text):
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return n


def _positive_float(text):
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}") from None
    if not x > 0 or x == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return x


def _cmd_sweep(args) -> int:
    from mk3s_control.fileio import check_writable
    from mk3s_control.sweep import SweepInterrupted, load_sweep_spec, run_sweep, summary_lines

    if args.scheduler is not None and args.workers is not None:
        raise ParameterError("give --workers or --scheduler, not both")
    check_writable(args.output)
    spec = load_sweep_spec(args.spec, max_settings=args.max_settings)
    try:
        res = run_sweep(
            spec,
            args.output,
            workers=args.workers,
            scheduler=args.scheduler,
            force=args.force,
            progress=not args.quiet,
            connect_timeout=args.timeout,
            max_settings=args.max_settings,
        )
    except SweepInterrupted as exc:
        _SIGNAL.setdefault(
            "message",
            (
                f"interrupted; {exc.done} of {exc.total} settings are in {exc.path}; rerun the "
                "same command to resume"
            ),
        )
        raise
    ok, feasible = len(res.ok()), sum(r["feasible"] for r in res.rows)
    print(
        f"{len(res)} settings ({res.new} run now, {len(res) - res.new} resumed): {ok} ran, "
        f"{len(res) - ok} failed, {feasible} feasible -> {args.output}/results.csv, "
        f"{args.output}/summary.pdf"
    )
    print("\n".join(summary_lines(res)))
    return 0


class _OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line on stderr, exit status 2.

    Negative numbers in any notation (``--mu1 -1e3``, ``-.5``, ``-inf``) are
    values, not options.
    """

    def __init__(self, *a: Any, **kw: Any) -> None:
        super().__init__(*a, **kw)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE
        )

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _common() -> _OneLineParser:
    # the class of the subparsers it is a parent of (its actions are copied; it never parses)
    common = _OneLineParser(add_help=False)
    g = common.add_argument_group("output")
    g.add_argument(
        "-q", "--quiet", action="store_true", help="errors only: no progress, no warnings"
    )
    g.add_argument(
        "-v", "--verbose", action="count", default=0, help="info lines (-vv: debug) on stderr"
    )
    return common


def _force(p, help_):
    p.add_argument("--force", action="store_true", help=help_)
    # the name of earlier versions, kept working
    p.add_argument("--overwrite", dest="force", action="store_true", help=argparse.SUPPRESS)


def _max_samples(p):
    p.add_argument(
        "--max-samples",
        type=_positive_int,
        metavar="N",
        help="limit on a run's samples and via points ([simulation] max_samples, 2000000)",
    )


def _parser() -> argparse.ArgumentParser:
    from mk3s_control.version import __version__

    parser = _OneLineParser(
        prog="mk3s-control",
        description="Trajectory planning and Goto delay compensation for the Performer MK-3s.",
        epilog="exit status: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items()),
    )
    parser.add_argument("--version", action="version", version=f"mk3s-control {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_OneLineParser)
    common = _common()
    models = sub.add_parser(
        "models", parents=[common], help="print the servo, compensator and tracking models"
    )
    models.add_argument("--kp", type=float, default=15.0, help="position gain Kp [1/s] (15)")
    models.add_argument("--kv", type=float, default=15.0, help="velocity gain Kv [1/s] (15)")
    models.add_argument("--mu1", type=float, default=-60.0, help="regulator pole [rad/s] (-60)")
    models.add_argument("--mu2", type=float, default=-60.0, help="regulator pole [rad/s] (-60)")
    models.add_argument("--gamma", type=float, default=-200.0, help="observer pole [rad/s] (-200)")
    models.add_argument("--json", action="store_true", help="print the models as JSON")
    models.set_defaults(func=_cmd_models)

    cfg = sub.add_parser("config", parents=[common], help="print the default configuration (TOML)")
    cfg.set_defaults(func=_cmd_config)

    for name, func, help_ in (
        ("plan", _cmd_plan, "plan a trajectory; writes DIR/trajectory.csv"),
        (
            "simulate",
            _cmd_simulate,
            "plan, compensate and simulate; writes trajectory.csv, response.csv, metrics.json",
        ),
    ):
        p = sub.add_parser(name, parents=[common], help=help_)
        p.add_argument("config", nargs="?", help="TOML configuration (default: the chapter's)")
        p.add_argument(
            "-o",
            "--output",
            default="results",
            help="output directory (results); only the files this command writes are replaced",
        )
        p.add_argument("--method", choices=METHODS, help="override [planner] method")
        _force(
            p,
            "replace files of the same names not written by mk3s-control"
            + (
                "; remove an earlier simulate's response.csv and metrics.json"
                if name == "plan"
                else ""
            ),
        )
        _max_samples(p)
        if name == "simulate":
            p.add_argument(
                "--no-compare", action="store_true", help="do not run the other method too"
            )
            p.add_argument(
                "--json", action="store_true", help="print the metrics (metrics.json) on stdout"
            )
        p.set_defaults(func=func)

    rep = sub.add_parser(
        "report", parents=[common], help="write the PDF report (both methods, all figures)"
    )
    rep.add_argument(
        "config",
        nargs="*",
        help="TOML configuration (default: the chapter's); several: one PDF comparing them",
    )
    rep.add_argument(
        "-o",
        "--output",
        help="PDF file (default: CONFIG's name with .pdf beside it; ./mk3s-report.pdf for "
        "several; reports/seed-experiment.pdf without CONFIG)",
    )
    _max_samples(rep)
    rep.set_defaults(func=_cmd_report)

    sw = sub.add_parser(
        "sweep",
        parents=[common],
        help="run a parameter sweep; writes DIR/results.csv and DIR/summary.pdf (resumable)",
    )
    sw.add_argument("spec", help="sweep specification (TOML; see mk3s_control.sweep)")
    sw.add_argument("-o", "--output", required=True, help="output directory")
    sw.add_argument(
        "--workers",
        type=_positive_int,
        help="local worker processes (default: the cores available; 1 = this process)",
    )
    sw.add_argument(
        "--scheduler", metavar="ADDRESS", help="Dask scheduler address, e.g. tcp://host:8786"
    )
    sw.add_argument(
        "--timeout",
        type=_positive_float,
        default=5.0,
        help="seconds to wait for the Dask scheduler (5)",
    )
    sw.add_argument(
        "--max-settings",
        type=_positive_int,
        metavar="N",
        help="limit on the settings of the sweep (1000000)",
    )
    _force(sw, "write into a folder that holds no sweep, or discard a different spec's results")
    sw.set_defaults(func=_cmd_sweep)

    learn = sub.add_parser(
        "learn",
        parents=[common],
        help="learning over trials: the next taught data from a run log, or N simulated trials",
    )
    learn_cli.add_arguments(learn)
    _force(learn, "replace files of the same names not written by mk3s-control")
    learn.set_defaults(func=learn_cli.cmd_learn)

    ex = sub.add_parser(
        "export",
        parents=[common],
        help="convert a trajectory.csv to npz or ROS JointTrajectory JSON",
    )
    ex.add_argument("trajectory", help="trajectory CSV file (of plan or simulate)")
    ex.add_argument("--format", choices=EXPORT_FORMATS, required=True, help="output format")
    ex.add_argument("-o", "--output", required=True, help="output file")
    ex.add_argument(
        "--signal",
        choices=SIGNALS,
        help="joint-trajectory: the plan q (default; for a controller with its own servo "
        "loop) or the taught data u (for the configured servo model)",
    )
    ex.add_argument("--joint-names", help="three comma-separated joint names (joint1,...)")
    ex.set_defaults(func=_cmd_export)

    ide = sub.add_parser(
        "identify",
        parents=[common],
        help="fit the servos (Kp, Kv, delay, limit) to a run log; writes a configuration",
    )
    ide.add_argument("log", help="run log CSV: t,u1,u2,u3,theta1,theta2,theta3 (response.csv)")
    ide.add_argument(
        "config", nargs="?", help="TOML configuration of the run (default: chapter's)"
    )
    ide.add_argument("-o", "--output", required=True, help="the fitted configuration (TOML)")
    ide.add_argument(
        "--max-delay", type=_positive_int, default=10, help="largest delay searched [samples] (10)"
    )
    ide.set_defaults(func=_cmd_identify)
    return parser


def _input_text(args) -> str:
    """Which input a failure belongs to: the configuration and the run's estimated size."""
    where = getattr(args, "config", None) or getattr(args, "spec", None) or "the default"
    text = f"configuration {where!r}" if where != "the default" else "the default configuration"
    cfg = getattr(args, "loaded_config", None)
    if cfg is not None:
        try:
            from mk3s_control.closedloop.limits import estimate_work

            est = estimate_work(cfg)
            text += (
                f" (estimated >= {est.samples:,} samples at planner.sample_time = "
                f"{cfg.planner.sample_time:g} s, {est.via_points:,} via points, "
                f"{len(cfg.path.points)} path points)"
            )
        except Exception:  # noqa: BLE001 - only for the message
            pass
    return text


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line interface.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        Exit status (see :data:`EXIT_CODES`): 0 success, 1 a plan that
        cannot be made, 2 bad input or usage, 3 an output not written,
        130 Ctrl-C, 143 SIGTERM.
    """
    import numpy as np

    _SIGNAL.clear()
    previous = install_signals()
    args = None
    restore = None
    try:
        args = _parser().parse_args(argv)
        restore = setup_logging(args.quiet, args.verbose)
        return args.func(args)
    except KeyboardInterrupt:
        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                signal.signal(s, signal.SIG_IGN)
            except ValueError:
                break
        signum = _SIGNAL.get("signal", signal.SIGINT)
        what = "terminated" if signum == signal.SIGTERM else "interrupted"
        text = _SIGNAL.get("message", f"{what}; finished outputs kept, none half-written")
        if signum == signal.SIGTERM:
            text = text.replace("interrupted", "terminated", 1)
        print(f"mk3s-control: {text}", file=sys.stderr)
        return 128 + int(signum)
    except PlanningError as exc:
        print(f"mk3s-control: error: no plan: {exc}", file=sys.stderr)
        return 1
    except Mk3sError as exc:
        print(f"mk3s-control: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print(
            f"mk3s-control: error: out of memory running {_input_text(args)}; lower "
            "[simulation] max_samples (or the sample count) and rerun",
            file=sys.stderr,
        )
        return 2
    except (np.linalg.LinAlgError, FloatingPointError, OverflowError) as exc:
        msg = " ".join(str(exc).split())
        print(
            f"mk3s-control: error: numerical breakdown ({type(exc).__name__}: {msg}) running "
            f"{_input_text(args)}; its values are too extreme to compute",
            file=sys.stderr,
        )
        return 2
    except BrokenPipeError:  # stdout closed early (e.g. piped into head): not an error of ours
        try:
            import os

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no flush error
        except (OSError, ValueError):
            pass
        return 141
    except OSError as exc:
        name = f": {exc.filename}" if exc.filename else ""
        print(f"mk3s-control: error: {exc.strerror or exc}{name}", file=sys.stderr)
        return 3
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        if restore is not None:
            restore()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
