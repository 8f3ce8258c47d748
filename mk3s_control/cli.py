"""Command line interface ``mk3s-control``.

Errors on bad input are one line on stderr and exit status 2, never a
traceback.
"""

from __future__ import annotations

import argparse
import sys

from .choices import METHODS
from .exceptions import Mk3sError
from .export import EXPORT_FORMATS, SIGNALS

__all__ = ["main"]


def _cmd_models(args) -> int:
    import numpy as np

    from .analysis import flat_bandwidth
    from .compensator import goto_coefficients, residual_lag, tracking_tf
    from .servo import servo_tf

    kp, kv, mu1, mu2, gamma = args.kp, args.kv, args.mu1, args.mu2, args.gamma
    if args.json:
        from .metadata import models_document

        _print_json(models_document(kp, kv, mu1, mu2, gamma))
        return 0
    c = goto_coefficients(kp, kv, mu1, mu2, gamma)
    g = servo_tf(kp, kv)
    t = tracking_tf(kp, kv, mu1, mu2, gamma)
    zeta = np.sqrt(kv / kp) / 2
    lag = residual_lag(kp, kv, mu1, mu2, gamma)
    lines = [
        f"Joint servo, eq. (4):  G(s) = {kp * kv:g} / (s^2 + {kv:g} s + {kp * kv:g})",
        f"  natural frequency {np.sqrt(kp * kv):.4g} rad/s, damping ratio {zeta:.4g}, "
        f"low-frequency lag 1/Kp = {1e3 / kp:.4g} ms",
        f"Goto compensator, eq. (16), mu1 = {mu1:g}, mu2 = {mu2:g}, gamma = {gamma:g} rad/s:",
        f"  a3 = {c.a3:.6g}   a2 = {c.a2:.6g}   a1 = {c.a1:.6g}   a0 = {c.a0:.6g}",
        "  F(0) = +1 (the chapter's leading minus is a misprint, see mk3s_control.symbolic)",
        f"Tracking system T = G F = ({c.P:.6g} s + {c.Q:.6g}) / ((s - mu1)(s - mu2)(s - gamma))",
        f"  zero at {-c.Q / c.P:.4g} rad/s, residual lag {1e3 * lag:.4g} ms, "
        f"|T(jw)| within 1 % of 1 up to {flat_bandwidth(t):.4g} rad/s "
        f"(servo alone: {flat_bandwidth(g):.4g} rad/s)",
    ]
    print("\n".join(lines))
    return 0


class _OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line on stderr, exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _load(args):
    from .config import default_config, load_config

    return default_config() if args.config is None else load_config(args.config)


def _print_json(doc) -> None:
    sys.stdout.write(_json_text(doc))


def _method(args, config):
    return args.method if args.method is not None else config.planner.method


def _cmd_config(args) -> int:
    from .config import config_to_toml

    sys.stdout.write(config_to_toml())
    return 0


def _cmd_plan(args) -> int:
    from .experiment import plan_experiment
    from .fileio import output_directory

    config = _load(args)
    method = _method(args, config)
    res = plan_experiment(config, method=method)
    with output_directory(args.output, overwrite=args.overwrite) as tmp:
        res.trajectory.to_csv(tmp / "trajectory.csv", taught=res.taught)
        _write_sidecar(tmp, res)
    print(
        f"{method}: {len(res.trajectory)} samples, motion time {res.trajectory.duration:.3f} s, "
        f"max path deviation {1e3 * res.constraints.max_deviation:.4f} mm "
        f"-> {args.output}/trajectory.csv"
    )
    return 0


def _write_sidecar(folder, res) -> None:
    import json

    from .export import trajectory_sidecar

    doc = trajectory_sidecar(res.trajectory, config=res.config, method=res.method)
    (folder / "trajectory.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")


def _cmd_report(args) -> int:
    from pathlib import Path

    from .config import load_config
    from .report import build_comparison_report, build_report, default_report_path, file_labels

    output = args.output or default_report_path(args.config)
    if len(args.config) > 1:
        labels = file_labels(args.config)
        configs = {k: load_config(p) for k, p in zip(labels, args.config, strict=True)}
        out = build_comparison_report(configs, output, progress=not args.quiet)
    else:
        args.config = args.config[0] if args.config else None
        label = Path(args.config).name if args.config else None
        out = build_report(_load(args), output, progress=not args.quiet, label=label)
    print(out)
    return 0


def _summary_table(results) -> str:
    from .metrics import summary_table

    return "\n".join(summary_table({r.method: r.metrics for r in results}))


