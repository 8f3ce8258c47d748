"""``mk3s-control report``: the PDF report of one configuration or a comparison."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, cast

from mk3s_control.cli.common import estimate, load
from mk3s_control.cli.console import log
from mk3s_control.exceptions import ParameterError

if TYPE_CHECKING:
    import argparse

    from mk3s_control.config import Config

__all__ = ["cmd_report"]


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


def cmd_report(args: argparse.Namespace) -> int:
    """Run ``mk3s-control report``: write the PDF report.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status (:data:`~mk3s_control.cli.app.EXIT_CODES`).
    """
    import tempfile
    from pathlib import Path

    from mk3s_control.config import load_config
    from mk3s_control.exceptions import Mk3sError
    from mk3s_control.outputs.destination import STDOUT, prepare_file
    from mk3s_control.reporting.report import (
        build_comparison_report,
        build_report,
        default_report_path,
        file_labels,
    )

    path = Path(args.output) if args.output else default_report_path(args.config)
    dest = prepare_file(
        path, command="report", inputs=args.config, force=args.force, create_folder=True
    )
    if dest.kind == "file" and path.suffix.lower() != ".pdf":
        raise ParameterError(f"report path must end in .pdf, got {str(path)!r}")
    configs: dict[str | None, Config]  # one unlabelled configuration: the chapter's
    if len(args.config) > 1:
        labels = file_labels(args.config)
        configs = {}
        for k, c in zip(labels, args.config, strict=True):
            try:
                configs[k] = load_config(c)
            except Mk3sError as exc:  # name the file among several
                text = str(exc)
                raise type(exc)(text if str(c) in text else f"{c}: {text}") from None
    else:
        args.config = args.config[0] if args.config else None
        label = Path(args.config).name if args.config else None
        configs = {label: load(args)}
    for config in configs.values():
        estimate(config, "proposed")
        estimate(config, "conventional")
    step, bar = _report_progress(args)
    try:
        with tempfile.TemporaryDirectory(prefix=".mk3s-report.") as tmp:
            pdf = Path(tmp) / "report.pdf"
            if len(configs) > 1:
                # file_labels gives every configuration a str label
                build_comparison_report(cast("dict[str, Config]", configs), pdf, progress=step)
            else:
                ((label, config),) = configs.items()
                build_report(config, pdf, progress=step, label=label)
            data = pdf.read_bytes()
    finally:
        if bar is not None:
            bar.close()
    out = dest.write_bytes(data)
    print(out, file=sys.stderr if str(path) == STDOUT else sys.stdout)
    return 0
