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
    from mk3s_control.config import Config
    from mk3s_control.trajectory import Trajectory

__all__ = [
    "EXPORT_FORMATS",
    "SIGNALS",
    "check_trajectory",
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


#: How far [m] a trajectory's ``x`` may lie from the forward kinematics of its ``q``
#: (the planner's positions agree to ~1e-15 m; the CSV keeps 17 digits).
_FK_ATOL = 1e-9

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
    from mk3s_control.fileio import atomic_write_bytes

    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ParameterError(f"path directory does not exist: {str(folder)!r}")
    return atomic_write_bytes(path, _npz_bytes(trajectory, taught, metadata))


def _npz_bytes(trajectory, taught, metadata) -> bytes:
    """Return the bytes of :func:`write_npz`'s file."""
    from mk3s_control import validation as v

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
    return buf.getvalue()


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
    force: bool = False,
) -> str:
    """Convert a ``trajectory.csv`` to npz or a ROS JointTrajectory JSON file (``export``).

    Parameters
    ----------
    source : str or os.PathLike
        A trajectory CSV file (:meth:`Trajectory.to_csv`, the
        ``trajectory.csv`` of ``plan`` and ``simulate``).  Its sidecar (the
        same name with ``.json``), if present, is carried into the npz
        metadata and gives the default joint names and the configuration
        the trajectory is checked against (:func:`check_trajectory`).
    output : str or os.PathLike
        The file to write (atomically), ``"-"`` for standard output, or a
        FIFO or character device to write into; the rule of
        :mod:`mk3s_control.outputs.destination` (checked before any work).
    fmt : {"joint-trajectory", "npz"}, keyword-only
        Output format.
    signal : {"plan", "taught"}, optional, keyword-only
        For ``"joint-trajectory"``: which signal (:func:`joint_trajectory`;
        default ``"plan"``).  The npz file holds both, so a signal is refused there.
    joint_names : sequence of 3 str, optional, keyword-only
        Joint names; default the sidecar's, else :data:`JOINT_NAMES`.
    force : bool, keyword-only, default False
        Replace an input or another command's file, and write a trajectory
        that fails :func:`check_trajectory`.

    Returns
    -------
    str
        The file written (``"standard output"`` for ``-``).

    Raises
    ------
    ParameterError
        For a bad source file, format, signal, names or output, or a
        trajectory a robot must not run.
    """
    from mk3s_control.outputs.destination import prepare_file
    from mk3s_control.trajectory import Trajectory, read_taught_data

    if fmt not in EXPORT_FORMATS:
        raise ParameterError(f"format must be one of {EXPORT_FORMATS}, got {fmt!r}")
    if fmt == "npz" and signal is not None:
        raise ParameterError(
            "--signal applies to joint-trajectory; an npz file holds both q and u"
        )
    source = Path(source)
    side = source.with_suffix(".json")
    dest = prepare_file(output, command="export", inputs=(source, side), force=force)
    traj = Trajectory.from_csv(source)
    sidecar = _read_sidecar(side)
    if not force:
        check_trajectory(traj, _sidecar_config(sidecar, side), source=str(source))
    names = joint_names or (sidecar or {}).get("joint_names") or JOINT_NAMES
    names = check_joint_names(names)
    if fmt == "npz":
        try:
            taught = read_taught_data(source)
        except ParameterError:
            taught = None  # a plan without taught data
        meta = trajectory_sidecar(traj, taught=taught is not None, joint_names=names)
        if sidecar is not None:
            meta["source_sidecar"] = sidecar
        return dest.write_bytes(_npz_bytes(traj, taught, meta))
    signal = "plan" if signal is None else signal
    taught = read_taught_data(source) if signal == "taught" else None
    msg = joint_trajectory(traj, taught=taught, signal=signal, joint_names=names)
    return dest.write_text(json.dumps(msg, separators=(",", ":")) + "\n")


def _sidecar_config(sidecar, path):
    from mk3s_control.config import config_from_dict, default_config
    from mk3s_control.exceptions import Mk3sError

    doc = (sidecar or {}).get("configuration")
    if doc is None:
        return default_config()
    try:
        return config_from_dict(doc)
    except (Mk3sError, TypeError, ValueError, KeyError) as exc:
        raise ParameterError(
            f"sidecar {str(path)!r}: its configuration is invalid: {exc}"
        ) from None


