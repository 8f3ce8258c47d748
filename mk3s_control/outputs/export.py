"""Trajectories for robot software: numpy ``.npz`` and ROS ``trajectory_msgs/JointTrajectory``.

Names as in every file of the toolbox (:mod:`mk3s_control.outputs.metadata`):
``q`` the planned joint angle, ``u`` the taught data, ``theta`` the servo's
angle.

Which signal does a robot controller want?  The taught data ``u`` already
contain the delay compensation for *our* servo model (eq. 4 with the
configured ``Kp, Kv``): send them to a servo controller that is that
model, the way the chapter's reference input generator does, and the joint
angles ``theta`` follow the plan ``q``.  A controller with its own servo
loop or its own feedforward (a ROS ``joint_trajectory_controller`` on
another robot, say) wants the plan ``q`` with its velocities and
accelerations: compensating twice would make it lead the plan.  Hence
``mk3s-control export --signal plan`` (default) or ``--signal taught``.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control.exceptions import ParameterError
from mk3s_control.outputs.metadata import (
    JOINT_NAMES,
    check_joint_names,
    json_value,
    trajectory_sidecar,
)

if TYPE_CHECKING:
    from mk3s_control.trajectory import Trajectory

__all__ = [
    "EXPORT_FORMATS",
    "SIGNALS",
    "export_trajectory",
    "joint_trajectory",
    "read_npz",
    "read_npz_taught",
    "time_from_start",
    "write_npz",
]

#: Formats of ``mk3s-control export``.
EXPORT_FORMATS = ("npz", "joint-trajectory")
#: Signals ``mk3s-control export --signal`` can send: the plan ``q`` or the taught data ``u``.
SIGNALS = ("plan", "taught")


def time_from_start(n: int, sample_time: float) -> list:
    """ROS ``time_from_start`` of ``n`` samples every ``sample_time``, in integer nanoseconds.

    Parameters
    ----------
    n : int
        Number of samples, >= 1.
    sample_time : float
        Sampling interval [s], > 0.

    Returns
    -------
    list of dict
        ``{"sec": int, "nanosec": int}`` with ``0 <= nanosec < 10**9``:
        sample ``k`` at ``round(k * sample_time * 1e9)`` ns, computed in
        exact rational arithmetic from the float ``sample_time`` (1 ms gives
        exactly ``k * 1000000`` ns), so the times are exact and increasing.
    """
    step = Fraction(float(sample_time)) * 10**9
    out = []
    for k in range(int(n)):
        sec, nanosec = divmod(round(k * step), 10**9)
        out.append({"sec": int(sec), "nanosec": int(nanosec)})
    return out


def joint_trajectory(
    trajectory: Trajectory,
    *,
    taught: ArrayLike | None = None,
    signal: str = "plan",
    joint_names: Sequence[str] = JOINT_NAMES,
) -> dict:
    """Render a trajectory as a ROS ``trajectory_msgs/JointTrajectory`` message (JSON-ready).

    Parameters
    ----------
    trajectory : Trajectory
        The planned trajectory.
    taught : array_like, shape (n, 3), optional, keyword-only
        Its taught data [rad]; required for ``signal="taught"``.
    signal : {"plan", "taught"}, keyword-only, default "plan"
        ``"plan"``: positions ``q``, velocities ``qd`` and accelerations
        ``qdd`` of the plan, for a controller with its own servo loop.
        ``"taught"``: positions ``u``, the set points for a servo
        controller that is the configured servo model (the delay
        compensation is in them); velocities and accelerations are left
        empty, as the message allows, because ``u`` is a sequence of held
        set points, not a motion (its second difference is many times the
        joint's acceleration limit).
    joint_names : sequence of 3 str, keyword-only
        ``joint_names`` of the message.

    Returns
    -------
    dict
        ``header`` (zero stamp, empty ``frame_id``), ``joint_names`` and
        ``points``: one per sample, each with ``positions``,
        ``velocities``, ``accelerations``, ``effort`` (empty) and
        ``time_from_start`` ``{sec, nanosec}`` (:func:`time_from_start`,
        from the first sample).

    Raises
    ------
    ParameterError
        For an unknown signal, missing or mis-shaped taught data, or bad
        joint names.
    """
    from mk3s_control import validation as v

    if signal not in SIGNALS:
        raise ParameterError(f"signal must be one of {SIGNALS}, got {signal!r}")
    names = check_joint_names(joint_names)
    if signal == "taught":
        if taught is None:
            raise ParameterError('signal="taught" needs the taught data (columns u1, u2, u3)')
        pos = v.finite_array("taught", taught)
        if pos.shape != (len(trajectory), 3):
            raise ParameterError(
                f"taught must have shape ({len(trajectory)}, 3), got shape {pos.shape}"
            )
        vel = acc = None
    else:
        pos, vel, acc = trajectory.q, trajectory.qd, trajectory.qdd
    times = time_from_start(len(trajectory), trajectory.sample_time)
    points = []
    for k, stamp in enumerate(times):
        points.append(
            {
                "positions": pos[k].tolist(),
                "velocities": [] if vel is None else vel[k].tolist(),
                "accelerations": [] if acc is None else acc[k].tolist(),
                "effort": [],
                "time_from_start": stamp,
            }
        )
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": names,
        "points": points,
    }


_NPZ_ARRAYS = ("t", "q", "qd", "qdd", "x", "speed", "labels")


def write_npz(
    path: str | os.PathLike[str],
    trajectory: Trajectory,
    *,
    taught: ArrayLike | None = None,
    metadata: dict | None = None,
) -> Path:
    """Write a trajectory (and its taught data) to a numpy ``.npz`` file, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; its folder must exist.
    trajectory : Trajectory
        The trajectory.
    taught : array_like, shape (n, 3), optional, keyword-only
        Taught data [rad], stored as ``u``.
    metadata : dict, optional, keyword-only
        JSON-ready data stored (as JSON text) under ``metadata``, e.g. a
        :func:`trajectory_sidecar`; default one made from the trajectory.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    ParameterError
        If the folder does not exist or ``taught`` has the wrong shape.

    Notes
    -----
    Arrays (SI units, the names of ``trajectory.csv``): ``t`` (n,) [s],
    ``q``, ``qd``, ``qdd`` (n, 3) [rad, rad/s, rad/s^2], ``x`` (n, 3) [m],
    ``speed`` (n,) [m/s], ``labels`` (n,) str, optional ``u`` (n, 3) [rad],
    ``sample_time`` () [s], ``joint_names`` (3,) str, ``metadata`` ()
    str.  No pickled objects: ``numpy.load(path)`` reads it with
    ``allow_pickle=False``; :func:`read_npz` returns the Trajectory.
    """
    from mk3s_control import validation as v
    from mk3s_control.fileio import atomic_write_bytes

    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ParameterError(f"path directory does not exist: {str(folder)!r}")
    # Any: np.savez_compressed's stubs type **kwds like its allow_pickle (bool)
    arrays: dict[str, Any] = {name: np.asarray(getattr(trajectory, name)) for name in _NPZ_ARRAYS}
    arrays["labels"] = arrays["labels"].astype(str)
    if taught is not None:
        u = v.finite_array("taught", taught)
        if u.shape != (len(trajectory), 3):
            raise ParameterError(f"taught must have shape ({len(trajectory)}, 3), got {u.shape}")
        arrays["u"] = u
    meta = metadata
    if meta is None:
        meta = trajectory_sidecar(trajectory, taught=taught is not None)
    names = meta.get("joint_names", list(JOINT_NAMES))
    arrays["sample_time"] = np.float64(trajectory.sample_time)
    arrays["joint_names"] = np.array(check_joint_names(names), dtype=str)
    arrays["metadata"] = np.array(json.dumps(json_value(meta), sort_keys=True))
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def _load_npz(path):
    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"path is not a file: {str(path)!r}")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise ParameterError(f"{str(path)!r} is not a numpy .npz file: {exc}") from None


def read_npz(path: str | os.PathLike[str]) -> Trajectory:
    """Read the Trajectory back from a file of :func:`write_npz`.

    Parameters
    ----------
    path : str or os.PathLike
        An ``.npz`` file written by :func:`write_npz` (``mk3s-control export
        --format npz``).

    Returns
    -------
    Trajectory
        Equal to the one written, to the bit.

    Raises
    ------
    ParameterError
        If the file is missing, not an npz file or lacks an array.
    """
    from mk3s_control.trajectory import Trajectory

    data = _load_npz(path)
    missing = [k for k in _NPZ_ARRAYS if k not in data]
    if missing:
        raise ParameterError(f"{str(path)!r} has no array(s) {', '.join(missing)}")
    return Trajectory(**{k: data[k] for k in _NPZ_ARRAYS})


def read_npz_taught(path: str | os.PathLike[str]) -> np.ndarray:
    """Read the taught data ``u`` from a file of :func:`write_npz`.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.npz`` file.

    Returns
    -------
    ndarray, shape (n, 3)
        Taught data [rad].

    Raises
    ------
    ParameterError
        If the file has no ``u`` array.
    """
    data = _load_npz(path)
    if "u" not in data:
        raise ParameterError(f"{str(path)!r} has no taught data (array u)")
    return np.array(data["u"], dtype=float)


def export_trajectory(
    source: str | os.PathLike[str],
    output: str | os.PathLike[str],
    *,
    fmt: str = "joint-trajectory",
    signal: str | None = None,
    joint_names: Sequence[str] | None = None,
) -> Path:
    """Convert a ``trajectory.csv`` to npz or a ROS JointTrajectory JSON file (``export``).

    Parameters
    ----------
    source : str or os.PathLike
        A trajectory CSV file (:meth:`Trajectory.to_csv`, the
        ``trajectory.csv`` of ``plan`` and ``simulate``).  Its sidecar (the
        same name with ``.json``), if present, is carried into the npz
        metadata and gives the default joint names.
    output : str or os.PathLike
        The file to write (atomically); its folder must exist.
    fmt : {"joint-trajectory", "npz"}, keyword-only
        Output format.
    signal : {"plan", "taught"}, optional, keyword-only
        For ``"joint-trajectory"``: which signal (:func:`joint_trajectory`;
        default ``"plan"``).  The npz file holds both, so a signal is refused there.
    joint_names : sequence of 3 str, optional, keyword-only
        Joint names; default the sidecar's, else :data:`JOINT_NAMES`.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ParameterError
        For a bad source file, format, signal or names.
    """
    from mk3s_control.fileio import atomic_write_text
    from mk3s_control.trajectory import Trajectory, read_taught_data

    if fmt not in EXPORT_FORMATS:
        raise ParameterError(f"format must be one of {EXPORT_FORMATS}, got {fmt!r}")
    source, output = Path(source), Path(output)
    traj = Trajectory.from_csv(source)
    sidecar = _read_sidecar(source.with_suffix(".json"))
    names = joint_names or (sidecar or {}).get("joint_names") or JOINT_NAMES
    names = check_joint_names(names)
    folder = output.parent if str(output.parent) else Path(".")
    if not folder.is_dir():
        raise ParameterError(f"output directory does not exist: {str(folder)!r}")
    if fmt == "npz":
        if signal is not None:
            raise ParameterError(
                "--signal applies to joint-trajectory; an npz file holds both q and u"
            )
        try:
            taught = read_taught_data(source)
        except ParameterError:
            taught = None  # a plan without taught data
        meta = trajectory_sidecar(traj, taught=taught is not None, joint_names=names)
        if sidecar is not None:
            meta["source_sidecar"] = sidecar
        return write_npz(output, traj, taught=taught, metadata=meta)
    signal = "plan" if signal is None else signal
    taught = read_taught_data(source) if signal == "taught" else None
    msg = joint_trajectory(traj, taught=taught, signal=signal, joint_names=names)
    return atomic_write_text(output, json.dumps(msg, separators=(",", ":")) + "\n")


def _read_sidecar(path):
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ParameterError(f"sidecar {str(path)!r} is not valid JSON: {exc}") from None
    return doc if isinstance(doc, dict) else None
