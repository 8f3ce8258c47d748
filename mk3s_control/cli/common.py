"""Helpers the subcommands share: loading the configuration, the work estimate, JSON output."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mk3s_control.cli.console import log

if TYPE_CHECKING:
    import argparse

    from mk3s_control.closedloop.experiment import ExperimentResult, PlanResult
    from mk3s_control.closedloop.limits import WorkEstimate
    from mk3s_control.config import Config

__all__ = ["estimate", "json_text", "load", "method_of", "print_json", "write_sidecar"]


def json_text(doc: Any) -> str:
    """Return a JSON document as the command line prints it (indented, a final newline).

    Parameters
    ----------
    doc : object
        JSON-ready data.

    Returns
    -------
    str
    """
    import json

    return json.dumps(doc, indent=2) + "\n"


def print_json(doc: Any) -> None:
    """Print a JSON document on stdout.

    Parameters
    ----------
    doc : object
        JSON-ready data.
    """
    sys.stdout.write(json_text(doc))


def write_sidecar(folder: Path, res: PlanResult | ExperimentResult) -> None:
    """Write ``trajectory.json`` beside a plan's ``trajectory.csv``.

    Parameters
    ----------
    folder : pathlib.Path
        The output folder being staged.
    res : PlanResult or ExperimentResult
        The plan, or the run of one.
    """
    from mk3s_control.outputs.export import trajectory_sidecar

    doc = trajectory_sidecar(res.trajectory, config=res.config, method=res.method)
    (folder / "trajectory.json").write_text(json_text(doc), encoding="utf-8")


def method_of(args: argparse.Namespace, config: Config) -> str:
    """Return the planner method: ``--method``, else the configuration's.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.
    config : Config
        The configuration.

    Returns
    -------
    str
    """
    return args.method if args.method is not None else config.planner.method


def load(args: argparse.Namespace) -> Config:
    """Load the configuration a subcommand names (the chapter's without one).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments (``config``, ``max_samples``).

    Returns
    -------
    Config
    """
    from mk3s_control.config import default_config, load_config

    config = default_config() if args.config is None else load_config(args.config)
    if getattr(args, "max_samples", None) is not None:
        config = config.replace_key("simulation.max_samples", args.max_samples)
    args.loaded_config = config  # for the messages of main()
    return config


def estimate(config: Config, method: str) -> WorkEstimate:
    """Check a run's estimated size before any work, and log it under ``-v``.

    Parameters
    ----------
    config : Config
        The configuration.
    method : str
        The planner method.

    Returns
    -------
    WorkEstimate
        :func:`~mk3s_control.closedloop.limits.check_work`'s.
    """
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
