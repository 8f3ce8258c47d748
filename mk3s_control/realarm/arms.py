"""Arms the commissioning runs taught data on: anything ``arm(t, u) -> RunLog``.

An *arm* is a callable ``arm(t, u)``:

* ``t`` : ndarray, shape (n,), the time base [s], evenly spaced at the
  servo's sample time (``t = 0`` at the plan's first sample; the rows
  before it are the pre-roll, the arm at rest at ``u[0]``);
* ``u`` : ndarray, shape (n, 3), the taught data [rad], row ``k`` held from
  ``t[k]`` to ``t[k + 1]``;
* it returns a :class:`~mk3s_control.io.runlog.RunLog` with the same ``t``
  and ``u`` and the measured joint angles ``theta`` (n, 3) [rad].

Three arms are provided:

* :class:`SimulatedArm` (:func:`simulated_arm` of a configuration): the
  servos of ``[real_servo]`` (:mod:`mk3s_control.models.real_servo`: eq. 4
  with gains, delays, lag, friction and encoder of their own);
* :class:`CommandArm`: runs a command once a trial, ``"CMD {taught}
  {log}"``, with the path of the taught data to send (``t,u1,u2,u3``) and
  the path where the command must write the run log
  (``t,u1,u2,u3,theta1,theta2,theta3``);
* :class:`StepArm`: for an arm whose files are carried by hand; the call
  for trial ``K`` returns ``DIR/trial-K/log.csv`` if the user put it there,
  and otherwise writes ``DIR/trial-K/taught.csv`` and raises
  :class:`StepPending`.  A commissioning is deterministic in its logs, so
  running it again on the same ``DIR`` replays the trials already logged
  and stops at the first one that is not: the logs in ``DIR`` are its state.

Every log an arm returns is checked with :func:`check_log_matches`: its
``u`` columns must be what was sent, on the same time base and of the same
length; a log of another trial or plan is refused in one line.
"""

from __future__ import annotations

import os
import shlex
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.exceptions import ParameterError
from mk3s_control.io.runlog import RunLog, RunLogError

if TYPE_CHECKING:
    from mk3s_control.config import Config
    from mk3s_control.models.real_servo import RealServoResponse, ServoEffects
    from mk3s_control.params import RobotParams

__all__ = [
    "Arm",
    "CommandArm",
    "LOG_U_ATOL",
    "SimulatedArm",
    "StepArm",
    "StepPending",
    "check_log_matches",
    "read_taught_csv",
    "simulated_arm",
    "taught_csv",
]

#: ``arm(t, u) -> RunLog``: the interface every arm offers.
Arm = Callable[[np.ndarray, np.ndarray], RunLog]

#: Largest difference [rad] between a log's ``u`` and the data sent: a log written
#: with 7 significant digits of angles of a few rad passes; another plan does not.
LOG_U_ATOL = 1e-6
#: Relative tolerance on the log's time stamps, in samples.
_T_RTOL = 1e-3


class StepPending(Exception):  # noqa: N818  (a state, not a failure)
    """A step-mode trial waits for its log: its taught data has been written.

    Parameters
    ----------
    trial : int
        The trial whose log is missing.
    taught : pathlib.Path
        Where its taught data was written.
    log : pathlib.Path
        Where the log is expected.
    """

    def __init__(self, trial: int, taught: Path, log: Path) -> None:
        super().__init__(f"trial {trial}: send {taught}, then put its run log in {log}")
        self.trial, self.taught, self.log = trial, taught, log


def check_log_matches(
    log: RunLog, t: np.ndarray, u: np.ndarray, *, where: str = "the log"
) -> None:
    """Refuse a run log that does not belong to the trial whose data was ``(t, u)``.

    Parameters
    ----------
    log : RunLog
        The log returned for the trial.
    t : ndarray, shape (n,)
        The time base sent [s].
    u : ndarray, shape (n, 3)
        The taught data sent [rad].
    where : str, keyword-only
        How to name the log in the message (a file path).

    Raises
    ------
    RunLogError
        If the log has another number of rows, another time base (start or
        sample time, to a thousandth of a sample) or ``u`` columns more than
        :data:`LOG_U_ATOL` from what was sent; the message says which, and
        where the first difference is.
    """
    if not isinstance(log, RunLog):
        raise RunLogError(f"{where} must be a RunLog, got {type(log).__name__}")
    n = len(t)
    if len(log) != n:
        raise RunLogError(
            f"{where} has {len(log)} rows, the trial's taught data {n}: it is the log of "
            "another trial or plan"
        )
    dt = float(t[1] - t[0])
    off = np.abs(log.t - t) / dt
    if off.max() > _T_RTOL:
        k = int(np.argmax(off))
        raise RunLogError(
            f"{where} has t = {log.t[k]:.9g} s on row {k + 2}, the taught data "
            f"{t[k]:.9g} s: not the trial's time base"
        )
    diff = np.abs(log.u - u)
    if diff.max() > LOG_U_ATOL:
        k, j = np.argwhere(diff > LOG_U_ATOL)[0]
        raise RunLogError(
            f"{where}: u{j + 1} on row {k + 2} (t = {t[k]:.6g} s) is {log.u[k, j]:.9g} rad, "
            f"the taught data sent {u[k, j]:.9g} rad: it is the log of another trial or plan"
        )


