"""The results of a sweep: ``results.csv`` rows (written, appended, read back) and the table."""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.config.schema import is_real
from mk3s_control.exceptions import ParameterError
from mk3s_control.fileio import atomic_write_text
from mk3s_control.sweep.spec import JOINTS, METRIC_COLUMNS

if TYPE_CHECKING:
    from mk3s_control.sweep.spec import SweepSpec

__all__ = [
    "RESULTS_FILE",
    "SweepResult",
    "append_line",
    "canonical_row",
    "parse_lines",
    "read_results",
    "row_line",
    "summary_lines",
    "write_sorted",
]

RESULTS_FILE = "results.csv"


def _cell(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def row_line(row: dict, columns: Sequence[str]) -> str:
    """Return one row of ``results.csv`` as a complete CSV line (with its newline).

    Parameters
    ----------
    row : dict
        Column -> value (missing columns are empty cells).
    columns : sequence of str
        The file's columns, in order.

    Returns
    -------
    str
    """
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_cell(row.get(c, "")) for c in columns])
    return buf.getvalue()


def _parse_value(col: str, text: str):
    if col in ("index", "sample"):
        return int(text)
    if col in METRIC_COLUMNS:
        return float(text) if text else float("nan")
    if col == "feasible":
        return text == "true"
    if col in ("id", "status", "error", "warnings"):
        return text
    try:
        return float(text)
    except ValueError:
        return text


def parse_lines(
    text: str, columns: Sequence[str] | None
) -> tuple[list[str] | None, list[dict], int]:
    """Parse ``results.csv`` text; incomplete and foreign lines are dropped.

    Parameters
    ----------
    text : str
        The file's contents.
    columns : sequence of str or None
        Expected header; rows of a file with another header are dropped.
        ``None``: any header.

    Returns
    -------
    header : list of str or None
        The header (``None`` for an empty file).
    rows : list of dict
        The complete rows, in file order.
    dropped : int
        Lines dropped (a truncated last line, a foreign or broken row).
    """
    lines = text.split("\n")
    dropped = 0
    if lines[-1] != "":
        dropped = 1  # a truncated last line (no newline) is dropped
    lines.pop()
    if not lines:
        return None, [], dropped
    header = next(csv.reader([lines[0]]))
    rows = []
    for line in lines[1:]:
        try:
            cells = next(csv.reader([line]))
        except (csv.Error, StopIteration):
            dropped += 1
            continue
        if len(cells) != len(header) or (columns is not None and header != list(columns)):
            dropped += 1
            continue
        try:
            row = {c: _parse_value(c, x) for c, x in zip(header, cells, strict=True)}
        except ValueError:
            dropped += 1
            continue
        if row["status"] not in ("ok", "error"):
            dropped += 1
            continue
        rows.append(row)
    return header, rows, dropped


def canonical_row(line: str, columns: Sequence[str]) -> dict:
    """Parse a row as it reads back from ``results.csv`` (so fresh and resumed rows are alike).

    Parameters
    ----------
    line : str
        A line from :func:`row_line`.
    columns : sequence of str
        The columns of the line.

    Returns
    -------
    dict
    """
    cells = next(csv.reader([line]))
    return {c: _parse_value(c, x) for c, x in zip(columns, cells, strict=True)}


def read_results(path: str | os.PathLike[str]) -> list[dict]:
    """Read a sweep's ``results.csv`` (a truncated last line is dropped).

    Parameters
    ----------
    path : str or os.PathLike
        ``results.csv`` or the sweep's output directory.

    Returns
    -------
    list of dict
        One dict per row, in file order: numbers as float (metrics ``nan``
        where empty), ``index`` and ``sample`` as int, ``feasible`` as bool.
    """
    path = Path(path)
    if path.is_dir():
        path = path / RESULTS_FILE
    _, rows, _ = parse_lines(path.read_text(encoding="utf-8"), None)
    return rows


def append_line(fd: int, data: bytes) -> None:
    """Append ``data`` to the open file ``fd`` completely and fsync it, or not at all.

    A write that fails part way (``ENOSPC``, an interrupt) is cut back, so
    the file never ends in a torn line.

    Parameters
    ----------
    fd : int
        A file descriptor opened with ``O_APPEND``.
    data : bytes
        One or more complete lines.
    """
    start = os.lseek(fd, 0, os.SEEK_END)
    view = memoryview(data)
    try:
        while view:
            n = os.write(fd, view)
            view = view[n:]
        os.fsync(fd)
    except BaseException:
        # a full disk (or a signal) mid-line: cut the partial line, so the file holds whole rows
        try:
            os.ftruncate(fd, start)
        except OSError:  # pragma: no cover - the next run drops a torn last line anyway
            pass
        raise


