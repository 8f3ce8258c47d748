"""``mk3s-control learn``: iterative learning control from the command line (issue 10).

Two modes, exactly one of them:

* ``mk3s-control learn CONFIG --log LOG.csv -o DIR`` reads the run log of
  the last trial on an arm (:mod:`mk3s_control.io.runlog`: ``t,u1,u2,u3,
  theta1,theta2,theta3``, ``t = 0`` at the plan's first sample, rows before
  it pre-roll) and writes the next trial's taught data to
  ``DIR/taught.csv`` (columns ``t,u1,u2,u3`` on the same time base: send
  ``u``, record ``theta`` beside it, and that is the next log) and
  ``DIR/learning.json`` (how the logged trial followed the plan and how
  the new data was made).
* ``mk3s-control learn CONFIG --trials N -o DIR`` runs ``N`` trials
  against the simulated ``[real_servo]`` of CONFIG
  (:func:`mk3s_control.realarm.trials.run_trials`) and writes ``DIR/learning.csv``
  (:data:`LEARNING_COLUMNS`, one row a trial), ``DIR/learning.json``, the
  last trial's data ``DIR/taught.csv`` and its run log
  ``DIR/last_trial.csv`` (measured angles; ``--log`` takes it).

The learning law uses the model ``[servo]`` (fill it in from
``identify``); the ``--trials`` run exits with status 1 when a trial
saturated a joint or the last trial left the tolerance ``rho``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.cli.console import log
from mk3s_control.slack import SIM_RTOL, within

if TYPE_CHECKING:
    from mk3s_control.realarm.trials import TrialRecord

__all__ = [
    "FOLLOW_SHARE",
    "LEARNING_COLUMNS",
    "MAX_TRIALS",
    "SECONDS_PER_SAMPLE",
    "TAUGHT_COLUMNS",
    "add_arguments",
    "cmd_learn",
    "learning_csv",
    "not_followed",
]

#: Most trials of ``learn --trials``: a trial of the chapter's experiment costs about 0.5-1.2 s
#: (measured, this 2-core machine), so 1000 trials are 10-20 minutes.
MAX_TRIALS = 1000
#: Measured wall time of a trial per sample of its run (simulation and learning step): 0.5-1.2 s
#: for the chapter's ~6 000 samples (``learning.csv``'s ``seconds``), the estimate of ``-v``.
SECONDS_PER_SAMPLE = 1.5e-4
#: An arm whose largest tracking error of a joint is this share of the joint's planned motion
#: (or more) did not follow the plan: its distance from the path says nothing.
FOLLOW_SHARE = 0.5

#: Columns of ``learning.csv``: name, unit, meaning.
LEARNING_COLUMNS = (
    ("trial", "-", "trial number, 0 for the compensator's taught data"),
    ("max_path_deviation_m", "m", "largest distance from the planned (realizable) path"),
    ("max_contour_error_m", "m", "largest distance from the objective path (constraint 7)"),
    *(
        (f"max_tracking_error{j}_rad", "rad", f"largest |q - theta| of joint {j}")
        for j in (1, 2, 3)
    ),
    ("saturated", "-", "1 if a joint saturated in the trial (eq. 4), else 0"),
    ("seconds", "s", "wall time of the trial: simulation and learning step"),
)
#: Columns of ``taught.csv``.
TAUGHT_COLUMNS = ("t", "u1", "u2", "u3")


def _trials(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be a whole number from 1 to {MAX_TRIALS}, got {text!r}"
        ) from None
    if n < 1 or n > MAX_TRIALS:
        raise argparse.ArgumentTypeError(
            f"must be a whole number from 1 to {MAX_TRIALS} (a trial takes about a second), "
            f"got {text!r}"
        )
    return n


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``learn`` to its subparser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``learn`` subparser.
    """
    parser.add_argument("config", help="TOML configuration the trials are planned with")
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument(
        "--log", metavar="LOG.csv", help="run log of the last trial: write the next taught data"
    )
    mode.add_argument(
        "--trials",
        type=_trials,
        metavar="N",
        help="run N trials against the simulated [real_servo] of CONFIG",
    )
    parser.add_argument("-o", "--output", required=True, help="output directory")


