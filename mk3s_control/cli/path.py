"""``mk3s-control path FILE-or-CONFIG``: what a toolpath file (or a configuration's path) holds.

A ``.toml`` argument is a configuration: its ``[path]`` (a file, read with
its placement and preprocessing, or the points) is described for its arm;
the options below then do not apply.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.exceptions import Mk3sError

if TYPE_CHECKING:
    import argparse

    from mk3s_control.config import Config

__all__ = ["cmd_path", "config_path_lines", "path_lines"]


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

    tp = load_toolpath(
        file,
        tolerance=tolerance,
        scale=scale,
        rotation_deg=rotation_deg,
        offset=offset,
        rapids=rapids,
        preprocess_path=preprocess,
    )
    return _describe(tp, tolerance, preprocess, None)


def config_path_lines(config: Config) -> list[str]:
    """Describe a configuration's objective path as ``mk3s-control path CONFIG`` prints it.

    Parameters
    ----------
    config : Config
        The configuration: ``[path] file`` (read, placed, preprocessed) or
        ``[path] points`` (placed).

    Returns
    -------
    list of str
        As :func:`path_lines`, for the configuration's arm (link lengths,
        elbow) and ``planner.tolerance``.
    """
    rho = config.planner.tolerance
    tp = config.toolpath
    if tp is not None:
        return _describe(tp, rho, config.path.preprocess, config)
    pts = np.asarray(config.path_points)
    lines = [f"[path] points: {len(pts)} points (no preprocessing: points are taken as given)"]
    return lines + _geometry(pts) + [_reach(pts, config)]


def _describe(tp, tolerance: float, preprocess: bool, config) -> list[str]:
    pre = tp.preprocessing
    lines = [
        f"{tp.source}: {pre.points_kept} points ({pre.points_read} read, {tp.arcs} arcs as "
        f"chords within {1e3 * tolerance / 10:g} mm)",
        *_geometry(tp.points),
    ]
    if preprocess:
        lines.append(
            f"preprocessing: {pre.duplicates_merged} duplicates merged, {pre.collinear_merged} "
            f"points of short straight runs merged (within {1e3 * tolerance / 10:g} mm)"
        )
    else:
        lines.append("preprocessing: off")
    return lines + [_reach(tp.points, config)]


def _geometry(points) -> list[str]:
    lo, hi = points.min(axis=0), points.max(axis=0)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return [
        f"length {seg.sum():.6g} m; segments {1e3 * seg.min():.4g}-{1e3 * seg.max():.4g} mm",
        "bounding box [m]: "
        + ", ".join(f"{a} {lo[i]:.6g}..{hi[i]:.6g}" for i, a in enumerate("xyz")),
    ]


def _reach(points, config) -> str:
    from mk3s_control.planner import ObjectivePath

    try:
        if config is None:
            ObjectivePath(points)
            return "reachable: yes (the default arm, away from its singularities)"
        ObjectivePath(points, config.robot.link_lengths, elbow=config.robot.elbow)
        return "reachable: yes (the configured arm, away from its singularities)"
    except Mk3sError as exc:
        return f"reachable: no: {exc}"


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
    if args.file.lower().endswith(".toml"):
        from mk3s_control.config import load_config

        print("\n".join(config_path_lines(load_config(args.file))))
        return 0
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