def taught_csv(t: np.ndarray, u: np.ndarray) -> str:
    """Render taught data as CSV text ``t,u1,u2,u3`` (17 significant digits).

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time base [s].
    u : ndarray, shape (n, 3)
        Taught data [rad].

    Returns
    -------
    str
    """
    from mk3s_control.fileio import csv_text

    return csv_text(("t", "u1", "u2", "u3"), [t, *(u[:, j] for j in range(3))])


def read_taught_csv(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read taught data ``t,u1,u2,u3`` as :func:`taught_csv` writes it.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.

    Returns
    -------
    tuple of (ndarray, ndarray)
        ``t`` (n,) [s] and ``u`` (n, 3) [rad].

    Raises
    ------
    ParameterError
        If the file cannot be read or is not four numeric columns.
    """
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as err:
        raise ParameterError(f"cannot read taught data {str(path)!r}: {err}") from None
    if data.shape[1] != 4 or data.shape[0] < 2:
        raise ParameterError(f"taught data {str(path)!r} must have columns t,u1,u2,u3")
    return data[:, 0], data[:, 1:]


def _checked_input(t, u) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if t.ndim != 1 or t.shape[0] < 2 or u.shape != (t.shape[0], 3):
        raise ParameterError(
            f"an arm takes t of shape (n,) and u of shape (n, 3), got {t.shape} and {u.shape}"
        )
    return t, u


class SimulatedArm:
    """The simulated real servos of a configuration's ``[real_servo]``.

    Parameters
    ----------
    config : Config
        Its ``[real_servo]`` (gains, limits, delays, effects; ``[servo]``'s
        where a key is left out) is the arm.

    Attributes
    ----------
    runs : list of RealServoResponse
        Every run so far, with the true angles and saturation flags (the
        log carries the encoder's measured angles only).

    Notes
    -----
    :func:`~mk3s_control.models.real_servo.simulate_real_servos`: eq. (4)
    plus the effects of that module; trial ``k``'s noise is seeded
    ``noise_seed + k``.  The arm starts each run at rest at ``u[0]``.
    """

    def __init__(self, config: Config) -> None:
        from mk3s_control.config import Config

        if not isinstance(config, Config):
            raise ParameterError(f"config must be a Config, got {type(config).__name__}")
        self.robot = config.real_robot_params or config.robot_params
        self.effects = config.real_servo_effects
        self.runs: list[RealServoResponse] = []

    @classmethod
    def from_params(cls, robot: RobotParams, effects: ServoEffects | None) -> SimulatedArm:
        """Return the simulated arm of given servos and effects (no configuration).

        Parameters
        ----------
        robot : RobotParams
            The true servos: gains, limits, input delays.
        effects : ServoEffects or None
            Their lag, friction and encoder; None for eq. (4) itself.

        Returns
        -------
        SimulatedArm
        """
        arm = cls.__new__(cls)
        arm.robot, arm.effects, arm.runs = robot, effects, []
        return arm

    def __call__(self, t: np.ndarray, u: np.ndarray) -> RunLog:
        """Run taught data on the simulated servos.

        Parameters
        ----------
        t : ndarray, shape (n,)
            Time base [s], at the servo's sample time.
        u : ndarray, shape (n, 3)
            Taught data [rad].

        Returns
        -------
        RunLog
            ``t``, ``u`` and the measured angles.

        Raises
        ------
        ParameterError
            For bad shapes or values.
        """
        from mk3s_control.models.real_servo import simulate_real_servos

        t, u = _checked_input(t, u)
        kwargs = self.effects.simulation_kwargs() if self.effects is not None else {}
        seed = int(kwargs.pop("seed", 0)) + len(self.runs)
        r = self.robot
        run = simulate_real_servos(
            u,
            float(t[1] - t[0]),
            r.position_gain,
            r.velocity_gain,
            r.max_joint_accel,
            input_delay=r.input_delay,
            seed=seed,
            **kwargs,
        )
        self.runs.append(run)
        return RunLog(t, u, run.measured)


def simulated_arm(config: Config) -> SimulatedArm:
    """Return the simulated arm of a configuration's ``[real_servo]``.

    Parameters
    ----------
    config : Config
        The configuration.

    Returns
    -------
    SimulatedArm

    Raises
    ------
    ParameterError
        For a value that is not a Config.
    """
    return SimulatedArm(config)


class CommandArm:
    """An arm run by a command, once a trial: ``"CMD {taught} {log}"``.

    Parameters
    ----------
    template : str
        The command line; ``{taught}`` is replaced by the path of the
        taught data (CSV ``t,u1,u2,u3``) and ``{log}`` by the path where the
        command must write the run log (``t,u1,u2,u3,theta1,theta2,theta3``).
        Split as a POSIX shell would (``shlex``), run without a shell.
    workdir : str or os.PathLike, optional
        Where the files of each trial go (``trial-K/``); default a
        temporary folder.
    timeout : float, default 3600
        Longest a trial may take [s].

    Raises
    ------
    ParameterError
        If the template lacks ``{taught}`` or ``{log}``.
    """

    def __init__(
        self, template: str, workdir: str | os.PathLike[str] | None = None, timeout: float = 3600.0
    ) -> None:
        if not isinstance(template, str) or "{taught}" not in template or "{log}" not in template:
            raise ParameterError(
                f"arm command must contain {{taught}} and {{log}}, got {template!r}"
            )
        self.template = template
        self.workdir = Path(workdir) if workdir is not None else None
        self.timeout = float(timeout)
        self.trials = 0

    def __call__(self, t: np.ndarray, u: np.ndarray) -> RunLog:
        """Write the taught data, run the command, read and check its log.

        Parameters
        ----------
        t : ndarray, shape (n,)
            Time base [s].
        u : ndarray, shape (n, 3)
            Taught data [rad].

        Returns
        -------
        RunLog

        Raises
        ------
        ParameterError
            If the command cannot be started, fails, times out or writes no
            log (one line, with the last line of its error output).
        RunLogError
            If the log is malformed or not the trial's
            (:func:`check_log_matches`).
        """
        from mk3s_control.fileio import atomic_write_text
        from mk3s_control.io.runlog import read_run_log

        t, u = _checked_input(t, u)
        base = self.workdir
        if base is None:
            base = Path(tempfile.mkdtemp(prefix="mk3s-arm-"))
            self.workdir = base
        folder = base / f"trial-{self.trials}"
        folder.mkdir(parents=True, exist_ok=True)
        taught, log_path = folder / "taught.csv", folder / "log.csv"
        if log_path.exists():
            log_path.unlink()
        atomic_write_text(taught, taught_csv(t, u))
        args = [
            a.replace("{taught}", str(taught)).replace("{log}", str(log_path))
            for a in shlex.split(self.template)
        ]
        try:
            proc = subprocess.run(
                args, capture_output=True, text=True, timeout=self.timeout, check=False
            )
        except (OSError, ValueError) as err:
            raise ParameterError(f"arm command {args[0]!r} cannot be run: {err}") from None
        except subprocess.TimeoutExpired:
            raise ParameterError(
                f"arm command timed out after {self.timeout:g} s on trial {self.trials}"
            ) from None
        if proc.returncode != 0:
            lines = [x for x in (proc.stderr or proc.stdout or "").splitlines() if x.strip()]
            last = f": {lines[-1].strip()}" if lines else ""
            raise ParameterError(
                f"arm command failed with exit status {proc.returncode} on trial "
                f"{self.trials}{last}"
            )
        if not log_path.exists():
            raise ParameterError(f"arm command wrote no run log to {log_path}")
        log = read_run_log(log_path)
        check_log_matches(log, t, u, where=str(log_path))
        self.trials += 1
        return log


class StepArm:
    """An arm whose files are carried by hand, one trial per call of the command.

    Parameters
    ----------
    directory : str or os.PathLike
        The folder of the trials: trial ``K``'s taught data is
        ``trial-K/taught.csv``, its log ``trial-K/log.csv``.

    Notes
    -----
    Trial ``K``'s call returns the log the user put in ``trial-K/log.csv``
    (checked against the data sent); if there is none, it writes
    ``trial-K/taught.csv`` and raises :class:`StepPending`.  When the call
    replays a trial already sent, the data must be what was written then
    (the commissioning is deterministic in its logs): a changed file or
    configuration is refused.
    """

    def __init__(self, directory: str | os.PathLike[str]) -> None:
        self.directory = Path(directory)
        self.trials = 0

    def __call__(self, t: np.ndarray, u: np.ndarray) -> RunLog:
        """Return the trial's log from the folder, or write its taught data and stop.

        Parameters
        ----------
        t : ndarray, shape (n,)
            Time base [s].
        u : ndarray, shape (n, 3)
            Taught data [rad].

        Returns
        -------
        RunLog

        Raises
        ------
        StepPending
            When the trial's log is not there yet (its taught data written).
        RunLogError
            If the log is not the trial's, or the taught data written
            earlier for this trial is not the data of this replay.
        """
        from mk3s_control.fileio import atomic_write_text
        from mk3s_control.io.runlog import read_run_log

        t, u = _checked_input(t, u)
        k = self.trials
        folder = self.directory / f"trial-{k}"
        taught, log_path = folder / "taught.csv", folder / "log.csv"
        if log_path.exists():
            log = read_run_log(log_path)
            check_log_matches(log, t, u, where=str(log_path))
            self.trials += 1
            return log
        folder.mkdir(parents=True, exist_ok=True)
        atomic_write_text(taught, taught_csv(t, u))
        raise StepPending(k, taught, log_path)
