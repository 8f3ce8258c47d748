"""``mk3s-control export``: a trajectory for robot software."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse

__all__ = ["cmd_export"]


def cmd_export(args: argparse.Namespace) -> int:
    """Run ``mk3s-control export``: write a trajectory for robot software.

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
    from mk3s_control.outputs.export import export_trajectory

    names = args.joint_names.split(",") if args.joint_names else None
    out = export_trajectory(
        args.trajectory,
        args.output,
        fmt=args.format,
        signal=args.signal,
        joint_names=names,
        force=args.force,
    )
    print(out, file=sys.stderr if args.output == STDOUT else sys.stdout)
    return 0
