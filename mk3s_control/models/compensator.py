"""The Goto feedforward delay compensator, eq. (16), and its tracking system.

Convention: ``F(s) = +(a3 s^3 + a2 s^2 + a1 s + a0) / ((s - mu1)(s - mu2)(s - gamma))``
with the chapter's ``a0..a3`` and **no** leading minus, so ``F(0) = +1``
(the printed minus would invert the taught data; the derivation in
:func:`mk3s_control.models.symbolic.goto_derivation` settles it).  ``F`` is the
map from the realizable trajectory (joint reference) to the taught data
sent to the servo; ``T = G F`` is the compensated tracking system.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import control
import numpy as np
import scipy.signal
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.choices import COMPENSATOR_KINDS as COMPENSATORS
from mk3s_control.exceptions import ParameterError
from mk3s_control.params import CompensatorPoles, RobotParams

__all__ = [
    "GotoCoefficients",
    "compensate_plan",
    "goto_coefficients",
    "goto_compensator",
    "tracking_tf",
    "compensate",
    "residual_lag",
    "inverse_compensate",
    "interval_inverse_compensate",
    "zpetc_coefficients",
    "zpetc_compensate",
]

_METHODS = ("tustin", "zoh")


@dataclass(frozen=True)
class GotoCoefficients:
    """Numeric coefficients of eq. (16) and of ``T = G F``.

    Attributes
    ----------
    a0, a1, a2, a3 : float
        Numerator of ``F`` (``a3 s^3 + a2 s^2 + a1 s + a0``), units
        rad/s^3, rad/s^2, rad/s, 1 respectively.
    P, Q : float
        ``T(s) = (P s + Q) / D(s)``; ``Q = -mu1 mu2 gamma`` [rad^3/s^3],
        ``P`` [rad^2/s^2].
    den : tuple of 4 float
        ``D(s) = (s - mu1)(s - mu2)(s - gamma)``, highest power first.
    """

    a0: float
    a1: float
    a2: float
    a3: float
    P: float
    Q: float
    den: tuple

    @property
    def num(self) -> tuple:
        """Numerator of ``F``, highest power first: ``(a3, a2, a1, a0)``."""
        return (self.a3, self.a2, self.a1, self.a0)


def _check(kp, kv, mu1, mu2, gamma):
    """Validate the gains and poles of one joint's compensator (the public functions' entry)."""
    kp = v.positive_scalar("kp", kp)
    kv = v.positive_scalar("kv", kv)
    return kp, kv, CompensatorPoles(mu1, mu2, gamma)


def _coefficients(kp: float, kv: float, poles: CompensatorPoles) -> GotoCoefficients:
    """Eq. (16) for checked gains and poles (refuses a pole on a servo pole)."""
    plant = np.roots([1.0, kv, kp * kv])
    for name, p in (("mu1", poles.mu1), ("mu2", poles.mu2), ("gamma", poles.gamma)):
        if np.any(np.abs(plant - p) <= 1e-9 * np.abs(plant)):
            raise ParameterError(
                f"{name} = {p!r} coincides with a servo pole {plant.tolist()}: "
                "the compensator would cancel itself"
            )
    msum, mprod, g = poles.regulator_sum, poles.regulator_product, poles.gamma
    b = (kv + g) * msum + kv**2 + mprod + kv * g
    a0 = -mprod * g
    den = (1.0, -(msum + g), mprod + g * msum, -mprod * g)
    return GotoCoefficients(
        a0=a0,
        a1=b - mprod * g / kp,
        a2=b / kp - mprod * g / (kp * kv),
        a3=b / (kp * kv),
        P=b,
        Q=a0,
        den=den,
    )


def _discrete_goto(c: GotoCoefficients, dt, method, name, inputs="q", outputs="u"):
    """``F(s)`` of coefficients ``c``, or its discretisation for a checked ``dt`` and method."""
    sys = control.tf(list(c.num), list(c.den), inputs=inputs, outputs=outputs, name=name)
    if dt is None:
        return sys
    return control.sample_system(sys, dt, method=method, name=name)


@lru_cache(maxsize=256)
def _goto_filter(kp: float, kv: float, poles: CompensatorPoles, dt: float, method: str):
    """``(b, a)`` of the discretised ``F`` for checked arguments, read-only, cached.

    One ``control.sample_system`` per setting: a sweep or a refinement that
    compensates the same servo again reuses it.
    """
    fd = _discrete_goto(_coefficients(kp, kv, poles), dt, method, None)
    b = np.asarray(fd.num[0][0], dtype=float)
    a = np.asarray(fd.den[0][0], dtype=float)
    b.flags.writeable = False
    a.flags.writeable = False
    return b, a


def _method(method):
    if method not in _METHODS:
        raise ParameterError(f"method must be one of {_METHODS}, got {method!r}")
    return method


def goto_coefficients(
    kp: float, kv: float, mu1: complex = -60.0, mu2: complex = -60.0, gamma: float = -200.0
) -> GotoCoefficients:
    """Evaluate the coefficients of eq. (16) for one joint.

    Parameters
    ----------
    kp, kv : float
        Servo gains ``Kp``, ``Kv`` [1/s], > 0.
    mu1, mu2 : float or complex, default -60
        Regulator poles [rad/s]: negative reals or a stable conjugate pair.
    gamma : float, default -200
        Observer pole [rad/s], negative.

    Returns
    -------
    GotoCoefficients

    Raises
    ------
    ParameterError
        For non-positive gains, unstable poles, or a pole on a servo pole.

    Notes
    -----
    Eq. (16): with ``B = (Kv + gamma)(mu1 + mu2) + Kv^2 + mu1 mu2 + Kv gamma``,
    ``a0 = -mu1 mu2 gamma``, ``a1 = B - mu1 mu2 gamma / Kp``,
    ``a2 = B / Kp - mu1 mu2 gamma / (Kp Kv)``, ``a3 = B / (Kp Kv)``.
    Then ``P = B`` and ``Q = a0``, and the numerator of ``F`` is
    ``(s^2 + Kv s + Kp Kv)(P s + Q) / (Kp Kv)``.
    """
    return _coefficients(*_check(kp, kv, mu1, mu2, gamma))


def goto_compensator(
    kp: float,
    kv: float,
    mu1: complex = -60.0,
    mu2: complex = -60.0,
    gamma: float = -200.0,
    dt: float | None = None,
    *,
    method: str = "tustin",
    name: str = "F",
    inputs: str = "q",
    outputs: str = "u",
) -> control.TransferFunction:
    """Build the Goto feedforward delay compensator ``F(s)`` of eq. (16).

    Parameters
    ----------
    kp, kv : float
        Servo gains ``Kp``, ``Kv`` [1/s], > 0.
    mu1, mu2 : float or complex, default -60
        Regulator poles [rad/s].
    gamma : float, default -200
        Observer pole [rad/s].
    dt : float, optional
        Sample time [s].  ``None`` returns ``F(s)``; a positive value
        returns the discretisation by ``method``.
    method : {"tustin", "zoh"}, keyword-only, default "tustin"
        Discretisation (``control.sample_system``).  Tustin keeps the
        frequency response of ``F`` for a smooth, sampled trajectory
        (phase error ``O((w dt)^3)``); ZOH treats the samples as a
        staircase and adds about half a sample of delay.
    name : str, keyword-only, default "F"
        System name (python-control's plots and legends use it).
    inputs : str, keyword-only, default "q"
        Name of the input signal: the planned joint angle [rad].
    outputs : str, keyword-only, default "u"
        Name of the output signal: the taught data [rad].  Per-joint names
        such as ``inputs="q1", outputs="u1"`` connect it with
        ``control.interconnect``.

    Returns
    -------
    control.TransferFunction
        Biproper, DC gain 1; input ``q`` (the planned, realizable joint
        trajectory [rad]), output ``u`` (taught data [rad]).

    Raises
    ------
    ParameterError
        For bad gains, poles, ``dt`` or ``method``.

    Notes
    -----
    Eq. (16) without its leading minus (see
    :mod:`mk3s_control.models.symbolic` for the derivation and the sign).

    Examples
    --------
    >>> f = goto_compensator(15.0, 15.0, -60.0, -60.0, -200.0)
    >>> round(float(f.dcgain()), 12)
    1.0
    """
    c = goto_coefficients(kp, kv, mu1, mu2, gamma)
    if dt is not None:
        dt = v.sample_time("dt", dt)
        _method(method)
    return _discrete_goto(c, dt, method, name, inputs, outputs)


def tracking_tf(
    kp: float,
    kv: float,
    mu1: complex = -60.0,
    mu2: complex = -60.0,
    gamma: float = -200.0,
    *,
    name: str = "T",
    inputs: str = "q",
    outputs: str = "theta",
) -> control.TransferFunction:
    """Compensated tracking system ``T(s) = G(s) F(s)`` after cancellation.

    Parameters
    ----------
    kp, kv : float
        Servo gains [1/s].
    mu1, mu2 : float or complex
        Regulator poles [rad/s] (as :func:`goto_compensator`).
    gamma : float
        Observer pole [rad/s].
    name : str, keyword-only, default "T"
        System name.
    inputs : str, keyword-only, default "q"
        Name of the input: the planned joint angle [rad].
    outputs : str, keyword-only, default "theta"
        Name of the output: the servo's joint angle [rad].

    Returns
    -------
    control.TransferFunction
        ``(P s + Q) / ((s - mu1)(s - mu2)(s - gamma))`` from the plan ``q``
        to the servo's angle ``theta``; DC gain 1.

    Raises
    ------
    ParameterError
        For bad gains or poles.

    Notes
    -----
    Follows from eq. (4) and eq. (16): the numerator of ``F`` contains the
    servo's denominator ``s^2 + Kv s + Kp Kv`` exactly.  If the zero
    ``-Q/P`` happens to equal one of the poles (e.g. ``Kp = 5, Kv = 30,
    mu = (-25, -30), gamma = -100``), ``T`` is of second order after
    cancelling it; this function returns the uncancelled form.
    """
    c = goto_coefficients(kp, kv, mu1, mu2, gamma)
    return control.tf([c.P, c.Q], list(c.den), inputs=inputs, outputs=outputs, name=name)


def residual_lag(
    kp: float, kv: float, mu1: complex = -60.0, mu2: complex = -60.0, gamma: float = -200.0
) -> float:
    """Low-frequency delay of ``T = G F`` [s].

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
    float
        ``tau_T = (c1 - P) / Q = -Kv (mu1 + mu2 + gamma + Kv) / Q`` with
        ``c1 = mu1 mu2 + gamma (mu1 + mu2)``; negative means a lead.

    Raises
    ------
    ParameterError
        For bad gains or poles.

    Notes
    -----
    ``T(s) = 1 - tau_T s + O(s^2)``, so a ramp is followed ``tau_T`` late.
    The servo alone lags ``1/Kp`` (``G = 1 - s/Kp + O(s^2)``).
    """
    c = goto_coefficients(kp, kv, mu1, mu2, gamma)
    return (c.den[2] - c.P) / c.Q


def compensate(
    q: ArrayLike,
    dt: float,
    kp: ArrayLike,
    kv: ArrayLike,
    mu1: complex = -60.0,
    mu2: complex = -60.0,
    gamma: float = -200.0,
    *,
    method: str = "tustin",
    poles: CompensatorPoles | None = None,
) -> np.ndarray:
    """Apply the compensator to a sampled joint trajectory: taught data out.

    Parameters
    ----------
    q : array_like, shape (n,) or (n, 3)
        Realizable trajectory [rad], sampled every ``dt``; one column per
        joint.
    dt : float
        Sample time [s], > 0.
    kp, kv : float or array_like, shape (3,)
        Servo gains [1/s], per joint for a 2-D ``q``.
    mu1, mu2 : float or complex
        Regulator poles [rad/s], the same for every joint.
    gamma : float
        Observer pole [rad/s].
    method : {"tustin", "zoh"}, keyword-only
        Discretisation of ``F`` (see :func:`goto_compensator`).
    poles : CompensatorPoles, keyword-only, optional
        The poles as one validated object, used instead of ``mu1, mu2,
        gamma`` when given.

    Returns
    -------
    ndarray, shape like ``q``
        Taught data ``u`` [rad].

    Raises
    ------
    ParameterError
        For a non-finite, complex or boolean ``q``, a bad shape, gains,
        poles, ``dt`` or ``method``, or a ``q`` so large that the taught
        data overflows float64.

    Notes
    -----
    The discrete ``F`` starts in the steady state of a constant input
    ``q[0]`` (``scipy.signal.lfilter_zi``), so a trajectory that starts at
    rest produces no start-up transient: ``u = q`` while ``q`` is constant.
    Eq. (16).
    """
    q = _joint_columns("q", q)
    dt = v.sample_time("dt", dt)
    cols = q.reshape(q.shape[0], -1)
    m = cols.shape[1]
    kp_v, kv_v = _per_joint("kp", kp, m), _per_joint("kv", kv, m)
    if poles is None:
        poles = CompensatorPoles(mu1, mu2, gamma)
    elif not isinstance(poles, CompensatorPoles):
        raise ParameterError(f"poles must be a CompensatorPoles, got {type(poles).__name__}")
    _method(method)
    return _goto(q, dt, kp_v, kv_v, poles, method)


def _goto(q: np.ndarray, dt: float, kp_v, kv_v, poles: CompensatorPoles, method: str):
    cols = q.reshape(q.shape[0], -1)
    out = np.empty_like(cols)
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is refused just below
        for j in range(cols.shape[1]):
            b, a = _goto_filter(float(kp_v[j]), float(kv_v[j]), poles, dt, method)
            zi = scipy.signal.lfilter_zi(b, a) * cols[0, j]
            out[:, j], _ = scipy.signal.lfilter(b, a, cols[:, j], zi=zi)
    return _finite_output("q", cols, out).reshape(q.shape)


def _joint_columns(name: str, arr: ArrayLike) -> np.ndarray:
    arr = v.finite_array(name, arr)
    if arr.ndim not in (1, 2) or (arr.ndim == 2 and arr.shape[1] != 3) or arr.shape[0] < 1:
        raise ParameterError(f"{name} must have shape (n,) or (n, 3) with n >= 1, got {arr.shape}")
    return arr


def _finite_output(name: str, q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Return the taught data ``out``, refusing it when it overflowed float64 (NaN or inf)."""
    if not np.isfinite(out).all():
        raise ParameterError(
            f"{name} is too large for the compensator: its taught data overflows float64 "
            f"(max |{name}| = {np.abs(q).max():.3g} rad)"
        )
    return out


def _per_joint(name: str, value: ArrayLike, m: int) -> np.ndarray:
    return (
        v.positive_vector(name, value, m) if m > 1 else np.array([v.positive_scalar(name, value)])
    )


def inverse_compensate(
    q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, kp: ArrayLike, kv: ArrayLike
) -> np.ndarray:
    """Taught data from the exact inverse of the eq. (4) servo: ``u = q + qd/Kp + qdd/(Kp Kv)``.

    Parameters
    ----------
    q, qd, qdd : array_like, shape (n,) or (n, 3)
        Planned joint positions [rad], velocities [rad/s] and accelerations
        [rad/s^2] (the planner's own derivatives, not differences).
    kp, kv : float or array_like, shape (3,)
        Servo gains of the model [1/s].

    Returns
    -------
    ndarray, shape like ``q``
        Taught data ``u`` [rad].

    Raises
    ------
    ParameterError
        For mismatched shapes, non-finite data or non-positive gains.

    Notes
    -----
    From eq. (4) in its linear region, ``thetadd = Kv (Kp (u - theta) - thetad)``:
    with ``theta = q`` this is solved by the ``u`` above, so the nominal
    servo follows the plan exactly (in continuous time) and its demanded
    acceleration is the planned one, with no overshoot.
    """
    q = _joint_columns("q", q)
    qd = _joint_columns("qd", qd)
    qdd = _joint_columns("qdd", qdd)
    if not (q.shape == qd.shape == qdd.shape):
        raise ParameterError(
            f"q, qd, qdd must have one shape, got {q.shape}, {qd.shape}, {qdd.shape}"
        )
    m = 1 if q.ndim == 1 else 3
    kp_v, kv_v = _per_joint("kp", kp, m), _per_joint("kv", kv, m)
    if q.ndim == 1:
        kp_v, kv_v = kp_v[0], kv_v[0]
    return q + qd / kp_v + qdd / (kp_v * kv_v)


def interval_inverse_compensate(
    q: ArrayLike, qd: ArrayLike, dt: float, kp: ArrayLike, kv: ArrayLike
) -> np.ndarray:
    """Taught data from the servo's inverse averaged over each held sample.

    Parameters
    ----------
    q, qd : array_like, shape (n,) or (n, 3)
        Planned joint positions [rad] and velocities [rad/s] at the samples
        ``t_k = k dt`` (the planner's own velocities; ``qd`` must be
        continuous, as the planners' are).
    dt : float
        Sample time [s], > 0.
    kp, kv : float or array_like, shape (3,)
        Servo gains of the model [1/s].

    Returns
    -------
    ndarray, shape like ``q``
        Taught data ``u`` [rad]; ``u_k`` is held over ``[t_k, t_k+1]``; the
        last sample, with nothing after it, is ``q[-1]`` (the arm held at rest
        there).

    Raises
    ------
    ParameterError
        For mismatched shapes, non-finite data, non-positive gains or ``dt``.

    Notes
    -----
    ``u_k`` is the mean over the held sample of the continuous inverse
    ``q + qd/Kp + qdd/(Kp Kv)`` of eq. (4) (:func:`inverse_compensate`),
    computed exactly from the samples: the mean of ``qdd`` is
    ``(qd_k+1 - qd_k) / dt``, of ``qd`` ``(q_k+1 - q_k) / dt``, and of ``q``
    ``(q_k + q_k+1)/2 - (qd_k+1 - qd_k) dt / 12`` (exact for ``q`` cubic in
    the sample).  Held, it makes the servo's velocity change over each
    sample, ``Kv Kp int (u_k - u(t)) dt + int qdd dt``, equal the plan's to
    first order, also where the plan's acceleration switches inside a
    sample; the point samples ``u(t_k)`` hold the old acceleration for the
    rest of such a sample, which lifts the speed above the plan's after
    every switch.
    """
    q = _joint_columns("q", q)
    qd = _joint_columns("qd", qd)
    if q.shape != qd.shape:
        raise ParameterError(f"q and qd must have one shape, got {q.shape} and {qd.shape}")
    dt = v.sample_time("dt", dt)
    m = 1 if q.ndim == 1 else 3
    kp_v, kv_v = _per_joint("kp", kp, m), _per_joint("kv", kv, m)
    if q.ndim == 1:
        kp_v, kv_v = kp_v[0], kv_v[0]
    return _interval_inverse(q, qd, dt, kp_v, kv_v)


def _interval_inverse(q: np.ndarray, qd: np.ndarray, dt: float, kp_v, kv_v) -> np.ndarray:
    q_next = np.concatenate([q[1:], q[-1:]])
    qd_next = np.concatenate([qd[1:], qd[-1:]])
    mean_q = 0.5 * (q + q_next) - (qd_next - qd) * (dt / 12.0)
    mean_qd = (q_next - q) / dt
    mean_qdd = (qd_next - qd) / dt
    return mean_q + mean_qd / kp_v + mean_qdd / (kp_v * kv_v)


def zpetc_coefficients(kp: float, kv: float, dt: float) -> np.ndarray:
    """Taps of Tomizuka's zero phase error tracking controller for the ZOH servo.

    Parameters
    ----------
    kp, kv : float
        Servo gains [1/s].
    dt : float
        Sample time [s].

    Returns
    -------
    ndarray, shape (4,)
        ``c`` with ``u(k) = c0 r(k+2) + c1 r(k+1) + c2 r(k) + c3 r(k-1)``.

    Raises
    ------
    ParameterError
        For non-positive gains or sample time.

    Notes
    -----
    The ZOH servo (:func:`~mk3s_control.models.servo.servo_tf` with ``dt``) is
    ``G(z) = z^-1 b1 (1 + beta z^-1) / A(z^-1)`` with ``beta = b2/b1``; its
    sampling zero ``-beta`` lies near -1 and cannot be cancelled.  ZPETC
    (Tomizuka 1987) inverts ``A`` and ``b1``, replaces the uncancellable
    factor by its reverse ``beta + z^-1`` and normalises the DC gain:
    ``u(k) = A(z^-1) (beta + z^-1) r(k + 2) / (b1 (1 + beta)^2)``.  Then
    ``G F = (1 + beta^2 + 2 beta cos wT) / (1 + beta)^2``: real (zero phase)
    at every frequency, 1 at DC.
    """
    return _zpetc_taps(kp, kv, v.sample_time("dt", dt))


def _zpetc_taps(kp, kv, dt) -> np.ndarray:
    from mk3s_control.models.servo import joint_zoh

    # the ZOH servo (b1 z + b2) / (z^2 + a1 z + a2) from its state step x+ = phi x + gam u,
    # output theta = x[0]: den = det(zI - phi), num = [1, 0] adj(zI - phi) gam
    phi, gam = joint_zoh(kp, kv, dt)
    a1 = -(phi[0, 0] + phi[1, 1])
    a2 = phi[0, 0] * phi[1, 1] - phi[0, 1] * phi[1, 0]
    b1 = gam[0]
    b2 = phi[0, 1] * gam[1] - phi[1, 1] * gam[0]
    beta = b2 / b1
    scale = b1 * (1.0 + beta) ** 2
    return np.array([beta, 1.0 + a1 * beta, a1 + a2 * beta, a2]) / scale


def zpetc_compensate(q: ArrayLike, dt: float, kp: ArrayLike, kv: ArrayLike) -> np.ndarray:
    """Taught data from the ZPETC of :func:`zpetc_coefficients` (two samples of preview).

    Parameters
    ----------
    q : array_like, shape (n,) or (n, 3)
        Planned joint trajectory [rad], sampled every ``dt``.
    dt : float
        Sample time [s].
    kp, kv : float or array_like, shape (3,)
        Servo gains of the model [1/s].

    Returns
    -------
    ndarray, shape like ``q``
        Taught data ``u`` [rad].

    Raises
    ------
    ParameterError
        For bad shapes, data, gains or sample time.

    Notes
    -----
    The filter is non-causal (it reads ``r(k+1)`` and ``r(k+2)``), which an
    offline planner can afford.  Before the first sample the trajectory is
    taken at rest at ``q[0]``, after the last at rest at ``q[-1]``, so a
    trajectory at rest gives ``u = q``.
    """
    q = _joint_columns("q", q)
    dt = v.sample_time("dt", dt)
    cols = q.reshape(q.shape[0], -1)
    m = cols.shape[1]
    kp_v, kv_v = _per_joint("kp", kp, m), _per_joint("kv", kv, m)
    return _zpetc(q, dt, kp_v, kv_v)


def _zpetc(q: np.ndarray, dt: float, kp_v, kv_v) -> np.ndarray:
    cols = q.reshape(q.shape[0], -1)
    out = np.empty_like(cols)
    for j in range(cols.shape[1]):
        c = _zpetc_taps(kp_v[j], kv_v[j], dt)
        r = np.concatenate([[cols[0, j]], cols[:, j], [cols[-1, j]] * 2])  # r(-1) .. r(n+1)
        # u(k) = c0 r(k+2) + c1 r(k+1) + c2 r(k) + c3 r(k-1); r(k) sits at index k + 1
        out[:, j] = c[0] * r[3:] + c[1] * r[2:-1] + c[2] * r[1:-2] + c[3] * r[:-3]
    return out.reshape(q.shape)


def compensate_plan(
    q: np.ndarray,
    qd: np.ndarray,
    dt: float,
    robot: RobotParams,
    kind: str,
    poles: CompensatorPoles,
) -> np.ndarray:
    """Taught data of a compensator for a validated plan (the closed loop's entry; no checks).

    Parameters
    ----------
    q, qd : ndarray, shape (n, 3)
        The plan's joint angles [rad] and velocities [rad/s], sampled every
        ``dt``: a :class:`~mk3s_control.trajectory.Trajectory`'s arrays
        (validated when it was built), possibly extended at rest.
    dt : float
        Its sample time [s].
    robot : RobotParams
        The servo model (validated): gains ``Kp, Kv`` per joint.
    kind : {"goto", "none", "inverse", "zpetc"}
        The compensator (a validated ``[compensator] kind``).
    poles : CompensatorPoles
        Goto's poles (validated).

    Returns
    -------
    ndarray, shape (n, 3)
        Taught data ``u`` [rad], before any shift for an input delay.

    Raises
    ------
    ParameterError
        For a ``kind`` outside :data:`~mk3s_control.choices.COMPENSATORS`,
        or taught data that overflow float64.

    Notes
    -----
    The same computations as :func:`compensate` (eq. 16),
    :func:`interval_inverse_compensate` and :func:`zpetc_compensate`, which
    check raw arguments and then call the same code; the inputs here were
    checked where they were made, so they are not checked again.
    """
    kp, kv = np.asarray(robot.position_gain), np.asarray(robot.velocity_gain)
    if kind == "none":
        return np.array(q, dtype=float, copy=True)
    if kind == "inverse":
        return _interval_inverse(q, qd, dt, kp, kv)
    if kind == "zpetc":
        return _zpetc(q, dt, kp, kv)
    if kind == "goto":
        return _goto(q, dt, kp, kv, poles, "tustin")
    raise ParameterError(f"kind must be one of {COMPENSATORS}, got {kind!r}")
