"""A coupled rigid-body test arm: the MK-3s geometry in pinocchio, with an industrial drive.

The toolbox plans for eq. (4), three decoupled servos.  A real arm is a
coupled rigid body: each joint's inertia depends on the pose, gravity pulls,
the joints push on each other.  :class:`RigidArm` is such an arm, as an arm
callable ``arm(t, u) -> RunLog`` (the interface of
:mod:`mk3s_control.realarm.arms`), for tests, notebook 05 and the
commissioning benchmark.

**Dynamics**: ``M(q) qdd + C(q, qd) qd + g(q) = tau - f(qd)``, from pinocchio (the ``pin``
package, the ``rigid`` extra) with the URDF shipped in
``mk3s_control/realarm/data/mk3s.urdf`` (eq. 1's geometry; masses and
inertias of our own), a payload (a point mass at the tool flange) and the
reflected rotor inertia ``J_r`` (pinocchio's ``armature``) on the diagonal
of ``M``, which it dominates, as behind a gear of ratio ~1000.

Drive (an industrial servo amplifier, per joint ``j``)::

    tau_j = clip(J_j Kv_j (Kp_j (u_j(t - d t_s) - q_j) - qd_j), +-J_j a_j) + (1 + e_j) g_j(q)

* ``J_j`` is the drive's inertia: ``M_jj`` at a reference pose with the
  nominal payload (:data:`REFERENCE_POSE`, :data:`NOMINAL_PAYLOAD`).  For
  that payload, at that pose, with the others still, the drive *is* eq. (4)
  with the data-sheet limit ``a_j``.
* The feedback torque is clipped at ``J_j a_j``: the torque that gives the
  data-sheet acceleration.  The gravity feed-forward ``(1 + e_j) g_j`` is
  off by ``e_j`` (10-20 %); the error ``e_j g_j`` takes its share of the
  torque, so in the worst direction the joint has less than ``a_j``.
* ``d`` samples of input delay (default 1); the drive's loop runs at the
  sub-step rate (sample-and-hold of its torque), the taught data is held
  over each sample.
* Friction ``f_j = c_j tanh(qd_j / w) + b_j qd_j`` [N m].
* The encoder samples ``q`` at each sample, quantised with noise.

Integration: RK4 with the torque held over each of ``substeps`` sub-steps a
sample (pinocchio's ABA for ``qdd``).  pinocchio is imported on first use;
without it the arm raises :class:`~mk3s_control.exceptions.ParameterError`
in one line.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

import numpy as np

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError
from mk3s_control.io.runlog import RunLog
from mk3s_control.params import RobotParams

__all__ = [
    "GRAVITY",
    "NOMINAL_PAYLOAD",
    "REFERENCE_POSE",
    "RigidArm",
    "RigidRun",
    "load_model",
    "random_rigid_arm",
    "rigid_arm",
]

#: Pose [rad] at which the drive's inertia ``J_j = M_jj`` is taken.
REFERENCE_POSE = (0.0, 0.1, 1.5)
#: Payload [kg] the drive is tuned for (the light one).
NOMINAL_PAYLOAD = 0.5
#: Standard gravity [m/s^2], along -z.
GRAVITY = 9.81
#: Reflected rotor inertia per joint [kg m^2] (rotor ~6e-6 kg m^2 behind a 1000:1 gear).
ARMATURE = (6.0, 8.0, 6.0)
#: Regularisation speed of the Coulomb friction [rad/s].
FRICTION_SPEED = 0.01


def _pinocchio() -> Any:
    try:
        import pinocchio
    except ImportError:
        raise ParameterError(
            "the rigid-body arm needs pinocchio: pip install 'mk3s_control[rigid]' (package pin)"
        ) from None
    return pinocchio


@functools.cache
def _urdf_text() -> str:
    return resources.files("mk3s_control.realarm").joinpath("data/mk3s.urdf").read_text()


@functools.cache
def load_model(payload: float = NOMINAL_PAYLOAD, armature: tuple = ARMATURE) -> Any:
    """Return the pinocchio model of the MK-3s with a payload and rotor inertia.

    Parameters
    ----------
    payload : float, default NOMINAL_PAYLOAD
        Point mass at the tool flange [kg], ``>= 0``.
    armature : tuple of 3 float, default ARMATURE
        Reflected rotor inertia per joint [kg m^2], added to ``M``'s diagonal.

    Returns
    -------
    pinocchio.Model
        Gravity ``(0, 0, -GRAVITY)``; joints 1-3 are eq. (1)'s ``theta``.
        Shared (cached): do not modify it.

    Raises
    ------
    ParameterError
        Without pinocchio, or for a negative payload or armature.

    Notes
    -----
    The geometry of eq. (1): ``L1 = 0.10``, ``L2 = L3 = 0.25`` m.
    """
    pin = _pinocchio()
    if not payload >= 0 or len(armature) != 3 or min(armature) < 0:
        raise ParameterError(f"payload and armature must be >= 0, got {payload!r}, {armature!r}")
    model = pin.buildModelFromXML(_urdf_text())
    model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
    if payload > 0:
        tool = model.frames[model.getFrameId("tool")]
        mass = pin.Inertia.FromSphere(float(payload), 1e-3)
        model.appendBodyToJoint(tool.parentJoint, mass, tool.placement)
    model.armature = np.asarray(armature, dtype=float)
    return model


@dataclass(frozen=True, eq=False)
class RigidRun:
    """One run of the rigid arm, with what only a simulation knows.

    Attributes
    ----------
    log : RunLog
        What the arm returns: ``t``, ``u`` and the measured angles.
    theta, thetad : ndarray, shape (n, 3)
        True joint angles [rad] and velocities [rad/s] at the samples.
    torque : ndarray, shape (n, 3)
        Drive torque at the samples [N m].
    saturated : ndarray of bool, shape (n, 3)
        Where the feedback torque was clipped during the sample.
    """

    log: RunLog
    theta: np.ndarray
    thetad: np.ndarray
    torque: np.ndarray
    saturated: np.ndarray


@dataclass(frozen=True)
class RigidArm:
    """The MK-3s as a coupled rigid body behind industrial drives, as an arm callable.

    Parameters
    ----------
    robot : RobotParams, default RobotParams()
        The drives' tuning: ``position_gain``, ``velocity_gain``, the
        data-sheet ``max_joint_accel`` (the clip) and ``input_delay``.
    payload : float, default NOMINAL_PAYLOAD
        Point mass at the tool flange [kg].
    gravity_error : tuple of 3 float, default (0, 0.12, -0.18)
        Relative error ``e_j`` of the drive's gravity feed-forward.
    coulomb : tuple of 3 float, default (0.06, 0.08, 0.06)
        Coulomb friction torque [N m] (1-2 % of the clip).
    viscous : tuple of 3 float, default (0.05, 0.05, 0.05)
        Viscous friction [N m s/rad].
    quantization : float, default 2 pi / 2^20
        Encoder step [rad].
    noise_std : float, default 3e-6
        Encoder noise [rad].
    seed : int, default 0
        Seed of the noise.
    substeps : int, default 4
        Drive-loop steps (RK4) per sample.

    Raises
    ------
    ParameterError
        For a bad argument (checked when the arm is built).

    Notes
    -----
    The drive of the module docstring; with ``gravity_error`` zero, no
    friction, the nominal payload and the arm at :data:`REFERENCE_POSE`
    with joints 1-2 locked, joint 3 is eq. (4).
    """

    robot: RobotParams = field(default_factory=lambda: RobotParams(input_delay=(1, 1, 1)))
    payload: float = NOMINAL_PAYLOAD
    gravity_error: tuple = (0.0, 0.12, -0.18)
    coulomb: tuple = (0.06, 0.08, 0.06)
    viscous: tuple = (0.05, 0.05, 0.05)
    quantization: float = 2 * math.pi / 2**20
    noise_std: float = 3e-6
    seed: int = 0
    substeps: int = 4

    def __post_init__(self) -> None:
        if not isinstance(self.robot, RobotParams):
            raise ParameterError(f"robot must be a RobotParams, got {type(self.robot).__name__}")
        for name in ("gravity_error", "coulomb", "viscous"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (3,) or not np.isfinite(arr).all():
                raise ParameterError(f"{name} must be 3 finite numbers, got {getattr(self, name)}")
            if name != "gravity_error" and (arr < 0).any():
                raise ParameterError(f"{name} must be >= 0, got {arr.tolist()}")
            object.__setattr__(self, name, tuple(float(x) for x in arr))
        for name in ("payload", "quantization", "noise_std"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ParameterError(f"{name} must be a finite number >= 0, got {value!r}")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ParameterError(f"substeps must be an integer >= 1, got {self.substeps!r}")

    # -- the drive -----------------------------------------------------------------------
    @property
    def drive_inertia(self) -> np.ndarray:
        """The drive's inertia ``J_j`` [kg m^2]: ``M_jj`` at the reference pose, nominal payload.

        Returns
        -------
        ndarray, shape (3,)
        """
        return _drive_inertia()

    @property
    def torque_limit(self) -> np.ndarray:
        """The clip of the feedback torque, ``J_j a_j`` [N m] (the data-sheet acceleration).

        Returns
        -------
        ndarray, shape (3,)
        """
        return self.drive_inertia * np.asarray(self.robot.max_joint_accel, float)

    def __call__(self, t: np.ndarray, u: np.ndarray) -> RunLog:
        """Run taught data from rest at its first row and return the run log.

        Parameters
        ----------
        t : ndarray, shape (n,)
            Time base [s], evenly spaced at the sample time.
        u : ndarray, shape (n, 3)
            Taught data [rad].

        Returns
        -------
        RunLog

        Raises
        ------
        ParameterError
            For a bad time base or data, or without pinocchio.

        Notes
        -----
        The model of the module docstring; see :meth:`run` for the truth.
        """
        return self.run(t, u).log

    def run(self, t: np.ndarray, u: np.ndarray) -> RigidRun:
        """Run taught data and return the log with the true states and torques.

        Parameters
        ----------
        t : ndarray, shape (n,)
            Time base [s], evenly spaced.
        u : ndarray, shape (n, 3)
            Taught data [rad].

        Returns
        -------
        RigidRun

        Raises
        ------
        ParameterError
            For a bad time base or data, or without pinocchio.

        Notes
        -----
        ``M(q) qdd + C qd + g = tau - f``, the drive of the module docstring.
        """
        t = v.finite_array("t", t)
        u = v.finite_array("u", u)
        if t.ndim != 1 or t.shape[0] < 2 or u.shape != (t.shape[0], 3):
            raise ParameterError(f"t (n,) and u (n, 3) do not match: {t.shape}, {u.shape}")
        dt = float(t[1] - t[0])
        if not dt > 0:
            raise ParameterError(f"t must increase, got a step of {dt!r} s")
        return self._simulate(t, u, dt)

    def _simulate(self, t, u, dt) -> RigidRun:
        pin = _pinocchio()
        model = load_model(float(self.payload))
        data = model.createData()
        n = u.shape[0]
        delay = np.asarray(self.robot.input_delay, int)
        ud = np.empty_like(u)
        for j in range(3):
            d = int(delay[j])
            ud[:, j] = np.concatenate([np.full(d, u[0, j]), u[: n - d, j]]) if d else u[:, j]
        jd = self.drive_inertia
        kp, kv = np.asarray(self.robot.position_gain), np.asarray(self.robot.velocity_gain)
        clip = self.torque_limit
        ff = 1.0 + np.asarray(self.gravity_error)
        c, b = np.asarray(self.coulomb), np.asarray(self.viscous)
        h = dt / self.substeps
        aba, grav = pin.aba, pin.computeGeneralizedGravity

        def accel(q, w, tau):
            return aba(model, data, q, w, tau - c * np.tanh(w / FRICTION_SPEED) - b * w)

        q, w = u[0].astype(float).copy(), np.zeros(3)
        # at rest at u[0]: the drive holds the arm against gravity with its own (wrong) model;
        # start from the static equilibrium it settles to, not from u[0] itself
        q = self._settle(q, ud[0], jd, kp, kv, clip, ff, grav, model, data)
        theta, thetad, torque = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
        sat = np.zeros((n, 3), bool)
        for k in range(n):
            theta[k], thetad[k] = q, w
            target = ud[k]
            for s in range(self.substeps):
                fb = jd * kv * (kp * (target - q) - w)
                over = np.abs(fb) > clip
                if over.any():
                    sat[k] |= over
                    fb = np.clip(fb, -clip, clip)
                tau = fb + ff * grav(model, data, q)
                if s == 0:
                    torque[k] = tau
                k1v = accel(q, w, tau)
                k2q, k2v = w + 0.5 * h * k1v, accel(q + 0.5 * h * w, w + 0.5 * h * k1v, tau)
                k3q = w + 0.5 * h * k2v
                k3v = accel(q + 0.5 * h * k2q, k3q, tau)
                k4q = w + h * k3v
                k4v = accel(q + h * k3q, k4q, tau)
                q = q + h / 6.0 * (w + 2 * k2q + 2 * k3q + k4q)
                w = w + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        rng = np.random.default_rng(self.seed)
        meas = theta + rng.standard_normal(theta.shape) * self.noise_std
        if self.quantization > 0:
            meas = np.round(meas / self.quantization) * self.quantization
        return RigidRun(RunLog(t, u, meas), theta, thetad, torque, sat)

    @staticmethod
    def _settle(q, target, jd, kp, kv, clip, ff, grav, model, data):
        """Return the equilibrium ``J Kv Kp (target - q) = (1 - ff) g(q)`` (the sag at rest)."""
        k = jd * kv * kp
        for _ in range(50):
            g = grav(model, data, q)
            new = target - (1.0 - ff) * g / k
            if np.max(np.abs(new - q)) < 1e-14:
                break
            q = new
        return q

    def available_accel(self, run: RigidRun) -> np.ndarray:
        """Return the acceleration each joint would have at full drive, per direction, along a run.

        Parameters
        ----------
        run : RigidRun
            A run of this arm (:meth:`run`).

        Returns
        -------
        ndarray, shape (n, 3, 2)
            ``[k, j, 0]``: ``qdd_j`` with joint ``j``'s feedback torque at
            ``+J_j a_j``, ``[k, j, 1]``: ``-qdd_j`` with it at ``-J_j a_j``,
            the other joints' torques as they were, at the state of sample
            ``k`` [rad/s^2].

        Raises
        ------
        ParameterError
            Without pinocchio.

        Notes
        -----
        The true limit the acceleration estimate
        (:mod:`mk3s_control.realarm.capability`) is held against.
        """
        pin = _pinocchio()
        model = load_model(float(self.payload))
        data = model.createData()
        clip, ff = self.torque_limit, 1.0 + np.asarray(self.gravity_error)
        c, b = np.asarray(self.coulomb), np.asarray(self.viscous)
        n = run.theta.shape[0]
        out = np.empty((n, 3, 2))
        for k in range(n):
            q, w = run.theta[k], run.thetad[k]
            g = pin.computeGeneralizedGravity(model, data, q)
            fric = c * np.tanh(w / FRICTION_SPEED) + b * w
            for j in range(3):
                for side, sign in enumerate((1.0, -1.0)):
                    tau = run.torque[k].copy()
                    tau[j] = sign * clip[j] + ff[j] * g[j]
                    out[k, j, side] = sign * pin.aba(model, data, q, w, tau - fric)[j]
        return out


@functools.cache
def _drive_inertia() -> np.ndarray:
    pin = _pinocchio()
    model = load_model(NOMINAL_PAYLOAD)
    m = pin.crba(model, model.createData(), np.asarray(REFERENCE_POSE, float))
    return np.array(np.diag(m), dtype=float)


def rigid_arm(payload: str | float = "light", *, seed: int = 0, **kwargs: Any) -> RigidArm:
    """Return a rigid-body test arm with a light (0.5 kg) or heavy (2 kg) payload.

    Parameters
    ----------
    payload : {"light", "heavy"} or float, default "light"
        The payload, or its mass [kg].
    seed : int, keyword-only, default 0
        Seed of the encoder noise.
    **kwargs
        Further fields of :class:`RigidArm`.

    Returns
    -------
    RigidArm

    Raises
    ------
    ParameterError
        For an unknown payload name or a bad field.

    Notes
    -----
    The drives are the data sheet's (:class:`~mk3s_control.params.RobotParams`)
    with one sample of input delay.
    """
    masses = {"light": NOMINAL_PAYLOAD, "heavy": 2.0}
    if isinstance(payload, str):
        if payload not in masses:
            raise ParameterError(f"payload must be 'light', 'heavy' or a mass, got {payload!r}")
        payload = masses[payload]
    return RigidArm(payload=float(payload), seed=seed, **kwargs)


def random_rigid_arm(seed: int, base: RobotParams | None = None) -> RigidArm:
    """Draw a held-out rigid-body arm: payload, gravity feed-forward error, friction.

    Parameters
    ----------
    seed : int
        Seed of the draw and of the encoder noise.
    base : RobotParams, optional
        The drives' tuning (data sheet); default ``RobotParams()`` with one
        sample of input delay.

    Returns
    -------
    RigidArm
        Payload uniform in 0.2-2.5 kg; gravity feed-forward errors of 10-20 %
        with random signs on joints 2 and 3; Coulomb friction 1-2 % and
        viscous friction 0.5-1 % of the clip (per rad/s).

    Raises
    ------
    ParameterError
        For a bad base.

    Notes
    -----
    The arm of the module docstring (pinocchio's dynamics, eq. (4)'s drive).
    """
    base = RobotParams(input_delay=(1, 1, 1)) if base is None else base
    rng = np.random.default_rng(seed)
    clip = _drive_inertia() * np.asarray(base.max_joint_accel, float)
    err = rng.uniform(0.1, 0.2, 3) * rng.choice([-1.0, 1.0], 3)
    err[0] = 0.0  # joint 1 turns about the vertical: no gravity to feed forward
    return RigidArm(
        robot=base,
        payload=float(rng.uniform(0.2, 2.5)),
        gravity_error=tuple(err),
        coulomb=tuple(clip * rng.uniform(0.01, 0.02, 3)),
        viscous=tuple(clip * rng.uniform(0.005, 0.01, 3)),
        seed=int(seed),
    )
