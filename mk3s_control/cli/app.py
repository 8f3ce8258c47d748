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
import time
from collections.abc import Sequence
from typing import Any, NoReturn

from mk3s_control.choices import METHODS
from mk3s_control.cli import commission as commission_cli
from mk3s_control.cli import export, identify, path, report, run, sweep
from mk3s_control.cli import learn as learn_cli
from mk3s_control.cli.console import SIGNAL as _SIGNAL
from mk3s_control.cli.console import finish_logging, install_signals, log, plain, setup_logging
from mk3s_control.exceptions import Mk3sError, PlanningError
from mk3s_control.outputs.export import EXPORT_FORMATS, SIGNALS

__all__ = ["EXIT_CODES", "main"]

#: Exit status of ``mk3s-control`` -> meaning.
EXIT_CODES = {
    0: "success",
    1: "a plan that cannot be made (PlanningError), or learning trials or a commissioning "
    "that broke a promise",
    2: "bad input or usage",
    3: "an output could not be written (e.g. disk full)",
    130: "interrupted (Ctrl-C)",
    143: "terminated (SIGTERM)",
}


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
    # -q and -v also before the subcommand (mk3s-control -q simulate), as pip takes them; their
    # own dests, since a subparser's defaults would overwrite the same dest (merged in main)
    parser.add_argument(
        "-q", "--quiet", dest="top_quiet", action="store_true", help=argparse.SUPPRESS
    )
    parser.add_argument(
        "-v", "--verbose", dest="top_verbose", action="count", default=0, help=argparse.SUPPRESS
    )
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
    models.set_defaults(func=run.cmd_models)

    cfg = sub.add_parser("config", parents=[common], help="print the default configuration (TOML)")
    cfg.set_defaults(func=run.cmd_config)

    for name, func, help_ in (
        ("plan", run.cmd_plan, "plan a trajectory; writes DIR/trajectory.csv"),
        (
            "simulate",
            run.cmd_simulate,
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
        p.add_argument(
            "--format",
            choices=run.OUTPUT_FORMATS,
            default="csv",
            dest="output_format",
            help="csv (default) or npz: trajectory.npz"
            + (" and response.npz" if name == "simulate" else "")
            + " instead of the CSV text (for runs of about a million samples and more)",
        )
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
        "several; reports/seed-experiment.pdf without CONFIG); - for standard output",
    )
    _max_samples(rep)
    _force(rep, "replace an input, a file another command wrote or one not of mk3s-control")
    rep.set_defaults(func=report.cmd_report)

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
    sw.set_defaults(func=sweep.cmd_sweep)

    learn = sub.add_parser(
        "learn",
        parents=[common],
        help="learning over trials: the next taught data from a run log, or N simulated trials",
    )
    learn_cli.add_arguments(learn)
    _force(learn, "replace files of the same names not written by mk3s-control")
    learn.set_defaults(func=learn_cli.cmd_learn)

    com = sub.add_parser(
        "commission",
        parents=[common],
        help="commission an arm from its data sheet: safe trial, identify, re-plan, learn",
    )
    commission_cli.add_arguments(com)
    _force(com, "replace files of the same names not written by mk3s-control")
    com.set_defaults(func=commission_cli.cmd_commission)

    pa = sub.add_parser(
        "path",
        parents=[common],
        help="describe a toolpath file (G-code, CSV or .npy points) or a configuration's path",
    )
    pa.add_argument(
        "file",
        help="G-code (.nc, .ngc, .gcode, .tap), points (.csv, .npy, m) or a configuration "
        "(.toml: its [path], placed and preprocessed as it says; the options do not apply)",
    )
    pa.add_argument("--tolerance", type=_positive_float, default=1e-3, help="rho [m] (0.001)")
    pa.add_argument("--scale", type=_positive_float, default=1.0, help="scale factor (1)")
    pa.add_argument(
        "--rotation-deg",
        type=float,
        nargs=3,
        default=(0.0, 0.0, 0.0),
        metavar=("RX", "RY", "RZ"),
        help="extrinsic x-y-z rotation [deg] (0 0 0)",
    )
    pa.add_argument(
        "--offset",
        type=float,
        nargs=3,
        default=(0.0, 0.0, 0.0),
        metavar=("X", "Y", "Z"),
        help="shift [m] after the rotation (0 0 0)",
    )
    pa.add_argument("--no-rapids", action="store_true", help="leave out the G0 moves")
    pa.add_argument("--no-preprocess", action="store_true", help="merge nothing")
    pa.set_defaults(func=path.cmd_path)

    ex = sub.add_parser(
        "export",
        parents=[common],
        help="convert a trajectory.csv to npz or ROS JointTrajectory JSON",
    )
    ex.add_argument("trajectory", help="trajectory CSV file (of plan or simulate)")
    ex.add_argument("--format", choices=EXPORT_FORMATS, required=True, help="output format")
    ex.add_argument("-o", "--output", required=True, help="output file; - for standard output")
    ex.add_argument(
        "--signal",
        choices=SIGNALS,
        help="joint-trajectory: the plan q (default; for a controller with its own servo "
        "loop) or the taught data u (for the configured servo model)",
    )
    ex.add_argument("--joint-names", help="three comma-separated joint names (joint1,...)")
    _force(
        ex,
        "replace an input or another command's file, and write a trajectory beyond its "
        "limits (5)-(6) or not continuous",
    )
    ex.set_defaults(func=export.cmd_export)

    ide = sub.add_parser(
        "identify",
        parents=[common],
        help="fit the servos (Kp, Kv, delay, limit) to a run log; writes a configuration",
    )
    ide.add_argument("log", help="run log CSV: t,u1,u2,u3,theta1,theta2,theta3 (response.csv)")
    ide.add_argument(
        "config", nargs="?", help="TOML configuration of the run (default: chapter's)"
    )
    ide.add_argument(
        "-o",
        "--output",
        required=True,
        help="the fitted configuration (TOML); - for standard output",
    )
    ide.add_argument(
        "--max-delay", type=_positive_int, default=10, help="largest delay searched [samples] (10)"
    )
    ide.add_argument(
        "--max-rows",
        type=_positive_int,
        default=identify.DEFAULT_MAX_ROWS,
        metavar="N",
        help="refuse a longer log, before reading it whole (100000: 2-5 min of fitting)",
    )
    _force(ide, "replace an input or a file another command wrote")
    ide.set_defaults(func=identify.cmd_identify)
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
                f"{len(cfg.path_points)} path points)"
            )
        except Exception:  # noqa: BLE001 - only for the message
            pass
    return text