def check_trajectory(traj: Trajectory, config: Config, *, source: str = "trajectory") -> None:
    """Refuse a trajectory a robot must not run: over the limits (5)-(6), or not continuous.

    Parameters
    ----------
    traj : Trajectory
        The trajectory (read from a file, perhaps edited by hand).
    config : Config
        The configuration it claims to be planned with (its sidecar's;
        the chapter's without one).
    source : str, keyword-only
        The file, for the message.

    Raises
    ------
    ParameterError
        One line naming the file, the sample and the check it fails.

    Notes
    -----
    Constraint (5), ``|qdd_j| <= qdd_j^max``, and (6), the speed ``v <=
    v_r``, each within :data:`~mk3s_control.slack.PLAN_RTOL`.  Continuity:
    a motion whose acceleration stays within ``qdd^max`` changes its joint
    velocity by at most ``qdd^max t_s`` in a sample, and its angle by
    ``t_s (qd[k] + qd[k+1]) / 2`` within ``qdd^max t_s^2 / 4`` (the
    trapezoid rule's error for a velocity of slope at most ``qdd^max``);
    and the end-effector positions ``x`` are the forward kinematics of
    ``q`` (so a joint offset by a constant is caught).  A plan of the
    planner meets all of them to rounding.
    """
    from mk3s_control.models.kinematics import forward_kinematics
    from mk3s_control.slack import PLAN_RTOL, SIM_RTOL, within

    robot = config.robot_params
    amax = np.asarray(robot.max_joint_accel, dtype=float)
    ts = traj.sample_time
    rated = config.planner.rated_speed

    def refuse(k, what):
        raise ParameterError(
            f"{source}: sample {int(k)} (t = {float(traj.t[k]):.6g} s) {what}; a robot must not "
            "run it (export --force writes it anyway)"
        )

    ratio = np.abs(traj.qdd) / amax
    if not within(float(ratio.max()), 1.0, PLAN_RTOL):
        k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        refuse(
            k,
            f"has joint {j + 1} acceleration {float(traj.qdd[k, j]):.6g} rad/s^2 beyond "
            f"its limit {float(amax[j]):.6g} (constraint 5)",
        )
    if not within(float(traj.speed.max()), rated, PLAN_RTOL):
        fast = int(np.argmax(traj.speed))
        refuse(
            fast,
            f"has speed {float(traj.speed[fast]):.6g} m/s beyond the rated {rated:.6g} m/s "
            "(constraint 6)",
        )
    if len(traj) > 1:
        dqd = np.abs(np.diff(traj.qd, axis=0)) / (amax * ts)
        mid = 0.5 * ts * (traj.qd[1:] + traj.qd[:-1])
        scale = 1.0 + np.abs(traj.q[1:])
        dq = np.abs(np.diff(traj.q, axis=0) - mid) / (amax * ts**2 / 4 + 1e-12 * scale)
        for name, r in (("velocity", dqd), ("angle", dq)):
            if not within(float(r.max()), 1.0, SIM_RTOL):
                k, j = np.unravel_index(int(np.argmax(r)), r.shape)
                refuse(
                    k + 1,
                    f"jumps in joint {j + 1}'s {name} by {float(r[k, j]):.3g} x what "
                    f"its acceleration limit allows in one sample (not continuous)",
                )
    err = np.linalg.norm(forward_kinematics(traj.q, robot.link_lengths) - traj.x, axis=1)
    if not within(float(err.max()) / _FK_ATOL, 1.0, PLAN_RTOL):
        far = int(np.argmax(err))
        refuse(
            far,
            f"has x, y, z {float(err[far]) * 1e3:.3g} mm from the forward kinematics of its "
            "joint angles (edited q or x)",
        )


def _read_sidecar(path):
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ParameterError(f"sidecar {str(path)!r} is not valid JSON: {exc}") from None
    return doc if isinstance(doc, dict) else None
