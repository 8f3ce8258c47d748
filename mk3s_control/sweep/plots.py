"""Plots of a parameter sweep and its ``summary.pdf`` (matplotlib; no numerics of its own).

:func:`plot_sweep` picks the picture from what was varied:

* one varied parameter: each metric against it (line and points);
* two varied parameters on a full grid (no random draws): a heat map per
  metric, the tolerance contour on the contour-error map;
* otherwise: scatter plots of each metric against the (up to four) most
  influential parameters, influence being the largest absolute Spearman
  rank correlation with the three metrics;
* with random draws (model error, say), a draw is not a choice: the grid
  points are ranked by their feasible share over the draws, then by their
  worst case (:meth:`~mk3s_control.sweep.SweepResult.ranked_grid_points`),
  a page of box plots per grid point shows the distributions of the max
  contour error (the tolerance marked), the largest saturated fraction and
  the motion time, and further pages plot them against every random
  parameter, coloured by grid point.  No draw is starred.

The metrics are the maximum contour error [mm], the motion time [s], the
largest saturated fraction over the joints [%] and the largest acceleration
demand over the limit.  Feasible settings
(no saturation, contour error within the tolerance) are drawn filled,
infeasible ones hollow or hatched, failed settings listed on the first
page; without random draws the best settings
(:meth:`~mk3s_control.sweep.SweepResult.best`) are marked with a star, the
best of all with a larger one.  Matplotlib is
imported on first use.
"""

from __future__ import annotations

import io
import os
import textwrap
from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.fileio import atomic_write_bytes

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mk3s_control.sweep.results import SweepResult

__all__ = ["plot_sweep", "write_summary"]

_PAGE = (11.69, 8.27)
_METADATA = {
    "Title": "mk3s_control sweep summary",
    "Author": "mk3s_control",
    "Creator": "mk3s_control",
    "Producer": "matplotlib",
    "CreationDate": None,
    "ModDate": None,
}
#: (column or derived key, axis label, scale to display units)
_METRICS = (
    ("max_contour_error_m", "max contour error [mm]", 1e3),
    ("motion_time_s", "motion time [s]", 1.0),
    ("max_saturated_fraction", "max saturated fraction [%]", 100.0),
    ("max_demand_over_limit", "max |accel demand| / limit [-]", 1.0),
)


def _label(result, col: str) -> str:
    """Axis label of a parameter column: its name and the key's unit from the schema."""
    for p in result.spec.parameters:
        if col in p.columns:
            unit = "x base" if p.relative else p.key.unit
            suffix = "_rel" if p.relative else f"_{p.key.suffix}" if p.key.suffix else ""
            name = col[: len(col) - len(suffix)]
            return name if unit in ("", "-") else f"{name} [{unit.replace('^2', '$^2$')}]"
    return col


_N_BEST = 5


def _figure(size=_PAGE):
    from matplotlib.figure import Figure

    return Figure(figsize=size, layout="constrained")


def _metric(result, key) -> np.ndarray:
    if key in ("max_saturated_fraction", "max_demand_over_limit"):
        name = key.removeprefix("max_") if key == "max_saturated_fraction" else key
        cols = np.column_stack([result.column(f"{name}_j{j}") for j in (1, 2, 3)])
        return cols.max(axis=1) if len(cols) else np.zeros(0)
    return result.column(key)


def _varied(result) -> list:
    """Parameter columns with more than one distinct value (``sample`` excluded)."""
    out = []
    for col in result.spec.parameter_columns:
        if col == "sample":
            continue
        vals = result.column(col)
        if len(set(vals.tolist())) > 1:
            out.append(col)
    return out


def _numeric(values) -> tuple:
    """Axis positions and tick labels for a parameter column."""
    if values.dtype.kind == "f":
        return values, None
    cats = list(dict.fromkeys(values.tolist()))
    return np.array([cats.index(v) for v in values], dtype=float), cats


def _ranks(x) -> np.ndarray:
    order = np.argsort(x, kind="stable")
    r = np.empty(len(x))
    r[order] = np.arange(len(x))
    return r


def _influence(result, cols, ok) -> list:
    """Columns ordered by max |Spearman rho| with the metrics (on rows that ran)."""
    scores = []
    for col in cols:
        x, _ = _numeric(result.column(col))
        best = 0.0
        for key, _, _ in _METRICS:
            y = _metric(result, key)
            m = ok & np.isfinite(x) & np.isfinite(y)
            if m.sum() > 2 and np.ptp(x[m]) > 0 and np.ptp(y[m]) > 0:
                rho = np.corrcoef(_ranks(x[m]), _ranks(y[m]))[0, 1]
                best = max(best, abs(float(rho)))
        scores.append((-best, cols.index(col), col))
    return [c for _, _, c in sorted(scores)]


