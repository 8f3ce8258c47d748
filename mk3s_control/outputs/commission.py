"""The files of a commissioning (``mk3s-control commission CONFIG -o DIR``), as text.

:func:`commission_files` renders a
:class:`~mk3s_control.realarm.commission.CommissionResult` as the folder's
text files; the command writes them, with the report page of
:mod:`mk3s_control.reporting.commission_page`, into one atomic stage
(:func:`mk3s_control.fileio.prepare_output_folder`):

* ``commissioned.toml``: the data sheet's configuration with the fitted
  ``[servo]`` and the chosen limits and margins, each such key with a
  comment line above it saying where it came from; it loads with
  :func:`~mk3s_control.config.load_config`;
* ``taught.csv``: the final taught data ``t,u1,u2,u3`` (pre-roll, plan,
  settle rows; ``t = 0`` at the plan's first sample);
* ``trajectory.csv``: the final plan (the ``plan`` command's columns) with
  the final taught data on its samples;
* ``trials.csv``: one row a trial (:data:`TRIALS_COLUMNS`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from mk3s_control.realarm.commission import CommissionResult

__all__ = [
    "COMMISSION_FILES",
    "TRIALS_COLUMNS",
    "commission_files",
    "commissioned_toml",
    "trials_csv",
]

#: The files of a commissioning folder (the report page included).
COMMISSION_FILES = (
    "commissioned.toml",
    "taught.csv",
    "trajectory.csv",
    "trials.csv",
    "commission.pdf",
)

#: Columns of ``trials.csv``: name, unit, meaning.
TRIALS_COLUMNS = (
    ("trial", "-", "trial number, from 0"),
    ("kind", "-", "safe, identify, learn or retime"),
    ("stage", "-", "the plan the trial ran: 0 the safe one, then one per re-plan"),
    ("accel_headroom", "-", "the plan's headroom below its acceleration limits"),
    ("motion_time_s", "s", "the plan's motion time"),
    ("path_error_m", "m", "largest distance from the planned path"),
    ("contour_error_m", "m", "largest distance from the objective path (constraint 7)"),
    (
        "peak_demand_ratio",
        "-",
        "largest estimated demand over the estimated limit, over the joints",
    ),
    ("saturated", "-", "1 if the estimated demand exceeded a joint's limit, else 0"),
    ("seconds", "s", "wall time of the trial: its plan, run and learning step"),
)


def trials_csv(result: CommissionResult) -> str:
    """Render the trials as ``trials.csv`` (:data:`TRIALS_COLUMNS`).

    Parameters
    ----------
    result : CommissionResult
        A commissioning.

    Returns
    -------
    str
        CSV text, one row a trial; numbers with 17 significant digits.
    """
    tr = result.trials
    rows = [",".join(c[0] for c in TRIALS_COLUMNS)]
    for r in tr:
        numbers = (
            r.headroom,
            r.motion_time,
            r.path_error,
            r.contour_error,
            max(r.peak_demand_ratio),
        )
        cells = [str(r.trial), r.kind, str(r.stage)]
        cells += [f"{float(x):.17g}" for x in numbers]
        cells += [str(int(r.saturated)), f"{r.seconds:.17g}"]
        rows.append(",".join(cells))
    return "\n".join(rows) + "\n"


def commissioned_toml(result: CommissionResult) -> str:
    """Render the commissioned configuration as TOML, the keys set with where they came from.

    Parameters
    ----------
    result : CommissionResult
        A commissioning.

    Returns
    -------
    str
        :func:`~mk3s_control.config.render.config_to_toml` of
        ``result.config`` with a header and, above each key the
        commissioning set, a ``# commissioned: ...`` line; it loads back
        equal to ``result.config``.
    """
    from mk3s_control.config.render import config_to_toml

    lines = config_to_toml(result.config).splitlines()
    table = ""
    out = [
        "# Commissioned by mk3s-control commission: the data sheet's configuration with the",
        f"# servo fitted on the arm and the limits and margins chosen in {len(result.trials)} "
        f"trials (trial {result.final_trial} ran the final taught data).",
    ]
    for line in lines:
        stripped = line.strip()
        if stripped.startswith("[") and stripped.endswith("]"):
            table = stripped[1:-1]
        name = stripped.split("=", 1)[0].strip() if "=" in stripped else ""
        where = result.provenance.get(f"{table}.{name}") if name else None
        if where and not stripped.startswith("#"):
            out.append(f"# commissioned: {where}")
        out.append(line)
    return "\n".join(out) + "\n"


def commission_files(result: CommissionResult) -> dict[str, str]:
    """Render the text files of a commissioning folder.

    Parameters
    ----------
    result : CommissionResult
        A commissioning.

    Returns
    -------
    dict of str to str
        ``commissioned.toml``, ``taught.csv``, ``trajectory.csv`` and
        ``trials.csv`` by name (the report page is drawn by
        :mod:`mk3s_control.reporting.commission_page`).
    """
    import tempfile
    from pathlib import Path

    from mk3s_control.realarm.arms import taught_csv

    setup = result.setup
    n = len(setup.plan.trajectory)
    on_plan = np.asarray(result.u)[setup.preroll : setup.preroll + n]
    with tempfile.TemporaryDirectory() as tmp:
        path = setup.plan.trajectory.to_csv(Path(tmp) / "trajectory.csv", taught=on_plan)
        trajectory = path.read_text(encoding="utf-8")
    return {
        "commissioned.toml": commissioned_toml(result),
        "taught.csv": taught_csv(result.t, result.u),
        "trajectory.csv": trajectory,
        "trials.csv": trials_csv(result),
    }
