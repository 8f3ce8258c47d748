"""``mk3s-control sweep``: parameter sweeps from a specification."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse

from mk3s_control.cli.console import SIGNAL as _SIGNAL
from mk3s_control.exceptions import ParameterError

__all__ = ["cmd_sweep"]


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run ``mk3s-control sweep``: evaluate a parameter sweep.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status (:data:`~mk3s_control.cli.app.EXIT_CODES`).
    """
    from mk3s_control.fileio import check_writable
    from mk3s_control.outputs.destination import check_folder_inputs
    from mk3s_control.sweep import SweepInterrupted, load_sweep_spec, run_sweep, summary_lines

    if args.scheduler is not None and args.workers is not None:
        raise ParameterError("give --workers or --scheduler, not both")
    check_folder_inputs(
        args.output,
        ("results.csv", "summary.pdf", "sweep.json"),
        command="sweep",
        inputs=(args.spec,),
        force=args.force,
    )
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