def learning_csv(records: Sequence[TrialRecord]) -> str:
    """Render trial records as ``learning.csv`` (:data:`LEARNING_COLUMNS`).

    Parameters
    ----------
    records : sequence of TrialRecord
        From :func:`~mk3s_control.realarm.trials.run_trials`.

    Returns
    -------
    str
        CSV text, one row a trial.
    """
    from mk3s_control.fileio import csv_text

    m = [r.metrics for r in records]
    cols: list[Sequence[float]] = [
        [r.trial for r in records],
        [x.max_path_deviation_m for x in m],
        [x.max_contour_error_m for x in m],
        *([x.max_tracking_error_rad[j] for x in m] for j in range(3)),
        [1 if x.saturated else 0 for x in m],
        [r.seconds for r in records],
    ]
    return csv_text([c[0] for c in LEARNING_COLUMNS], cols)


def _taught_csv(t, u) -> str:
    from mk3s_control.fileio import csv_text

    return csv_text(TAUGHT_COLUMNS, [t, *(u[:, j] for j in range(3))])


def _document(config, extra) -> dict:
    from mk3s_control.outputs.metadata import config_digest, config_document, json_value
    from mk3s_control.version import __version__

    return json_value(
        {
            **extra,
            "tolerance_m": config.planner.tolerance,
            "columns": {
                name: {"unit": unit, "meaning": text} for name, unit, text in LEARNING_COLUMNS
            },
            "package": {"name": "mk3s_control", "version": __version__},
            "config_digest": config_digest(config),
            "configuration": config_document(config),
        }
    )


def _broken(records, rho, q) -> list:
    """Return what the trials broke of the learning's promises (saturation, the tolerance)."""
    out = []
    lost = [r.trial for r in records if not_followed(r.metrics.max_tracking_error_rad, q)]
    if lost:
        which = "trial" if len(lost) == 1 else "trials"
        out.append(f"the arm did not follow the plan in {which} {', '.join(map(str, lost))}")
    sat = [r.trial for r in records if r.metrics.saturated]
    if sat:
        which = "trial" if len(sat) == 1 else "trials"
        out.append(f"{which} {', '.join(map(str, sat))} saturated a joint")
    last = records[-1].metrics.max_contour_error_m
    if not within(last, rho, SIM_RTOL):
        out.append(
            f"the last trial's max contour error {1e3 * last:.4g} mm > tolerance {1e3 * rho:g} mm"
        )
    return out


def not_followed(tracking_error: Sequence[float], q: np.ndarray) -> str | None:
    """Say whether an arm did not follow its plan at all (no motion, an error of its size).

    Parameters
    ----------
    tracking_error : sequence of 3 float
        Largest ``|q_j - theta_j|`` per joint over the run [rad].
    q : ndarray, shape (n, 3)
        The planned joint angles [rad].

    Returns
    -------
    str or None
        None when the arm followed; else a phrase naming the joint, its
        error and its planned motion: the arm's distance from the path is
        then no measure of the run (an arm at rest at the path's start lies
        on the path).

    Notes
    -----
    Not followed: some joint's tracking error is at least
    :data:`FOLLOW_SHARE` of that joint's planned motion ``max q - min q``
    (or of a tenth of the largest joint's, whichever is larger).
    """
    motion = np.ptp(np.asarray(q, dtype=float), axis=0)
    err = np.asarray(tracking_error, dtype=float)
    # a joint that hardly moves is measured against a tenth of the largest motion, so that
    # its ordinary tracking error is no "error of the order of its motion"
    scale = np.maximum(motion, 0.1 * float(motion.max()))
    share = np.where(scale > 0, err / np.where(scale > 0, scale, 1.0), 0.0)
    if not np.any(share >= FOLLOW_SHARE):
        return None
    j = int(np.argmax(share))
    return (
        f"the arm did not follow the plan: joint {j + 1}'s tracking error {float(err[j]):.3g} "
        f"rad is {100 * float(share[j]):.0f} % of its planned motion of {float(motion[j]):.3g} rad"
    )