def write_sorted(path: Path, rows: Iterable[dict], columns: Sequence[str]) -> None:
    """Write ``results.csv`` atomically: the header, then the rows in setting order.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    rows : iterable of dict
        Rows with an ``index``.
    columns : sequence of str
        The columns.
    """
    ordered = sorted(rows, key=lambda r: r["index"])
    text = row_line(dict(zip(columns, columns, strict=True)), columns)
    text += "".join(row_line(r, columns) for r in ordered)
    atomic_write_text(path, text)


@dataclass(frozen=True, eq=False)
class SweepResult:
    """The table of a sweep: one row per setting, plain Python types.

    Attributes
    ----------
    spec : SweepSpec
        The sweep.
    rows : tuple of dict
        One dict per setting done, in setting order (see
        :func:`~mk3s_control.sweep.evaluate_setting`).
    output : pathlib.Path or None
        The output directory, ``None`` for an in-memory sweep.
    new : int
        Settings computed in this call (the others were resumed from ``output``).
    """

    spec: SweepSpec
    rows: tuple
    output: Path | None = None
    new: int = 0

    def __len__(self) -> int:
        return len(self.rows)

    def __repr__(self) -> str:
        from mk3s_control.display import short_repr

        return short_repr(
            "SweepResult",
            {
                "settings": len(self.rows),
                "ok": len(self.ok()),
                "failed": len(self.errors()),
                "feasible": sum(bool(r.get("feasible")) for r in self.rows),
                "output": str(self.output) if self.output is not None else None,
            },
        )

    def _repr_html_(self, max_rows: int = 30) -> str:
        from mk3s_control.display import html_table

        params = list(self.spec.parameter_columns)
        shown = ("motion_time_s", "max_contour_error_m", "feasible", "status")
        rows = [[r.get(c, "") for c in params + list(shown)] for r in self.rows[:max_rows]]
        more = len(self.rows) - len(rows)
        return html_table(
            params + list(shown),
            rows,
            caption=f"SweepResult: {len(self.rows)} settings"
            + (f" (first {len(rows)} shown, {more} more)" if more > 0 else ""),
        )

    @property
    def columns(self) -> tuple:
        """Column names (as in ``results.csv``)."""
        return self.spec.columns

    def column(self, name: str) -> np.ndarray:
        """Return one column as an array (float for numbers, str otherwise).

        Parameters
        ----------
        name : str
            A column name, e.g. ``"max_contour_error_m"``.

        Returns
        -------
        ndarray, shape (len(self),)
        """
        if name not in self.columns:
            raise ParameterError(f"no column {name!r} (columns: {', '.join(self.columns)})")
        vals = [r.get(name) for r in self.rows]
        if name == "feasible":
            return np.array(vals, dtype=bool)
        if all(v is None or is_real(v) for v in vals):
            return np.array([np.nan if v is None else v for v in vals], dtype=float)
        return np.array([str(v) for v in vals])

    def to_array(self) -> np.ndarray:
        """Return the table as a numpy structured array (one field per column).

        Returns
        -------
        ndarray, shape (len(self),)
            Numeric columns as float64, ``feasible`` as bool, text as str.
        """
        cols = [(c, self.column(c)) for c in self.columns]
        dtype = [(c, a.dtype) for c, a in cols]
        out = np.empty(len(self.rows), dtype=dtype)
        for c, a in cols:
            out[c] = a
        return out

    def ok(self) -> list:
        """Rows that ran (``status == "ok"``)."""
        return [r for r in self.rows if r["status"] == "ok"]

    def errors(self) -> list:
        """Rows that failed (``status == "error"``)."""
        return [r for r in self.rows if r["status"] == "error"]

    def best(self, n: int = 1) -> list:
        """Return the best settings: feasible, then smallest motion time and contour error.

        Parameters
        ----------
        n : int, default 1
            How many.

        Returns
        -------
        list of dict
            At most ``n`` rows, best first; empty if no setting is feasible.
        """
        feas = [r for r in self.rows if r["feasible"]]
        feas.sort(key=lambda r: (r["motion_time_s"], r["max_contour_error_m"], r["index"]))
        return feas[:n]

    def by_grid_point(self) -> list:
        """Summarise the random draws of each grid point (robustness over the samples).

        Returns
        -------
        list of dict
            One dict per grid point, in setting order: the grid parameters'
            columns, ``settings``, ``failed``, ``feasible_fraction``,
            ``median_max_contour_error_m``, ``worst_max_contour_error_m``,
            ``worst_saturated_fraction`` (largest over joints and draws),
            ``max_motion_time_s`` (``nan`` where nothing ran), ``first_index``
            (the index of its first setting).
        """
        cols = [c for p in self.spec.parameters if not p.random for c in p.columns]
        groups: dict = {}
        for r in self.rows:
            groups.setdefault(tuple(r[c] for c in cols), []).append(r)
        out = []
        for key, rows in groups.items():
            ok = [r for r in rows if r["status"] == "ok"]
            err = np.array([r["max_contour_error_m"] for r in ok])
            sat = [r[f"saturated_fraction_{j}"] for r in ok for j in JOINTS]
            out.append(
                {
                    **dict(zip(cols, key, strict=True)),
                    "settings": len(rows),
                    "failed": len(rows) - len(ok),
                    "feasible_fraction": sum(r["feasible"] for r in rows) / len(rows),
                    "median_max_contour_error_m": float(np.median(err)) if ok else math.nan,
                    "worst_max_contour_error_m": float(err.max()) if ok else math.nan,
                    "worst_saturated_fraction": float(max(sat)) if ok else math.nan,
                    "max_motion_time_s": max(r["motion_time_s"] for r in ok) if ok else math.nan,
                    "first_index": rows[0]["index"],
                }
            )
        return out

    @property
    def grid_columns(self) -> list:
        """Columns of the grid (non-random) parameters."""
        return [c for p in self.spec.parameters if not p.random for c in p.columns]

    def ranked_grid_points(self) -> list:
        """Rank the grid points by their share of feasible draws, then by their worst case.

        A random draw (a model error, say) is not a choice the user can
        make; the grid points are.  With random draws, each grid point is
        judged over all its draws.

        Returns
        -------
        list of dict
            :meth:`by_grid_point` rows, best first, each with a ``rank``
            (1 = best): the largest ``feasible_fraction`` first, ties
            broken by the smaller worst max contour error, then the smaller
            worst saturated fraction, then the shorter worst motion time
            (``nan``, nothing ran, last).
        """

        def key(g):
            def worst(name):
                x = g[name]
                return math.inf if math.isnan(x) else x

            return (
                -g["feasible_fraction"],
                worst("worst_max_contour_error_m"),
                worst("worst_saturated_fraction"),
                worst("max_motion_time_s"),
                g["first_index"],
            )

        ranked = sorted(self.by_grid_point(), key=key)
        return [{"rank": i, **g} for i, g in enumerate(ranked, 1)]


