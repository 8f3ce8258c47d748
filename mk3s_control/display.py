"""Short text and HTML views of results for the terminal and Jupyter (no numerics, no matplotlib).

The result classes (:class:`~mk3s_control.closedloop.experiment.ExperimentResult`,
:class:`~mk3s_control.closedloop.metrics.Metrics`, :class:`~mk3s_control.trajectory.Trajectory`,
:class:`~mk3s_control.sweep.SweepResult`, ...) hold long arrays; their
``repr`` stays one short line and their ``_repr_html_`` is a small table,
built with the helpers here.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence

__all__ = ["html_table", "short", "short_repr"]


def short(value: object) -> str:
    """Format a value compactly: floats to 4 significant digits, tuples element-wise.

    Parameters
    ----------
    value : object
        A number, string, tuple or list (anything else goes through ``str``).

    Returns
    -------
    str
        ``nan`` for a NaN, ``"x"`` for a string ``x``, ``(a, b, c)`` for a tuple.
    """
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.4g}"
    if isinstance(value, complex):
        return f"{value:.4g}"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, (tuple, list)):
        inner = ", ".join(short(v) for v in value)
        return f"({inner})" if isinstance(value, tuple) else f"[{inner}]"
    return str(value)


def short_repr(name: str, fields: dict) -> str:
    """Return ``name(key=value, ...)`` with every value through :func:`short`.

    Parameters
    ----------
    name : str
        The class name.
    fields : dict
        Field name to value, in display order; a value that is already a
        ``str`` wrapped in angle brackets (``"<6313 samples>"``) is shown as is.

    Returns
    -------
    str
        One line.
    """
    parts = []
    for key, value in fields.items():
        text = value if isinstance(value, str) and value.startswith("<") else short(value)
        parts.append(f"{key}={text}")
    return f"{name}({', '.join(parts)})"


def html_table(
    header: Sequence[str], rows: Sequence[Sequence[object]], *, caption: str | None = None
) -> str:
    """Return a plain HTML table (escaped text cells) for ``_repr_html_``.

    Parameters
    ----------
    header : sequence of str
        Column headings.
    rows : sequence of sequence
        Cells, one sequence per row; values other than ``str`` go through
        :func:`short` (floats to 4 significant digits).
    caption : str, optional, keyword-only
        Caption above the table.

    Returns
    -------
    str
        ``<table>...</table>``.
    """

    def cell(tag, value):
        text = value if isinstance(value, str) else short(value)
        return f"<{tag}>{html.escape(text)}</{tag}>"

    out = ["<table>"]
    if caption:
        out.append(f"<caption>{html.escape(caption)}</caption>")
    out.append("<thead><tr>" + "".join(cell("th", h) for h in header) + "</tr></thead>")
    out.append("<tbody>")
    out += ["<tr>" + "".join(cell("td", c) for c in row) + "</tr>" for row in rows]
    out.append("</tbody></table>")
    return "".join(out)