def _line(record, trials, rho, q) -> str:
    m = record.metrics
    sat = "saturated" if m.saturated else "no saturation"
    lost = not_followed(m.max_tracking_error_rad, q)
    if lost is not None:
        return f"trial {record.trial} ({record.trial + 1}/{trials}): {lost}, {sat}"
    return (
        f"trial {record.trial} ({record.trial + 1}/{trials}): from the plan "
        f"{1e3 * m.max_path_deviation_m:.4f} mm "
        f"({m.max_path_deviation_m / rho:.3f} rho), contour error "
        f"{1e3 * m.max_contour_error_m:.4f} mm, tracking error "
        f"{max(m.max_tracking_error_rad):.3g} rad, {sat}"
    )


def cmd_learn(args: argparse.Namespace) -> int:
    """Run ``mk3s-control learn`` (see the module docstring).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments (``config``, ``log`` or ``trials``, ``output``,
        ``force``, ``quiet``).

    Returns
    -------
    int
        0; 1 when a ``--trials`` run saturated or ended outside ``rho``.

    Raises
    ------
    ParameterError
        For a bad configuration, log or output folder (one line).
    """
    from mk3s_control.config import load_config
    from mk3s_control.outputs.destination import prepare_folder

    config = load_config(args.config)
    args.loaded_config = config
    files: tuple[str, ...]
    if args.log is not None:
        files = ("taught.csv", "learning.json")
    else:
        files = ("learning.csv", "learning.json", "taught.csv", "last_trial.csv")
    out = prepare_folder(
        args.output, files, command="learn", inputs=(args.config, args.log), force=args.force
    )
    if args.log is not None:
        return _from_log(args, config, out)
    return _run_trials(args, config, out)