def _debug_versions() -> None:
    """Log (``-vv``) the versions the numbers depend on."""
    import platform

    import control
    import numpy as np
    import scipy

    from mk3s_control.version import __version__

    log.debug(
        "mk3s_control %s, Python %s, numpy %s, scipy %s, control %s",
        __version__,
        platform.python_version(),
        np.__version__,
        scipy.__version__,
        control.__version__,
    )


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
        args.quiet = args.quiet or args.top_quiet
        args.verbose += args.top_verbose
        restore = setup_logging(args.quiet, args.verbose)
        _debug_versions()
        start = time.perf_counter()
        status = args.func(args)
        log.debug("%s: done in %.2f s, exit %s", args.command, time.perf_counter() - start, status)
        finish_logging(status in (0, 1))
        return status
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
        print(f"mk3s-control: error: no plan: {plain(str(exc))}", file=sys.stderr)
        return 1
    except Mk3sError as exc:
        print(f"mk3s-control: error: {plain(str(exc))}", file=sys.stderr)
        return 2
    except MemoryError:
        if getattr(args, "command", None) == "identify":  # its bound is the log's rows
            advice = f"of run log {getattr(args, 'log', None)!r}; lower --max-rows"
        else:
            advice = (
                f"running {_input_text(args)}; lower [simulation] max_samples (or the sample "
                "count)"
            )
        print(f"mk3s-control: error: out of memory {advice} and rerun", file=sys.stderr)
        return 2
    except (np.linalg.LinAlgError, FloatingPointError, OverflowError) as exc:
        msg = plain(str(exc))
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
        finish_logging(False)  # an error's or a signal's one line stands alone
        for s, h in previous.items():
            signal.signal(s, h)
        if restore is not None:
            restore()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
