"""``mk3s-control models``, ``config``, ``plan`` and ``simulate``: the chapter's experiment."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse

import sys

from mk3s_control.cli.common import estimate, json_text, load, method_of, print_json, write_sidecar
from mk3s_control.cli.console import log, progress_bar
from mk3s_control.exceptions import ParameterError

__all__ = [
    "LARGE_RUN_SAMPLES",
    "OUTPUT_FORMATS",
    "cmd_config",
    "cmd_models",
    "cmd_plan",
    "cmd_simulate",
]

#: ``--format`` of ``plan`` and ``simulate``: CSV text, or numpy ``.npz`` in its place.
OUTPUT_FORMATS = ("csv", "npz")
#: Samples from which a CSV run notes that ``--format npz`` is faster: at about 24 bytes a
#: value the CSV files of a million samples hold 0.5 GB of text and take about a minute to
#: format; the npz files hold 8 bytes a value and are written in seconds.
LARGE_RUN_SAMPLES = 1_000_000


def _files(fmt: str, names: tuple[str, ...]) -> tuple[str, ...]:
    """Return the output names for ``--format``: ``trajectory.csv`` becomes ``.npz``."""
    if fmt == "csv":
        return names
    return tuple(n.replace(".csv", ".npz") for n in names)


def _note_large(fmt: str, samples: int) -> None:
    if fmt == "csv" and samples >= LARGE_RUN_SAMPLES:
        log.info(
            "%d samples: --format npz writes them in a fraction of the time and space of CSV",
            samples,
        )


def cmd_models(args: argparse.Namespace) -> int:
    """Run ``mk3s-control models``: print the servo, compensator and tracking models.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status (:data:`~mk3s_control.cli.app.EXIT_CODES`).
    """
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

        print_json(models_document(kp, kv, mu1, mu2, gamma))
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


def cmd_config(args: argparse.Namespace) -> int:
    """Run ``mk3s-control config``: print the default configuration as TOML.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status (:data:`~mk3s_control.cli.app.EXIT_CODES`).
    """
    from mk3s_control.config import config_to_toml

    sys.stdout.write(config_to_toml())
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    """Run ``mk3s-control plan``: plan and write the trajectory.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status (:data:`~mk3s_control.cli.app.EXIT_CODES`).
    """
    from mk3s_control.closedloop.experiment import plan_experiment
    from mk3s_control.outputs.destination import prepare_folder

    config = load(args)
    method = method_of(args, config)
    fmt = args.output_format
    out = prepare_folder(
        args.output,
        _files(fmt, ("trajectory.csv", "trajectory.json")),
        command="plan",
        inputs=(args.config,),
        force=args.force,
        invalidates=("response.csv", "response.npz", "metrics.json"),
    )
    estimate(config, method)
    bar = progress_bar(f"planning {method}", args.quiet)
    try:
        res = plan_experiment(config, method=method, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    _note_large(fmt, len(res.trajectory))
    with out.write() as tmp:
        _write_trajectory(tmp, fmt, res, res.taught)
        write_sidecar(tmp, res)
    print(
        f"{method}: {len(res.trajectory)} samples, motion time {res.trajectory.duration:.3f} s, "
        f"max path deviation {1e3 * res.constraints.max_deviation:.4f} mm "
        f"-> {args.output}/trajectory.{fmt}"
    )
    _print_toolpath(config)
    if method == "proposed":
        print(_plan_stops_line(res, config.planner.tolerance))
    if res.fallbacks:
        print(
            f"time-optimal fallback for {len(res.fallbacks)} via-point run(s) that would have "
            f"left the tube: {', '.join(res.fallbacks)}"
        )
    return 0


def _plan_stops_line(res, rho: float) -> str:
    """:func:`_stops_line` of a plan: its stop points, its vertices' distance to its samples."""
    import numpy as np

    from mk3s_control.closedloop.metrics import vertex_misses

    misses = vertex_misses(np.asarray(res.trajectory.x), np.asarray(res.path.points)[1:-1])
    miss = float(misses.max()) if misses.size else 0.0
    return _stops_line(res.method, res.stop_points, miss, rho)


def _print_toolpath(config) -> None:
    """One line on the toolpath file a run read, and what preprocessing changed (if a file)."""
    tp = config.toolpath
    if tp is None:
        return
    pre = tp.preprocessing
    merged = (
        f"{pre.duplicates_merged} duplicates and {pre.collinear_merged} points of short "
        "straight runs merged"
        if config.path.preprocess
        else "preprocessing off"
    )
    print(f"path: {tp.source}: {pre.points_kept} points ({pre.points_read} read; {merged})")