def _from_log(args, config, out) -> int:
    from mk3s_control.exceptions import ParameterError, PlanningError
    from mk3s_control.io.runlog import read_run_log
    from mk3s_control.realarm.arms import read_taught_csv
    from mk3s_control.realarm.learning import DEMAND_MARGIN, log_shows_saturation
    from mk3s_control.realarm.trial_metrics import learning_metrics
    from mk3s_control.realarm.trials import (
        check_log_of_plan,
        learning_room,
        learning_step,
        trial_setup,
    )

    run = read_run_log(args.log)
    setup = trial_setup(config)
    last = out.target / "taught.csv"  # the data the last step here wrote, else the plan's
    sent = read_taught_csv(last) if last.exists() else None
    check_log_of_plan(setup, run, sent, where=str(args.log))  # a log of this plan's trial only
    pre = int(round(-run.t[0] / setup.sample_time))
    plan_q = setup.plan.trajectory.q
    i0, p0 = max(pre, 0), max(-pre, 0)  # the log's and the plan's first common sample
    n = min(len(plan_q) - p0, run.theta.shape[0] - i0)
    err = np.max(np.abs(run.theta[i0 : i0 + n] - plan_q[p0 : p0 + n]), axis=0) if n > 0 else None
    lost = None if err is None else not_followed(err, plan_q)
    if lost is not None:
        raise ParameterError(
            f"run log {str(args.log)!r}: {lost}; nothing to learn from (servos off, another "
            "plan's log, or theta not the measured angle?)"
        )
    try:
        step, t = learning_step(config, run, setup=setup)
    except PlanningError as exc:
        if learning_room(config, setup=setup).max() > DEMAND_MARGIN:
            raise  # the plan's own data leaves no room: the advice is the cause
        raise ParameterError(
            f"run log {str(args.log)!r}: its taught data u are no trial of this plan's learning: "
            "on the model servo they demand more than the joint limit, where the plan's own "
            f"data keep within it ({str(exc).split(';')[0]}); another plan's log, or absurd "
            "values?"
        ) from None
    model = config.robot_params
    sat = log_shows_saturation(
        run.u, run.theta, setup.sample_time, model, input_delay=model.input_delay
    )
    plan = setup.plan
    metrics = learning_metrics(run.theta[pre:], plan.trajectory, plan.path, saturated=sat)
    doc = _document(
        config,
        {
            "log": str(args.log),
            "logged_trial": metrics.to_dict(),
            "saturated_joints": [int(j) + 1 for j in np.flatnonzero(sat)],
            "next": {
                "rows": int(step.u.shape[0]),
                "settle_rows": int(step.settle_rows),
                "limited_samples": step.limited_samples.tolist(),
                "predicted_peak_demand_rad_per_s2": step.predicted_demand.tolist(),
                "filter_cutoff_rad_per_s": step.cutoff.tolist(),
            },
        },
    )
    with out.write() as tmp:
        (tmp / "taught.csv").write_text(_taught_csv(t, step.u), encoding="utf-8")
        (tmp / "learning.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    if sat.any():
        log.warning(
            "warning: the log shows joints %s saturating",
            "/".join(f"j{j + 1}" for j in np.flatnonzero(sat)),
        )
    rho = config.planner.tolerance
    print(
        f"logged trial: from the plan {1e3 * metrics.max_path_deviation_m:.4f} mm, contour "
        f"error {1e3 * metrics.max_contour_error_m:.4f} mm (rho {1e3 * rho:g} mm); next taught "
        f"data: {step.u.shape[0]} rows -> {args.output}/taught.csv"
    )
    return 0


def _run_trials(args, config, out) -> int:
    from mk3s_control.io.runlog import write_run_log
    from mk3s_control.realarm.learning import DEMAND_MARGIN
    from mk3s_control.realarm.trials import learning_room, run_trials, trial_setup

    rho = config.planner.tolerance

    from mk3s_control.closedloop.limits import check_work

    est = check_work(config)
    log.info(
        "learn: %d trials of >= %s samples each: estimated >= %.0f s (%.3g ms a sample, measured)",
        args.trials,
        f"{est.samples:,}",
        args.trials * est.samples * SECONDS_PER_SAMPLE,
        1e3 * SECONDS_PER_SAMPLE,
    )
    setup = trial_setup(config)
    plan_q = setup.plan.trajectory.q

    def progress(record, trials):
        if not args.quiet:
            print(_line(record, trials, rho, plan_q), file=sys.stderr, flush=True)

    room = learning_room(config, setup=setup)
    if room.max() > DEMAND_MARGIN:
        j = int(np.argmax(room))
        log.warning(
            "warning: the plan leaves the learning no room below the acceleration limit: its "
            "taught data demands %.3g of joint %d's limit on the model, the learning keeps "
            "%.3g; raise [planner] accel_headroom",
            room[j],
            j + 1,
            DEMAND_MARGIN,
        )
    records = run_trials(config, args.trials, progress=progress, setup=setup)
    broken = _broken(records, rho, plan_q)
    doc = _document(
        config,
        {
            "trials": [
                dict(trial=r.trial, seconds=r.seconds, **r.metrics.to_dict()) for r in records
            ],
            "real_servo_is_model": (
                config.real_robot_params is None and config.real_servo_effects is None
            ),
            "plan_demand_share_of_limit": room.tolist(),
            "kept_promises": not broken,
            "broken_promises": broken,
        },
    )
    last = records[-1].log
    with out.write() as tmp:
        (tmp / "learning.csv").write_text(learning_csv(records), encoding="utf-8")
        (tmp / "learning.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        (tmp / "taught.csv").write_text(_taught_csv(last.t, last.u), encoding="utf-8")
        write_run_log(tmp / "last_trial.csv", last)
    m = records[-1].metrics
    lost = not_followed(m.max_tracking_error_rad, plan_q)
    if lost is not None:
        print(f"{len(records)} trials: in the last {lost} -> {args.output}/learning.csv")
    else:
        print(
            f"{len(records)} trials: the last {1e3 * m.max_path_deviation_m:.4f} mm from the plan "
            f"({m.max_path_deviation_m / rho:.3f} rho), contour error "
            f"{1e3 * m.max_contour_error_m:.4f} mm (rho {1e3 * rho:g} mm) -> "
            f"{args.output}/learning.csv"
        )
    if broken:
        print(f"mk3s-control: learning broke its promise: {'; '.join(broken)}", file=sys.stderr)
        return 1
    return 0
