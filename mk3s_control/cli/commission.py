"""``mk3s-control commission CONFIG -o DIR``: commission an arm from its data sheet (issue 19).

The arm is one of (:mod:`mk3s_control.realarm.arms`):

* ``--arm simulated`` (the default): the ``[real_servo]`` of CONFIG;
* ``--arm-cmd "CMD {taught} {log}"``: a command run once a trial, with the
  path of the taught data to send (``t,u1,u2,u3``) and the path where it
  must write the run log (``t,u1,u2,u3,theta1,theta2,theta3``); the files
  are kept in ``DIR/trial-K/``;
* ``--step``: one trial per call; each call reads the log the user put in
  ``DIR/trial-K/log.csv`` and writes ``DIR/trial-(K+1)/taught.csv`` (the
  first call writes ``DIR/trial-0/taught.csv``), so the arm's files can be
  carried by hand; the logs in DIR are the state, and the command resumes
  from them.  ``trial-1`` is the limit probe's data (short bang-bang moves
  at the path's start that take each joint to its limit), not a trial of
  the path.

When the commissioning ends, DIR gets (atomically) ``commissioned.toml``,
``taught.csv``, ``trajectory.csv``, ``trials.csv`` and the report page
``commission.pdf`` (:mod:`mk3s_control.outputs.commission`).  Exit status
1 when it did not converge (the final trial outside ``0.05 rho`` of its
plan or ``rho`` of the path, or saturated).
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["add_arguments", "cmd_commission"]


def _trials(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 3, got {text!r}") from None
    if n < 3:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 3, got {text!r}")
    return n


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``commission`` to its subparser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``commission`` subparser.
    """
    parser.add_argument("config", help="TOML configuration: the arm's data sheet")
    parser.add_argument("-o", "--output", required=True, help="output directory")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument(
        "--arm",
        choices=("simulated",),
        default=None,
        help="the simulated [real_servo] of CONFIG (the default)",
    )
    mode.add_argument(
        "--arm-cmd",
        metavar='"CMD {taught} {log}"',
        help="a command run once a trial: send {taught}, write the run log to {log}",
    )
    mode.add_argument(
        "--step",
        action="store_true",
        help="one trial per call: read DIR/trial-K/log.csv, write DIR/trial-(K+1)/taught.csv",
    )
    parser.add_argument(
        "--max-trials", type=_trials, default=8, metavar="N", help="most trials (8)"
    )


def cmd_commission(args: argparse.Namespace) -> int:
    """Run ``mk3s-control commission`` (see the module docstring).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments (``config``, ``output``, ``arm``, ``arm_cmd``,
        ``step``, ``max_trials``, ``force``, ``quiet``).

    Returns
    -------
    int
        0 when commissioned; 0 too when a ``--step`` call waits for a log;
        1 when the commissioning did not converge.

    Raises
    ------
    ParameterError
        For a bad configuration, arm, log or output folder (one line).
    """
    from mk3s_control.config import load_config
    from mk3s_control.fileio import check_writable
    from mk3s_control.outputs.commission import COMMISSION_FILES, commission_files
    from mk3s_control.outputs.destination import prepare_folder
    from mk3s_control.realarm.arms import (
        Arm,
        CommandArm,
        StepArm,
        StepPending,
        simulated_arm,
    )
    from mk3s_control.realarm.commission import commission
    from mk3s_control.reporting.commission_page import write_commission_page

    config = load_config(args.config)
    args.loaded_config = config
    out = prepare_folder(
        args.output,
        COMMISSION_FILES,
        command="commission",
        inputs=(args.config,),
        force=args.force,
    )
    folder = check_writable(args.output)
    arm: Arm
    if args.step:
        arm = StepArm(folder)
    elif args.arm_cmd is not None:
        arm = CommandArm(args.arm_cmd, workdir=folder)
    else:
        arm = simulated_arm(config)
    rho = config.planner.tolerance

    def progress(rec):
        if not args.quiet:
            print(
                f"trial {rec.trial} ({rec.kind}): motion time {rec.motion_time:.3f} s, "
                f"{rec.path_error / rho:.4f} rho from the plan, contour error "
                f"{rec.contour_error / rho:.4f} rho, peak demand "
                f"{max(rec.peak_demand_ratio):.3f} of the limit"
                + (", saturated" if rec.saturated else ""),
                file=sys.stderr,
                flush=True,
            )

    try:
        result = commission(config, arm, max_trials=args.max_trials, progress=progress)
    except StepPending as pending:
        print(
            f"trial {pending.trial}: send {pending.taught}, put its run log in {pending.log}, "
            "then run this command again"
        )
        return 0
    files = commission_files(result)
    with out.write() as tmp:
        for name, text in files.items():
            (tmp / name).write_text(text, encoding="utf-8")
        write_commission_page(result, tmp / "commission.pdf")
    final = result.trials[result.final_trial]
    print(
        f"{len(result.trials)} trials: final plan {result.motion_time:.3f} s, trial "
        f"{final.trial} {final.path_error / rho:.4f} rho from the plan, contour error "
        f"{final.contour_error / rho:.4f} rho -> {args.output}/commissioned.toml"
    )
    if not result.converged:
        print(
            "mk3s-control: the commissioning did not converge: the final trial is not within "
            "0.05 rho of its plan and rho of the path without saturating",
            file=sys.stderr,
        )
        return 1
    return 0