def _best_mask(result):
    best = result.best(_N_BEST)
    index = result.column("index")
    ids = [r["index"] for r in best]
    mask = np.isin(index, ids)
    top = index == ids[0] if ids else np.zeros(len(index), dtype=bool)
    return mask, top


def _text_page(result):
    fig = _figure()
    spec = result.spec
    ok = result.column("status") == "ok"
    feas = result.column("feasible")
    lines = [
        f"spec: {spec.source}    fingerprint {spec.fingerprint}",
        f"settings: {len(result)} of {len(spec)} done; {int(ok.sum())} ran, "
        f"{len(result) - int(ok.sum())} failed, {int(feas.sum())} feasible "
        "(no saturation, max contour error <= tolerance)",
        f"random draws: {spec.samples} (seed {spec.seed})" if spec.samples else "grid only",
        "",
        "varied parameters:",
    ]
    for p in spec.parameters:
        what = (
            f"values {list(p.args)}"
            if p.kind == "values" and len(p.args) <= 8
            else f"{len(p.args)} values from {p.args[0]} to {p.args[-1]}"
            if p.kind == "values"
            else f"{p.kind}{list(p.args)}"
        )
        extra = (f", joint {p.joint}" if p.joint else "") + (", relative" if p.relative else "")
        lines.append(f"  {p.name}: {what}{extra}")
    best = [] if spec.samples else result.best(_N_BEST)
    cols = [c for c in spec.parameter_columns]
    if not spec.samples:
        lines += ["", f"best settings (feasible, smallest motion time; up to {_N_BEST}):"]
        if not best:
            lines.append("  none is feasible")
    for r in best:
        vals = ", ".join(f"{c} = {_fmt(r[c])}" for c in cols)
        lines.append(
            f"  #{r['index']}: motion time {r['motion_time_s']:.3f} s, max contour "
            f"error {1e3 * r['max_contour_error_m']:.3f} mm at"
        )
        lines += textwrap.wrap(vals, 150, initial_indent="      ", subsequent_indent="      ")
    if spec.samples:
        from mk3s_control.sweep.results import summary_lines

        lines += ["", *summary_lines(result, 12)]
        lines.append(
            "  (a random draw is not a choice: grid points are ranked over all their draws)"
        )
    errors = result.errors()
    if errors:
        lines += ["", f"failed settings ({len(errors)}; first 8):"]
        for r in errors[:8]:
            lines.append(f"  #{r['index']}: {r['error'][:150]}")
    fig.text(0.04, 0.96, "Parameter sweep", fontsize=15, weight="bold", va="top")
    y = 0.91
    for line in lines:
        fig.text(0.04, y, line, fontsize=8, family="monospace", va="top")
        y -= 0.021
    return fig


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def _is_full_grid(result, cols) -> bool:
    if result.spec.samples or len(cols) != 2:
        return False
    pairs = {(a, b) for a, b in zip(result.column(cols[0]), result.column(cols[1]), strict=True)}
    nx = len(set(result.column(cols[0]).tolist()))
    ny = len(set(result.column(cols[1]).tolist()))
    return len(pairs) == len(result) == nx * ny


def _heatmaps(result, xcol, ycol):
    fig = _figure()
    axes = fig.subplots(2, 2).ravel()
    xs = sorted(set(result.column(xcol).tolist()), key=_sort_key)
    ys = sorted(set(result.column(ycol).tolist()), key=_sort_key)
    xi = np.array([xs.index(v) for v in result.column(xcol).tolist()])
    yi = np.array([ys.index(v) for v in result.column(ycol).tolist()])
    feas = result.column("feasible")
    best, top = _best_mask(result)
    tol = np.nanmax(result.column("tolerance_m"))
    for ax, (key, label, scale) in zip(axes, _METRICS, strict=True):
        grid = np.full((len(ys), len(xs)), np.nan)
        grid[yi, xi] = _metric(result, key) * scale
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        fig.colorbar(im, ax=ax, label=label)
        if len(xs) * len(ys) <= 100:
            for i, j in zip(yi, xi, strict=True):
                if np.isfinite(grid[i, j]):
                    lum = np.mean(im.cmap(im.norm(grid[i, j]))[:3])
                    ax.text(
                        j,
                        i - 0.28,
                        f"{grid[i, j]:.4g}",
                        ha="center",
                        va="center",
                        fontsize=6.5,
                        color="k" if lum > 0.5 else "w",
                    )
        if key == "max_contour_error_m" and np.isfinite(tol) and np.isfinite(grid).sum() > 3:
            if np.nanmin(grid) < tol * scale < np.nanmax(grid):
                ax.contour(grid, levels=[tol * scale], colors="w", linewidths=1.5)
                ax.text(0.01, 1.01, f"white: tolerance {tol * scale:g} mm", transform=ax.transAxes)
        for i, j, f in zip(yi, xi, feas, strict=True):
            if not f:
                ax.plot(j, i, "x", color="r", ms=5)
        ax.plot(xi[best], yi[best], "*", color="w", mec="k", ms=11)
        ax.plot(xi[top], yi[top], "*", color="gold", mec="k", ms=18)
        ax.set_xticks(range(len(xs)), [_fmt(v) for v in xs], rotation=45, fontsize=7)
        ax.set_yticks(range(len(ys)), [_fmt(v) for v in ys], fontsize=7)
        ax.set_xlabel(_label(result, xcol))
        ax.set_ylabel(_label(result, ycol))
        ax.set_title(label, fontsize=10)
    fig.suptitle("Heat maps: red x = infeasible or failed, stars = best settings (gold: the best)")
    return fig