def _cmd_simulate(args) -> int:
    from .experiment import run_experiment
    from .fileio import output_directory

    config = _load(args)
    method = _method(args, config)
    from .metadata import metrics_document, response_csv

    res = run_experiment(config, method=method)
    results = [res]
    if not args.no_compare:
        other = "conventional" if method == "proposed" else "proposed"
        results.append(run_experiment(config, method=other))
    metrics = metrics_document(results)
    with output_directory(args.output, overwrite=args.overwrite) as tmp:
        taught = res.closed_loop.u[: len(res.trajectory)]
        res.trajectory.to_csv(tmp / "trajectory.csv", taught=taught)
        _write_sidecar(tmp, res)
        (tmp / "response.csv").write_text(response_csv(res), encoding="utf-8")
        (tmp / "metrics.json").write_text(_json_text(metrics), encoding="utf-8")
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


def _json_text(doc) -> str:
    import json

    return json.dumps(doc, indent=2) + "\n"


def _cmd_export(args) -> int:
    from .export import export_trajectory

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
    from .sweep import SweepInterrupted, load_sweep_spec, run_sweep

    if args.scheduler is not None and args.workers is not None:
        print("mk3s-control: error: give --workers or --scheduler, not both", file=sys.stderr)
        return 2
    spec = load_sweep_spec(args.spec)
    try:
        res = run_sweep(
            spec,
            args.output,
            workers=args.workers,
            scheduler=args.scheduler,
            force=args.force,
            progress=not args.quiet,
            connect_timeout=args.timeout,
        )
    except SweepInterrupted as exc:
        print(
            f"mk3s-control: interrupted; {exc.done} of {exc.total} settings are in "
            f"{exc.path}; rerun the same command to resume",
            file=sys.stderr,
        )
        return 130
    ok, feasible = len(res.ok()), sum(r["feasible"] for r in res.rows)
    print(
        f"{len(res)} settings ({res.new} run now, {len(res) - res.new} resumed): {ok} ran, "
        f"{len(res) - ok} failed, {feasible} feasible -> {args.output}/results.csv, "
        f"{args.output}/summary.pdf"
    )
    best = res.best(1)
    if best:
        b = best[0]
        vals = ", ".join(
            f"{c} = {b[c]:g}" if isinstance(b[c], float) else f"{c} = {b[c]}"
            for c in spec.parameter_columns
        )
        print(
            f"best: {vals}: motion time {b['motion_time_s']:.3f} s, max contour error "
            f"{1e3 * b['max_contour_error_m']:.3f} mm"
        )
    else:
        print("best: no setting is feasible (no saturation and contour error <= tolerance)")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="mk3s-control",
        description="Trajectory planning and Goto delay compensation for the Performer MK-3s.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    models = sub.add_parser("models", help="print the servo, compensator and tracking models")
    models.add_argument("--kp", type=float, default=15.0, help="position gain Kp [1/s] (15)")
    models.add_argument("--kv", type=float, default=15.0, help="velocity gain Kv [1/s] (15)")
    models.add_argument("--mu1", type=float, default=-60.0, help="regulator pole [rad/s] (-60)")
    models.add_argument("--mu2", type=float, default=-60.0, help="regulator pole [rad/s] (-60)")
    models.add_argument("--gamma", type=float, default=-200.0, help="observer pole [rad/s] (-200)")
    models.add_argument("--json", action="store_true", help="print the models as JSON")
    models.set_defaults(func=_cmd_models)

    cfg = sub.add_parser("config", help="print the default configuration (TOML)")
    cfg.set_defaults(func=_cmd_config)

    for name, func, help_ in (
        ("plan", _cmd_plan, "plan a trajectory; writes DIR/trajectory.csv"),
        (
            "simulate",
            _cmd_simulate,
            "plan, compensate and simulate; writes trajectory.csv, response.csv, metrics.json",
        ),
    ):
        p = sub.add_parser(name, help=help_)
        p.add_argument("config", nargs="?", help="TOML configuration (default: the chapter's)")
        p.add_argument("-o", "--output", default="results", help="output directory (results)")
        p.add_argument("--method", choices=METHODS, help="override [planner] method")
        p.add_argument(
            "--overwrite",
            action="store_true",
            help="replace an output directory not written by mk3s-control",
        )
        if name == "simulate":
            p.add_argument(
                "--no-compare", action="store_true", help="do not run the other method too"
            )
            p.add_argument(
                "--json", action="store_true", help="print the metrics (metrics.json) on stdout"
            )
        p.set_defaults(func=func)

    rep = sub.add_parser("report", help="write the PDF report (both methods, all figures)")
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
    rep.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")
    rep.set_defaults(func=_cmd_report)

    sw = sub.add_parser(
        "sweep",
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
        "--force", action="store_true", help="discard results of a different spec in DIR"
    )
    sw.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_cmd_sweep)

    ex = sub.add_parser(
        "export", help="convert a trajectory.csv to npz or ROS JointTrajectory JSON"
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
    return parser


def main(argv=None) -> int:
    """Run the command line interface.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        Exit status: 0 on success, 2 on bad input.
    """
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except Mk3sError as exc:
        print(f"mk3s-control: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"mk3s-control: error: {exc.strerror or exc}: {exc.filename or ''}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("mk3s-control: interrupted; no output was changed", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
