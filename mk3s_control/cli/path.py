"""``mk3s-control path FILE``: what a toolpath file holds, placed in the arm's workspace."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.exceptions import Mk3sError

if TYPE_CHECKING:
    import argparse

__all__ = ["cmd_path", "path_lines"]


def path_lines(
    file: str,
    *,
    tolerance: float,
    scale: float = 1.0,
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0),
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    rapids: bool = True,
    preprocess: bool = True,
) -> list[str]:
    """Describe a toolpath file as ``mk3s-control path`` prints it.

    Parameters
    ----------
    file : str
        G-code or a point file (:func:`~mk3s_control.io.toolpath.load_toolpath`).
    tolerance : float, keyword-only
        ``rho`` [m] of constraint (7): the chord error of arcs and the
        merging of short runs.
    scale, rotation_deg, offset, rapids, preprocess : keyword-only
        The placement and options of
        :func:`~mk3s_control.io.toolpath.load_toolpath`.

    Returns
    -------
    list of str
        Points, length, bounding box, what preprocessing changed, and
        whether the arm reaches the path (section 3.1's ``O(s)``).
    """
    from mk3s_control.io.toolpath import load_toolpath
    from mk3s_control.planner import ObjectivePath

    tp = load_toolpath(
        file,
        tolerance=tolerance,
        scale=scale,
        rotation_deg=rotation_deg,
        offset=offset,
        rapids=rapids,
        preprocess_path=preprocess,
    )
    pre = tp.preprocessing
    lo, hi = tp.points.min(axis=0), tp.points.max(axis=0)
    seg = np.linalg.norm(np.diff(tp.points, axis=0), axis=1)
    lines = [
        f"{tp.source}: {pre.points_kept} points ({pre.points_read} read, {tp.arcs} arcs as "
        f"chords within {1e3 * tolerance / 10:g} mm)",
        f"length {tp.length:.6g} m; segments {1e3 * seg.min():.4g}-{1e3 * seg.max():.4g} mm",
        "bounding box [m]: "
        + ", ".join(f"{a} {lo[i]:.6g}..{hi[i]:.6g}" for i, a in enumerate("xyz")),
    ]
    if preprocess:
        lines.append(
            f"preprocessing: {pre.duplicates_merged} duplicates merged, {pre.collinear_merged} "
            f"points of short straight runs merged (within {1e3 * tolerance / 10:g} mm)"
        )
    else:
        lines.append("preprocessing: off")
    try:
        ObjectivePath(tp.points)
        lines.append("reachable: yes (the default arm, away from its singularities)")
    except Mk3sError as exc:
        lines.append(f"reachable: no: {exc}")
    return lines


def cmd_path(args: argparse.Namespace) -> int:
    """Run ``mk3s-control path``: describe a toolpath file.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status (:data:`~mk3s_control.cli.app.EXIT_CODES`).
    """
    lines = path_lines(
        args.file,
        tolerance=args.tolerance,
        scale=args.scale,
        rotation_deg=tuple(args.rotation_deg),
        offset=tuple(args.offset),
        rapids=not args.no_rapids,
        preprocess=not args.no_preprocess,
    )
    print("\n".join(lines))
    return 0