def _sort_key(v):
    return (0, v, "") if isinstance(v, float) else (1, 0.0, str(v))


def _scatter(result, cols):
    fig = _figure()
    axes = fig.subplots(len(_METRICS), len(cols), squeeze=False, sharex="col")
    feas = result.column("feasible")
    ok = result.column("status") == "ok"
    best, top = _best_mask(result)
    tol = np.nanmax(result.column("tolerance_m")) if len(result) else np.nan
    for c, col in enumerate(cols):
        x, cats = _numeric(result.column(col))
        for r, (key, label, scale) in enumerate(_METRICS):
            ax = axes[r, c]
            y = _metric(result, key) * scale
            ax.scatter(x[ok & ~feas], y[ok & ~feas], s=10, facecolors="none", edgecolors="0.5")
            ax.scatter(x[feas], y[feas], s=10, color="tab:blue")
            ax.plot(x[best], y[best], "*", color="tab:orange", mec="k", ms=10)
            ax.plot(x[top], y[top], "*", color="gold", mec="k", ms=16)
            if key == "max_contour_error_m" and np.isfinite(tol):
                ax.axhline(tol * scale, color="r", ls="--", lw=1)
            if len(cols) == 1 and cats is None:
                order = np.argsort(x[ok], kind="stable")
                ax.plot(x[ok][order], y[ok][order], "-", color="0.7", lw=1, zorder=0)
            if cats is not None:
                ax.set_xticks(range(len(cats)), cats)
            if c == 0:
                ax.set_ylabel(label)
            if r == len(_METRICS) - 1:
                ax.set_xlabel(_label(result, col))
            ax.grid(alpha=0.3)
    fig.suptitle(
        "Metrics against the varied parameters: filled = feasible, hollow = infeasible, "
        "stars = best (gold: the best), red dashed = tolerance"
    )
    return fig


def _grid_groups(result):
    """Rows of each grid point: (label, boolean mask, rank), in setting order."""
    cols = result.grid_columns
    ranks = {g["first_index"]: g["rank"] for g in result.ranked_grid_points()}
    keys = [tuple(r[c] for c in cols) for r in result.rows]
    groups = list(dict.fromkeys(keys))
    out = []
    index = result.column("index")
    for k in groups:
        mask = np.array([kk == k for kk in keys], dtype=bool)
        label = "\n".join(f"{_short(c)}={_fmt(v)}" for c, v in zip(cols, k, strict=True))
        out.append((label or "base", mask, ranks.get(int(index[mask][0]), 0)))
    return out


def _short(col: str) -> str:
    return col.split(".", 1)[-1]


#: Metrics of the per-grid-point distributions: (key, label, scale).
_DISTRIBUTIONS = (
    ("max_contour_error_m", "max contour error [mm]", 1e3),
    ("max_saturated_fraction", "max saturated fraction [%]", 100.0),
    ("motion_time_s", "motion time [s]", 1.0),
)