def _write_trajectory(folder, fmt: str, res, taught) -> None:
    """Stage ``trajectory.csv`` or ``trajectory.npz`` (with the sidecar's metadata)."""
    if fmt == "csv":
        res.trajectory.to_csv(folder / "trajectory.csv", taught=taught)
        return
    from mk3s_control.outputs.export import write_npz
    from mk3s_control.outputs.metadata import trajectory_sidecar

    meta = trajectory_sidecar(res.trajectory, config=res.config, method=res.method)
    write_npz(folder / "trajectory.npz", res.trajectory, taught=taught, metadata=meta)


def _summary_table(results) -> str:
    from mk3s_control.closedloop.metrics import summary_table

    return "\n".join(summary_table({r.method: r.metrics for r in results}))


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run ``mk3s-control simulate``: plan, compensate, simulate and write the results.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status (:data:`~mk3s_control.cli.app.EXIT_CODES`).
    """
    from mk3s_control.closedloop.experiment import run_experiment
    from mk3s_control.closedloop.promises import promise_violations, vertex_warnings
    from mk3s_control.fileio import csv_blocks
    from mk3s_control.outputs.destination import prepare_folder
    from mk3s_control.outputs.metadata import metrics_document, response_arrays, response_npz

    config = load(args)
    method = method_of(args, config)
    fmt = args.output_format
    files = _files(fmt, ("trajectory.csv", "trajectory.json", "response.csv", "metrics.json"))
    out = prepare_folder(
        args.output, files, command="simulate", inputs=(args.config,), force=args.force
    )
    other = "conventional" if method == "proposed" else "proposed"
    methods = (method,) if args.no_compare else (method, other)
    for m in methods:
        estimate(config, m)
    results = []
    for m in methods:
        bar = progress_bar(f"planning {m}", args.quiet)
        try:
            results.append(run_experiment(config, method=m, progress=bar))
        finally:
            if bar is not None:
                bar.close()
    res = results[0]
    broken = promise_violations(res)
    missed = vertex_warnings(res)
    metrics = metrics_document(
        results,
        extra={
            "within_constraints": not broken,
            "constraint_violations": list(broken),
            "shortened_strokes": list(missed),
        },
    )
    _note_large(fmt, len(res.closed_loop.t))
    with out.write() as tmp:
        taught = res.closed_loop.u[: len(res.trajectory)]
        _write_trajectory(tmp, fmt, res, taught)
        write_sidecar(tmp, res)
        if fmt == "npz":
            (tmp / "response.npz").write_bytes(response_npz(res))
        else:
            # response_csv's text, written a block of rows at a time (never held whole)
            cols = response_arrays(res)
            with open(tmp / "response.csv", "w", encoding="utf-8") as fh:
                fh.writelines(csv_blocks(list(cols), list(cols.values())))
        (tmp / "metrics.json").write_text(json_text(metrics), encoding="utf-8")
    if broken:
        log.warning("warning: the %s run broke its constraints: %s", method, "; ".join(broken))
    if missed:
        log.warning(
            'warning: the %s run shortens strokes: %s (corner_criterion = "vertex" keeps every '
            "vertex within rho)",
            method,
            "; ".join(missed),
        )
    if args.json:
        print_json(metrics)
        return 0
    results.sort(key=lambda r: r.method != "proposed")
    _print_toolpath(config)
    print(
        f"compensator: {config.compensator.kind}, tolerance "
        f"{1e3 * config.planner.tolerance:g} mm; files for {method} in {args.output}/"
    )
    print(_summary_table(results))
    met = res.metrics
    print(
        _stops_line(res.method, met.stop_points, met.max_vertex_miss_m, config.planner.tolerance)
    )
    return 0


#: Stop points named by index in the console line; more are counted, not named.
_NAMED_STOPS = 10


def _stops_line(method: str, stops, miss: float, rho: float) -> str:
    """One line: the run's stop points (path indices) and its largest vertex miss in mm and rho."""
    where = ""
    if stops:
        named = ", ".join(str(k) for k in stops[:_NAMED_STOPS])
        more = f", ... ({len(stops) - _NAMED_STOPS} more)" if len(stops) > _NAMED_STOPS else ""
        where = f" at path points {named}{more}"
    plural = "" if len(stops) == 1 else "s"
    return (
        f"{method}: {len(stops)} stop point{plural}{where}; largest vertex miss "
        f"{1e3 * miss:.3f} mm ({miss / rho:.2f} rho)"
    )
