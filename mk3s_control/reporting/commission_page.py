"""The report page of a commissioning: how the trials converged (matplotlib).

:func:`plot_commission` draws a
:class:`~mk3s_control.realarm.commission.CommissionResult`;
:func:`write_commission_page` writes it as a one-page PDF with fixed
metadata (the same result gives the same bytes), atomically.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mk3s_control.realarm.commission import CommissionResult

__all__ = ["plot_commission", "write_commission_page"]

_KIND_MARKERS = {"safe": "s", "identify": "D", "learn": "o", "retime": "^"}
_METADATA = {
    "Title": "mk3s_control commissioning",
    "Author": "mk3s_control",
    "Creator": "mk3s_control",
    "Producer": "matplotlib",
    "CreationDate": None,
    "ModDate": None,
}


def plot_commission(result: CommissionResult, *, optimal_time: float | None = None) -> Figure:
    """Draw the convergence of a commissioning.

    Parameters
    ----------
    result : CommissionResult
        The commissioning.
    optimal_time : float, optional, keyword-only
        The time-optimal motion at the arm's limits [s], drawn as a line
        (with 1.10 times it) when known.

    Returns
    -------
    matplotlib.figure.Figure
        Left: the path error and the contour error per trial, in ``rho``
        (log scale; lines at ``0.05 rho`` and ``rho``).  Middle: the
        motion time per trial [s].  Right: the peak estimated demand over
        the estimated limit per trial (line at 1).  Markers by kind (safe,
        identify, learn, retime); the final trial ringed.
    """
    import matplotlib.pyplot as plt

    rho = result.config.planner.tolerance
    tr = result.trials
    k = np.array([r.trial for r in tr])
    fig, axes = plt.subplots(1, 3, figsize=(11.7, 4.6), layout="constrained")
    ax_e, ax_t, ax_d = axes
    series = (
        (ax_e, [r.path_error / rho for r in tr], "tab:blue", "from the plan"),
        (ax_e, [r.contour_error / rho for r in tr], "tab:red", "from the objective path"),
        (ax_t, [r.motion_time for r in tr], "tab:green", "motion time"),
        (ax_d, [max(r.peak_demand_ratio) for r in tr], "tab:purple", "peak demand / limit"),
    )
    for ax, values, color, label in series:
        ax.plot(k, values, "-", color=color, lw=1, label=label)
        for kind, marker in _KIND_MARKERS.items():
            sel = [i for i, r in enumerate(tr) if r.kind == kind]
            if sel:
                ax.plot(k[sel], np.asarray(values)[sel], marker, color=color, ms=6)
        ax.plot(
            [k[result.final_trial]], [values[result.final_trial]], "o", mfc="none", mec="k", ms=12
        )
    ax_e.set_yscale("log")
    ax_e.axhline(1.0, color="k", ls="--", lw=0.8)
    ax_e.axhline(0.05, color="tab:blue", ls=":", lw=0.8)
    ax_e.set_ylabel("largest error [rho]")
    ax_e.legend(loc="upper right", fontsize=8)
    ax_t.set_ylabel("motion time [s]")
    if optimal_time is not None:
        ax_t.axhline(optimal_time, color="k", ls="--", lw=0.8, label="time optimum")
        ax_t.axhline(1.1 * optimal_time, color="k", ls=":", lw=0.8, label="1.10 x optimum")
        ax_t.legend(loc="upper right", fontsize=8)
    ax_d.axhline(1.0, color="k", ls="--", lw=0.8)
    ax_d.set_ylim(0.0, max(1.1, 1.05 * max(max(r.peak_demand_ratio) for r in tr)))
    ax_d.set_ylabel("peak demand / estimated limit")
    for ax in axes:
        ax.set_xlabel("trial")
        ax.set_xticks(k)
        ax.grid(True, alpha=0.3)
    final = tr[result.final_trial]
    fig.suptitle(
        f"Commissioning: {len(tr)} trials; final trial {final.trial} "
        f"({final.kind}) {final.motion_time:.3f} s, {final.path_error / rho:.3f} rho from the "
        f"plan, {final.contour_error / rho:.3f} rho from the path; markers: "
        + ", ".join(f"{m} {kind}" for kind, m in _KIND_MARKERS.items()),
        fontsize=9,
    )
    return fig


def write_commission_page(
    result: CommissionResult,
    path: str | os.PathLike[str],
    *,
    optimal_time: float | None = None,
) -> Path:
    """Write :func:`plot_commission` as a one-page PDF, atomically.

    Parameters
    ----------
    result : CommissionResult
        The commissioning.
    path : str or os.PathLike
        The PDF; its directory must exist.
    optimal_time : float, optional, keyword-only
        As :func:`plot_commission`.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages

    from mk3s_control.fileio import atomic_write_bytes

    fig = plot_commission(result, optimal_time=optimal_time)
    buf = io.BytesIO()
    with PdfPages(buf, metadata=_METADATA) as pdf:
        pdf.savefig(fig)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())