def _distributions(result):
    """Box plots per grid point of contour error, saturation and motion time over the draws."""
    fig = _figure()
    axes = fig.subplots(len(_DISTRIBUTIONS), 1, sharex=True)
    groups = _grid_groups(result)
    ok = result.column("status") == "ok"
    tol = np.nanmax(result.column("tolerance_m")) if len(result) else np.nan
    pos = np.arange(1, len(groups) + 1)
    for ax, (key, label, scale) in zip(axes, _DISTRIBUTIONS, strict=True):
        y = _metric(result, key) * scale
        data = [y[m & ok & np.isfinite(y)] for _, m, _ in groups]
        filled = [d if len(d) else np.array([np.nan]) for d in data]
        ax.boxplot(filled, positions=pos, widths=0.5, showfliers=True)
        for p, d in zip(pos, data, strict=True):
            jitter = np.linspace(-0.15, 0.15, len(d)) if len(d) > 1 else np.zeros(len(d))
            ax.plot(p + jitter, d, ".", color="tab:blue", ms=2.5, alpha=0.5)
        if key == "max_contour_error_m" and np.isfinite(tol):
            ax.axhline(tol * scale, color="r", ls="--", lw=1)
            ax.text(pos[-1] + 0.4, tol * scale, " tolerance", color="r", va="bottom", fontsize=7)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    labels = [f"#{rank}\n{label}" for label, _, rank in groups]
    axes[-1].set_xticks(pos, labels, fontsize=7)
    fig.suptitle(
        f"Distributions over the {result.spec.samples} random draws per grid point "
        "(#: rank by feasible share, then worst case; red dashed = tolerance)"
    )
    return fig


def _random_pages(result):
    """Each metric against every random parameter (up to 4 per page), coloured by grid point."""
    cols = [c for p in result.spec.parameters if p.random for c in p.columns]
    groups = _grid_groups(result)
    feas = result.column("feasible")
    ok = result.column("status") == "ok"
    tol = np.nanmax(result.column("tolerance_m")) if len(result) else np.nan
    figs = []
    for start in range(0, len(cols), 4):
        page = cols[start : start + 4]
        fig = _figure()
        axes = fig.subplots(len(_DISTRIBUTIONS), len(page), squeeze=False, sharex="col")
        for c, col in enumerate(page):
            x = result.column(col)
            for r, (key, label, scale) in enumerate(_DISTRIBUTIONS):
                ax = axes[r, c]
                y = _metric(result, key) * scale
                for g, (glabel, m, rank) in enumerate(groups):
                    color = f"C{g % 10}"
                    name = f"#{rank} " + glabel.replace("\n", ", ")
                    ax.scatter(x[m & feas], y[m & feas], s=8, color=color, label=name)
                    ax.scatter(
                        x[m & ok & ~feas],
                        y[m & ok & ~feas],
                        s=8,
                        facecolors="none",
                        edgecolors=color,
                    )
                if key == "max_contour_error_m" and np.isfinite(tol):
                    ax.axhline(tol * scale, color="r", ls="--", lw=1)
                if c == 0:
                    ax.set_ylabel(label)
                if r == len(_DISTRIBUTIONS) - 1:
                    ax.set_xlabel(_label(result, col))
                ax.grid(alpha=0.3)
        if len(groups) > 1:
            handles, names = axes[0, 0].get_legend_handles_labels()
            fig.legend(handles[:10], names[:10], loc="outside lower center", ncol=5, fontsize=7)
        fig.suptitle(
            "Metrics against the random parameters: colour = grid point, filled = feasible, "
            "hollow = infeasible, red dashed = tolerance"
        )
        figs.append(fig)
    return figs


def plot_sweep(result: SweepResult) -> list[Figure]:
    """Plot a sweep's metrics against its varied parameters.

    Parameters
    ----------
    result : SweepResult
        From :func:`~mk3s_control.sweep.run_sweep`.

    Returns
    -------
    list of matplotlib.figure.Figure
        A text page (spec, counts, best settings or the ranked grid points,
        failures), then the pictures described in the module docstring.
    """
    figs = [_text_page(result)]
    if result.spec.samples and len(result):
        return [*figs, _distributions(result), *_random_pages(result)]
    cols = _varied(result)
    if not cols or not len(result):
        return figs
    if _is_full_grid(result, cols):
        figs.append(_heatmaps(result, cols[1], cols[0]))
    else:
        ok = result.column("status") == "ok"
        figs.append(_scatter(result, _influence(result, cols, ok)[:4]))
    return figs


def write_summary(result: SweepResult, path: str | os.PathLike[str]) -> None:
    """Write the sweep's plots to a PDF file atomically (fixed metadata, no timestamps).

    Parameters
    ----------
    result : SweepResult
        The sweep.
    path : str or os.PathLike
        The PDF file.
    """
    from matplotlib.backends.backend_pdf import PdfPages

    buf = io.BytesIO()
    with PdfPages(buf, metadata=_METADATA) as pdf:
        for fig in plot_sweep(result):
            pdf.savefig(fig)
    atomic_write_bytes(path, buf.getvalue())
