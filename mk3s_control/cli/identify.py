"""``mk3s-control identify``: a run log in, a configuration with the fitted servos out.

:func:`fit_config` puts the servos identified from a run log
(:func:`~mk3s_control.realarm.identify.identify_servos`) into a configuration: its
``[servo]`` ``position_gain``, ``velocity_gain``, ``input_delay`` and, for
the joints whose log shows them saturating, ``max_joint_accel``.  Planning
and compensating with that configuration then uses the servos the arm has,
and ``simulate`` with it predicts the arm's run.  :func:`fit_lines` is what
the command prints: per joint the fitted values with their 95 % intervals
and the residual RMS.  The log's arm is taken to rest at its first
measured angles before the run (:func:`rest_lead_in`).

The command refuses, with one line and exit status 2 and without printing
a number, a log it cannot read (:class:`~mk3s_control.io.runlog.RunLogError`)
and a parameter the log does not identify
(:class:`~mk3s_control.realarm.identify.IdentificationError`).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.exceptions import ParameterError

if TYPE_CHECKING:
    import argparse

    from mk3s_control.config import Config
    from mk3s_control.io.runlog import RunLog
    from mk3s_control.realarm.identify import ServoFit

__all__ = [
    "DEFAULT_MAX_ROWS",
    "cmd_identify",
    "fit_config",
    "fit_lines",
    "identify_file",
    "rest_lead_in",
]

#: ``identify --max-rows``'s default.  Measured (benchmarks/bench_identify_rows.py, a shared
#: 2-core machine): the fit costs 1.3-2.9 ms a row (2 000 rows 2.5 s, 6 000 rows 9 s, 12 000
#: rows 35 s, 25 000 rows 53 s, 150-185 MB), so 100 000 rows (100 s of a run at 1 ms, 15
#: times the chapter's experiment) is a run of 2-5 minutes; a longer log is refused after
#: reading that many rows, before it is read whole or fitted.
DEFAULT_MAX_ROWS = 100_000

#: ``[real_servo]`` keys that are RobotParams fields and fall back to ``[servo]``.
_REAL_KEYS = ("position_gain", "velocity_gain", "max_joint_accel", "input_delay")


def fit_config(
    fit: ServoFit | RunLog, config: Config | None = None, *, max_delay: int = 10
) -> Config:
    """Return ``config`` with its ``[servo]`` replaced by the servos identified from a log.

    Parameters
    ----------
    fit : ServoFit or RunLog
        The identified servos (:func:`~mk3s_control.realarm.identify.identify_servos`),
        or a run log to identify first (after :func:`rest_lead_in`).
    config : Config, optional
        The configuration the log was run with; default the chapter's.
    max_delay : int, keyword-only, default 10
        Largest input delay searched when ``fit`` is a log [samples].

    Returns
    -------
    Config
        ``[servo]`` ``position_gain``, ``velocity_gain`` and ``input_delay``
        the fitted ones; ``max_joint_accel`` the fitted limit where the log
        shows the joint saturating, the configured one elsewhere.  When
        ``config``'s ``[real_servo]`` is not the model (a simulated real
        servo), its keys that fell back to ``[servo]`` are written out with
        their old values, so the real servo stays the one that ran.

    Raises
    ------
    IdentificationError
        When ``fit`` is a log and a parameter is not identifiable.
    ParameterError
        For a bad argument, or a log whose sample time is not
        ``[planner] sample_time`` (the delay is counted in its samples).

    Notes
    -----
    Eq. (4) with the fitted ``Kp``, ``Kv``, limit and input delay; see
    :mod:`mk3s_control.realarm.identify` for the fit and its intervals.
    """
    from mk3s_control.config import Config, default_config
    from mk3s_control.io.runlog import RunLog
    from mk3s_control.realarm.identify import ServoFit, identify_servos

    config = default_config() if config is None else config
    if not isinstance(config, Config):
        raise ParameterError(f"config must be a Config, got {type(config).__name__}")
    if isinstance(fit, RunLog):
        _check_sample_time(fit.sample_time, config)
        fit = identify_servos(rest_lead_in(fit, max_delay + 2), max_delay=max_delay)
    if not isinstance(fit, ServoFit):
        raise ParameterError(f"fit must be a ServoFit or a RunLog, got {type(fit).__name__}")
    _check_sample_time(fit.sample_time, config)
    out = config
    if config.real_robot_params is not None or config.real_servo_effects is not None:
        for name in _REAL_KEYS:
            key = f"real_servo.{name}"
            out = out.replace_key(key, list(config.get_key(key)))
    limits = [
        old if new is None else new
        for old, new in zip(config.servo.max_joint_accel, fit.max_joint_accel, strict=True)
    ]
    out = out.replace_key("servo.position_gain", list(fit.position_gain))
    out = out.replace_key("servo.velocity_gain", list(fit.velocity_gain))
    out = out.replace_key("servo.input_delay", list(fit.input_delay))
    return out.replace_key("servo.max_joint_accel", limits)


def rest_lead_in(log: RunLog, samples: int) -> RunLog:
    """Return a run log with ``samples`` samples of rest before it, at its first angles.

    Parameters
    ----------
    log : RunLog
        A run that starts with the arm at rest.
    samples : int
        Samples to put before it, ``>= 1``.

    Returns
    -------
    RunLog
        ``t`` extended backwards on the same step; ``u`` and ``theta`` held
        at the first measured angles ``theta[0]`` over the new samples.

    Raises
    ------
    ParameterError
        For a ``log`` that is not a RunLog or a bad ``samples``.

    Notes
    -----
    :func:`~mk3s_control.realarm.identify.identify_servos` starts its model of
    eq. (4) at rest at ``u[0]``.  A run of a model-based compensator starts
    the arm at rest at the plan's ``q[0]`` while its first taught sample
    already holds the feedforward ``qdd(0) / (Kp Kv)`` (a few mrad): the
    lead-in starts the model where the arm rests, with the data a
    controller holds before a run (the arm's position), which is also what
    a delayed servo acts on before the first sample.
    """
    from mk3s_control.io.runlog import RunLog

    if not isinstance(log, RunLog):
        raise ParameterError(f"log must be a RunLog, got {type(log).__name__}")
    if isinstance(samples, bool) or int(samples) != samples or samples < 1:
        raise ParameterError(f"samples must be an integer >= 1, got {samples!r}")
    n, dt = int(samples), log.sample_time
    rest = np.repeat(log.theta[:1], n, axis=0)
    t = np.concatenate([log.t[0] - dt * np.arange(n, 0, -1), log.t])
    return RunLog(t, np.vstack([rest, log.u]), np.vstack([rest, log.theta]))


def _check_sample_time(dt: float, config: Config) -> None:
    ts = config.planner.sample_time
    if abs(dt - ts) > 1e-3 * ts:
        raise ParameterError(
            f"the run log's sample time {dt:g} s is not [planner] sample_time = {ts:g} s: "
            "the delay is counted in samples; identify with a configuration of the log's "
            "sample time"
        )


def fit_lines(fit: ServoFit, config: Config | None = None) -> list[str]:
    """Describe a fit in lines of text: per joint the values, 95 % intervals and residual RMS.

    Parameters
    ----------
    fit : ServoFit
        The identified servos.
    config : Config, optional
        The configuration whose limits stand where the log shows none;
        default the chapter's.

    Returns
    -------
    list of str
        A header and one line per joint: ``Kp``, ``Kv`` [1/s], the delay
        [samples], the limit [rad/s^2] (or the configured one, marked as
        not identified), each with its 95 % interval, and the residual RMS
        [rad].

    Notes
    -----
    The quantities of eq. (4); the intervals are statistical (see
    :mod:`mk3s_control.realarm.identify`).
    """
    from mk3s_control.config import default_config

    config = default_config() if config is None else config
    lines = [
        f"{'joint':<6}{'Kp [1/s] (95 %)':<25}{'Kv [1/s] (95 %)':<25}"
        f"{'delay [samples]':<17}{'limit [rad/s^2] (95 %)':<30}residual RMS [rad]"
    ]
    for jf, old in zip(fit.joints, config.servo.max_joint_accel, strict=True):
        d_lo, d_hi = jf.input_delay_interval
        delay = f"{jf.input_delay}" + ("" if d_lo == d_hi else f" ({d_lo}-{d_hi})")
        if jf.max_joint_accel is None:
            limit = f"{old:.4g} (not shown, kept)"
        else:
            # 4 digits: the interval is about 1e-3 wide, and the saturating fit stops after a
            # capped number of Jacobians, so its 5th digit follows the optimiser's path (it
            # moved by 2 units between scipy 1.10 and the current release)
            limit = _value(jf.max_joint_accel, jf.max_joint_accel_interval, digits=4)
        lines.append(
            f"{jf.joint:<6}{_value(jf.position_gain, jf.position_gain_interval):<25}"
            f"{_value(jf.velocity_gain, jf.velocity_gain_interval):<25}{delay:<17}"
            f"{limit:<30}{jf.residual_rms:.3g}"
        )
    return lines


def _value(x: float, interval: tuple[float, float] | None, digits: int = 5) -> str:
    if interval is None:  # a limit fitted without an interval (none of its profiles freed it)
        return f"{x:.{digits}g}"
    lo, hi = interval
    return f"{x:.{digits}g} ({lo:.{digits}g}-{hi:.{digits}g})"


def identify_file(
    log_path: str | os.PathLike[str],
    config_path: str | os.PathLike[str] | None = None,
    output: str | os.PathLike[str] = "fit.toml",
    *,
    max_delay: int = 10,
    max_rows: int = DEFAULT_MAX_ROWS,
    force: bool = False,
) -> tuple[str, list[str]]:
    """Identify the servos of a run log file and write the fitted configuration (the command).

    Parameters
    ----------
    log_path : str or os.PathLike
        Run log CSV (``t,u1,u2,u3,theta1,theta2,theta3``; ``response.csv``
        of ``simulate`` is one).
    config_path : str or os.PathLike, optional
        TOML configuration the run was made with; default the chapter's.
    output : str or os.PathLike, default "fit.toml"
        The configuration to write (atomically), ``"-"`` for standard
        output; the rule of :mod:`mk3s_control.outputs.destination`, checked
        before any work (not an input, not another command's file).
    max_delay : int, keyword-only, default 10
        Largest input delay searched [samples].
    max_rows : int, keyword-only, default :data:`DEFAULT_MAX_ROWS`
        A longer log is refused, after reading that many rows.
    force : bool, keyword-only, default False
        Replace an input or another command's file.

    Returns
    -------
    tuple of (str, list of str)
        The file written (``"standard output"`` for ``-``) and the lines of
        :func:`fit_lines`.

    Raises
    ------
    RunLogError
        For a log that is missing or malformed.
    IdentificationError
        When a parameter is not identifiable.
    ParameterError, ConfigError
        For a bad configuration or output path.

    Notes
    -----
    The file is :func:`~mk3s_control.config.config_to_toml` of
    :func:`fit_config`: a complete configuration, eq. (4)'s servos fitted.
    """
    from mk3s_control.config import config_to_toml, default_config, load_config
    from mk3s_control.io.runlog import read_run_log
    from mk3s_control.outputs.destination import prepare_file
    from mk3s_control.realarm.identify import identify_servos

    out = prepare_file(output, command="identify", inputs=(log_path, config_path), force=force)
    config = default_config() if config_path is None else load_config(config_path)
    log = read_run_log(log_path, max_rows=max_rows)
    _check_sample_time(log.sample_time, config)
    fit = identify_servos(rest_lead_in(log, max_delay + 2), max_delay=max_delay)
    text = config_to_toml(fit_config(fit, config))
    return out.write_text(text), fit_lines(fit, config)


def cmd_identify(args: argparse.Namespace) -> int:
    """Run ``mk3s-control identify``: fit the servos to a run log.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status (:data:`~mk3s_control.cli.app.EXIT_CODES`).
    """
    import sys

    from mk3s_control.outputs.destination import STDOUT

    out, lines = identify_file(
        args.log,
        args.config,
        args.output,
        max_delay=args.max_delay,
        max_rows=args.max_rows,
        force=args.force,
    )
    status = sys.stderr if args.output == STDOUT else sys.stdout
    print(f"identified from {args.log}:", file=status)
    print("\n".join(lines), file=status)
    print(f"wrote {out}", file=status)
    return 0