def _value(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def summary_lines(result: SweepResult, n: int = 5) -> list[str]:
    """Return the sweep's answer in a few lines, as ``mk3s-control sweep`` prints it.

    Parameters
    ----------
    result : SweepResult
        The sweep.
    n : int, default 5
        Grid points listed when the spec has random draws.

    Returns
    -------
    list of str
        Without random draws, the best setting (feasible, shortest motion).
        With random draws, the grid points ranked by their feasible share
        and worst case over the draws (:meth:`SweepResult.ranked_grid_points`),
        never an individual draw.
    """
    spec = result.spec
    if not spec.samples:
        best = result.best(1)
        if not best:
            return ["best: no setting is feasible (no saturation and contour error <= tolerance)"]
        b = best[0]
        vals = ", ".join(f"{c} = {_value(b[c])}" for c in spec.parameter_columns)
        return [
            f"best: {vals}: motion time {b['motion_time_s']:.3f} s, max contour error "
            f"{1e3 * b['max_contour_error_m']:.3f} mm"
        ]
    cols = result.grid_columns
    ranked = result.ranked_grid_points()
    lines = [
        f"grid points ranked by feasible share, then worst case over the {spec.samples} "
        "random draws:"
    ]
    for g in ranked[:n]:
        where = ", ".join(f"{c} = {_value(g[c])}" for c in cols) or "the base"
        lines.append(
            f"  {g['rank']}. {where}: feasible {100 * g['feasible_fraction']:.0f} %, max contour "
            f"error median {1e3 * g['median_max_contour_error_m']:.3f} / worst "
            f"{1e3 * g['worst_max_contour_error_m']:.3f} mm, worst saturated "
            f"{100 * g['worst_saturated_fraction']:.2f} %, worst motion time "
            f"{g['max_motion_time_s']:.3f} s" + (f", {g['failed']} failed" if g["failed"] else "")
        )
    if len(ranked) > n:
        lines.append(f"  ... {len(ranked) - n} more grid points in summary.pdf")
    return lines
