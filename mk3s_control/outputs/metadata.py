"""JSON descriptions of what the toolbox writes: sidecars, metrics, models, configurations.

One naming convention in every file, after the chapter (see
:mod:`mk3s_control.outputs.export` for which signal a robot controller wants):

``q``
    The **planned** joint angle [rad]: the realizable trajectory of section 3
    (``trajectory.csv``: ``q1..q3``, ``qd1..qd3``, ``qdd1..qdd3``).
``u``
    The **taught data** [rad]: the compensator's output (section 3.4,
    eq. 16 applied to ``q``), what the servo controller receives
    (``trajectory.csv``: ``u1..u3``).
``theta``
    The **servo's** joint angle [rad], simulated (eq. 4; ``response.csv``:
    ``theta1..3``, ``thetad1..3``, ``thetadd1..3``) or measured (the run-log
    format ``t,u1..u3,theta1..theta3``).

:func:`trajectory_sidecar` is ``trajectory.json`` beside ``trajectory.csv``
(units, sample time, joint names, version, configuration);
:func:`metrics_document` is ``metrics.json`` (both methods and the
configuration) and ``simulate --json``; :func:`models_document` is
``models --json``; :func:`config_digest` names a configuration in a few
characters (the report's footer, the reprs).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from mk3s_control.config.digest import config_digest, config_document
from mk3s_control.exceptions import ParameterError
from mk3s_control.fileio import json_value

if TYPE_CHECKING:
    from mk3s_control.closedloop.experiment import ExperimentResult
    from mk3s_control.config import Config
    from mk3s_control.trajectory import Trajectory

__all__ = [
    "JOINT_NAMES",
    "NAMING",
    "RESPONSE_COLUMNS",
    "TRAJECTORY_COLUMNS",
    "check_joint_names",
    "config_digest",
    "config_document",
    "json_value",
    "metrics_document",
    "models_document",
    "response_arrays",
    "response_csv",
    "response_npz",
    "toolpath_document",
    "trajectory_sidecar",
]

#: Default joint names of the files (ROS ``joint_names``).
JOINT_NAMES = ("joint1", "joint2", "joint3")
#: The naming convention of every file (see the module docstring).
NAMING = {
    "q": "planned joint angle [rad] (the realizable trajectory, section 3)",
    "u": "taught data [rad]: the compensator's output sent to the servo controller "
    "(section 3.4, eq. 16); it already holds the delay compensation for the servo model",
    "theta": "the servo's joint angle [rad], simulated (eq. 4) or measured",
}


def _joint_columns(prefix: str, unit: str, text: str) -> list[tuple[str, str, str]]:
    return [(f"{prefix}{j}", unit, f"{text}, joint {j}") for j in (1, 2, 3)]


#: Columns of ``trajectory.csv`` (``Trajectory.to_csv``): name, unit, meaning.
TRAJECTORY_COLUMNS = (
    ("t", "s", "time from the start of the plan"),
    *_joint_columns("q", "rad", "planned joint angle q"),
    *_joint_columns("qd", "rad/s", "planned joint velocity"),
    *_joint_columns("qdd", "rad/s^2", "planned joint acceleration"),
    *_joint_columns("u", "rad", "taught data u (compensator output, eq. 16)"),
    ("x", "m", "planned end-effector x (eq. 1 of q)"),
    ("y", "m", "planned end-effector y"),
    ("z", "m", "planned end-effector z"),
    ("speed", "m/s", "planned end-effector speed |J(q) qd| (eq. 2)"),
    ("segment", "-", "the piece of the plan the sample belongs to"),
)
#: Columns of ``response.csv`` (:func:`response_csv`): name, unit, meaning.
RESPONSE_COLUMNS = (
    ("t", "s", "time from the start of the plan (settling included)"),
    *_joint_columns("u", "rad", "taught data u as sent (held from this sample to the next)"),
    *_joint_columns(
        "theta",
        "rad",
        "servo joint angle theta as measured (simulated, eq. 4; with [real_servo] "
        "quantization or noise, the encoder's reading)",
    ),
    *_joint_columns("thetad", "rad/s", "servo joint velocity"),
    *_joint_columns("thetadd", "rad/s^2", "servo joint acceleration (saturated, eq. 4)"),
    *_joint_columns("sat", "-", "1 if the joint saturates in the interval from this sample"),
    ("x", "m", "simulated end-effector x (eq. 1 of theta)"),
    ("y", "m", "simulated end-effector y"),
    ("z", "m", "simulated end-effector z"),
    ("speed", "m/s", "simulated end-effector speed"),
    ("contour_error", "m", "distance from the objective path (constraint 7)"),
)


def _version() -> str:
    from mk3s_control.version import __version__

    return __version__


def _columns(spec: Iterable[tuple[str, str, str]], header: Iterable[str]) -> list[dict[str, str]]:
    units = {name: (unit, text) for name, unit, text in spec}
    return [{"name": c, "unit": units[c][0], "description": units[c][1]} for c in header]


def trajectory_sidecar(
    trajectory: Trajectory,
    *,
    config: Config | None = None,
    method: str | None = None,
    taught: bool = True,
    joint_names: Sequence[str] = JOINT_NAMES,
) -> dict[str, Any]:
    """Describe a ``trajectory.csv``: units of its columns, sample time, joints, version.

    Parameters
    ----------
    trajectory : Trajectory
        The trajectory written to the CSV file.
    config : Config, optional, keyword-only
        The configuration that planned it (stored with its digest).
    method : str, optional, keyword-only
        The planner, ``"proposed"`` or ``"conventional"``.
    taught : bool, keyword-only, default True
        Whether the file has the taught data columns ``u1..u3``.
    joint_names : sequence of 3 str, keyword-only
        Names of the joints, in column order.

    Returns
    -------
    dict
        JSON-ready: ``format``, ``package`` (name, version), ``file``,
        ``method``, ``sample_time_s``, ``samples``, ``duration_s``,
        ``joint_names``, ``naming`` (:data:`NAMING`: ``q`` the plan, ``u``
        the taught data, ``theta`` the servo's angle), ``columns`` (name,
        unit, description of every column in file order) and, with a
        configuration, ``configuration`` and ``config_digest``.
    """
    names = check_joint_names(joint_names)
    header = [c for c, _, _ in TRAJECTORY_COLUMNS if taught or not c.startswith("u")]
    doc = {
        "format": "mk3s_control trajectory.csv sidecar",
        "format_version": 1,
        "package": {"name": "mk3s_control", "version": _version()},
        "file": "trajectory.csv",
        "method": method,
        "sample_time_s": trajectory.sample_time,
        "samples": len(trajectory),
        "duration_s": trajectory.duration,
        "joint_names": names,
        "naming": dict(NAMING),
        "columns": _columns(TRAJECTORY_COLUMNS, header),
    }
    if config is not None:
        doc["config_digest"] = config_digest(config)
        doc["configuration"] = config_document(config)
        if config.toolpath is not None:
            doc["toolpath"] = toolpath_document(config)
    return doc


def toolpath_document(config: Config) -> dict[str, Any] | None:
    """Describe a configuration's ``[path] file``: what was read and what preprocessing changed.

    Parameters
    ----------
    config : Config
        The configuration.

    Returns
    -------
    dict or None
        JSON-ready: ``file``, ``sha256`` (of its bytes), ``points_read``,
        ``duplicates_merged``, ``collinear_merged``, ``points_kept``,
        ``arcs`` and ``preprocess`` (whether it was on); None without a file.
    """
    tp = config.toolpath
    if tp is None:
        return None
    pre = tp.preprocessing
    return {
        "file": tp.source,
        "sha256": config.path_file_sha256,
        "points_read": pre.points_read,
        "duplicates_merged": pre.duplicates_merged,
        "collinear_merged": pre.collinear_merged,
        "points_kept": pre.points_kept,
        "arcs": tp.arcs,
        "preprocess": config.path.preprocess,
    }


def response_arrays(result: ExperimentResult) -> dict[str, np.ndarray]:
    """Return the columns of ``response.csv`` by name (:data:`RESPONSE_COLUMNS`).

    Parameters
    ----------
    result : ExperimentResult
        A run of :func:`~mk3s_control.closedloop.experiment.run_experiment`.

    Returns
    -------
    dict of str to ndarray
        Each column, shape (n,), in SI units (``t`` [s], ``u1`` [rad], ...,
        ``contour_error`` [m]), in the order of :data:`RESPONSE_COLUMNS`.
    """
    loop = result.closed_loop
    r = loop.response
    cols = [loop.t]
    for arr in (loop.u, loop.measured_theta, r.thetad, r.thetadd, r.saturated.astype(float)):
        cols += [arr[:, j] for j in range(3)]
    cols += [loop.x[:, 0], loop.x[:, 1], loop.x[:, 2], loop.speed, loop.contour_error]
    return {name: np.asarray(c) for (name, _, _), c in zip(RESPONSE_COLUMNS, cols, strict=True)}


def response_csv(result: ExperimentResult) -> str:
    """Render a closed-loop run as the text of ``response.csv`` (columns :data:`RESPONSE_COLUMNS`).

    Parameters
    ----------
    result : ExperimentResult
        A run of :func:`~mk3s_control.closedloop.experiment.run_experiment`.

    Returns
    -------
    str
        CSV text, 17 significant digits.  Its columns ``t, u1..u3,
        theta1..theta3`` make it a run log
        (:func:`~mk3s_control.io.runlog.read_run_log` reads it): the taught
        data sent and the angles measured; the positions, speed and contour
        error are the true arm's.
    """
    from mk3s_control.fileio import csv_text

    arrays = response_arrays(result)
    return csv_text(list(arrays), list(arrays.values()))


def response_npz(result: ExperimentResult) -> bytes:
    """Render a closed-loop run as an uncompressed numpy ``.npz`` (``response.npz``).

    Parameters
    ----------
    result : ExperimentResult
        A run of :func:`~mk3s_control.closedloop.experiment.run_experiment`.

    Returns
    -------
    bytes
        The file: one float64 array per column of :data:`RESPONSE_COLUMNS`
        (the names of ``response.csv``), no pickled objects.  Uncompressed:
        at a million samples it is written in a fraction of the time the
        CSV text takes (8 bytes a value against about 24), and read back
        exactly.
    """
    import io

    buf = io.BytesIO()
    # Any: np.savez's stubs type **kwds like its allow_pickle (bool)
    arrays: dict[str, Any] = response_arrays(result)
    np.savez(buf, **arrays)
    return buf.getvalue()


def _method_entry(result: ExperimentResult) -> dict[str, Any]:
    from dataclasses import asdict

    from mk3s_control.closedloop.metrics import plan_marks

    rep = result.constraints
    limits = np.asarray(result.config.servo.max_joint_accel)
    plan_limits = np.asarray(result.planning_robot.max_joint_accel)
    return {
        "method": result.method,
        "compensator": result.config.compensator.kind,
        **result.metrics.to_dict(),
        "plan": {
            "planning_accel_limit_rad_per_s2": plan_limits.tolist(),
            "max_accel_over_limit": (rep.accel_ratio * plan_limits / limits).tolist(),
            "max_line_speed_m_per_s": rep.max_line_speed,
            "max_corner_speed_m_per_s": None
            if np.isnan(rep.max_corner_speed)
            else rep.max_corner_speed,
            "max_path_deviation_m": rep.max_deviation,
            "constraints_ok": bool(rep.ok),
            "via_fallbacks": len(result.plan.fallbacks),
            "via_fallback_runs": list(result.plan.fallbacks),
            "at_limit_intervals": [asdict(m) for m in plan_marks(rep)],
        },
    }


def metrics_document(
    results: Iterable[ExperimentResult], *, extra: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """Gather the metrics of runs of one configuration (``metrics.json``, ``simulate --json``).

    Parameters
    ----------
    results : sequence of ExperimentResult
        Runs of the same configuration, the first one the main run (the
        method whose files ``simulate`` writes); typically proposed and
        conventional.
    extra : dict, optional, keyword-only
        More keys for the main run's entry.

    Returns
    -------
    dict
        JSON-ready: the main run's entry at the top level (``method``,
        ``compensator``, the :class:`~mk3s_control.closedloop.metrics.Metrics` keys
        with units in their names, ``plan``: the plan against (5)-(7) and
        ``via_fallbacks``, how many via-point runs were cut where they would
        have left the tube, named in ``via_fallback_runs``), then
        ``methods`` (an entry per run, by method), ``toolpath``
        (:func:`toolpath_document`, None without a file), ``tolerance_m``, ``package``,
        ``config_digest`` and ``configuration``.

    Raises
    ------
    ParameterError
        If ``results`` is empty or its runs are of different configurations.
    """
    results = list(results)
    if not results:
        raise ParameterError("results must hold at least one ExperimentResult")
    config = results[0].config
    if any(r.config != config for r in results[1:]):
        raise ParameterError("results must all be runs of the same configuration")
    entries = {r.method: _method_entry(r) for r in results}
    main = dict(entries[results[0].method], **(extra or {}))
    return json_value(
        {
            **main,
            "methods": entries,
            "toolpath": toolpath_document(config),
            "tolerance_m": config.planner.tolerance,
            "package": {"name": "mk3s_control", "version": _version()},
            "config_digest": config_digest(config),
            "configuration": config_document(config),
        }
    )


def _tf_entry(sys: Any) -> dict[str, Any]:
    return {
        "name": sys.name,
        "input": sys.input_labels[0],
        "output": sys.output_labels[0],
        "num": [float(c) for c in np.asarray(sys.num[0][0], dtype=float)],
        "den": [float(c) for c in np.asarray(sys.den[0][0], dtype=float)],
        "poles_rad_per_s": [complex(p) for p in sys.poles()],
        "zeros_rad_per_s": [complex(z) for z in sys.zeros()],
    }


def models_document(
    kp: float, kv: float, mu1: complex = -60.0, mu2: complex = -60.0, gamma: float = -200.0
) -> dict[str, Any]:
    """Describe the servo, the Goto compensator and the tracking system (``models --json``).

    Parameters
    ----------
    kp, kv : float
        Servo gains [1/s].
    mu1, mu2 : float or complex
        Regulator poles [rad/s].
    gamma : float
        Observer pole [rad/s].

    Returns
    -------
    dict
        JSON-ready: ``servo`` (``G``, eq. 4: coefficients, poles, natural
        frequency, damping ratio, lag ``1/Kp``, 1 %-flat bandwidth),
        ``compensator`` (``F``, eq. 16: ``a0..a3``, coefficients, poles,
        zeros, ``F(0)``), ``tracking`` (``T = G F``: ``P``, ``Q``,
        coefficients, zero, residual lag, flat bandwidth); a complex number
        as ``{"real": ..., "imag": ...}``.

    Raises
    ------
    ParameterError
        For invalid gains or poles.
    """
    from mk3s_control.models.compensator import (
        goto_coefficients,
        goto_compensator,
        residual_lag,
        tracking_tf,
    )
    from mk3s_control.models.frequency import flat_bandwidth
    from mk3s_control.models.servo import servo_tf

    c = goto_coefficients(kp, kv, mu1, mu2, gamma)
    g = servo_tf(kp, kv)
    f = goto_compensator(kp, kv, mu1, mu2, gamma)
    t = tracking_tf(kp, kv, mu1, mu2, gamma)
    kp, kv = float(kp), float(kv)
    doc = {
        "package": {"name": "mk3s_control", "version": _version()},
        "gains": {"position_gain_per_s": kp, "velocity_gain_per_s": kv},
        "poles_rad_per_s": {"mu1": mu1, "mu2": mu2, "gamma": gamma},
        "servo": {
            **_tf_entry(g),
            "equation": "(4)",
            "natural_frequency_rad_per_s": float(np.sqrt(kp * kv)),
            "damping_ratio": float(np.sqrt(kv / kp) / 2),
            "lag_s": 1.0 / kp,
            "flat_bandwidth_rad_per_s": flat_bandwidth(g),
        },
        "compensator": {
            **_tf_entry(f),
            "equation": "(16), without the printed leading minus: F(0) = +1",
            "a": [c.a0, c.a1, c.a2, c.a3],
            "dc_gain": float(np.real(f.dcgain())),
        },
        "tracking": {
            **_tf_entry(t),
            "P": c.P,
            "Q": c.Q,
            "zero_rad_per_s": -c.Q / c.P,
            "residual_lag_s": residual_lag(kp, kv, mu1, mu2, gamma),
            "flat_bandwidth_rad_per_s": flat_bandwidth(t),
        },
    }
    return json_value(doc)


def check_joint_names(names: Sequence[str]) -> list[str]:
    """Check three joint names.

    Parameters
    ----------
    names : sequence of 3 str
        Names, e.g. :data:`JOINT_NAMES`.

    Returns
    -------
    list of str

    Raises
    ------
    ParameterError
        Unless there are 3 distinct, non-empty names.
    """
    names = [str(n) for n in names]
    if len(names) != 3 or any(not n.strip() for n in names) or len(set(names)) != 3:
        raise ParameterError(f"joint_names must be 3 distinct non-empty names, got {names!r}")
    return names
