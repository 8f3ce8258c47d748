"""The python-control reference engine of the saturating servos, and its delay line.

:func:`reference_engine` is ``engine="control"`` of
:func:`~mk3s_control.closedloop.simulate.simulate_servos`: eq. (4) as a
python-control nonlinear IO system, sampled with a zero-order hold and run
by ``control.input_output_response``, with :func:`delay_line` in series for
an input delay.  The fast engine of :mod:`~mk3s_control.closedloop.simulate`
is held against it by the tests.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v

if TYPE_CHECKING:
    import control

__all__ = ["delay_line", "reference_engine"]


def delay_line(input_delay: ArrayLike, dt: float) -> control.StateSpace:
    """Build a discrete delay of whole samples per channel as a python-control system.

    Parameters
    ----------
    input_delay : int or array_like of int, shape (3,)
        Delay ``d_j`` per channel [samples], ``>= 0``.
    dt : float
        Sample time [s], > 0.

    Returns
    -------
    control.StateSpace
        Discrete time ``dt``, inputs ``u1..u3``, outputs ``ud1..ud3``
        with ``ud_j[k] = u_j[k - d_j]``: a shift register of ``d_j``
        states ``u_j.delay1..d`` per channel (a direct feedthrough for
        ``d_j = 0``).  Started with every state at ``u_j[0]``, it gives
        the convention ``u[i < 0] = u[0]`` of
        :func:`~mk3s_control.closedloop.simulate.simulate_servos`.

    Raises
    ------
    ParameterError
        For a delay that is not whole samples ``>= 0`` or a bad ``dt``.

    Notes
    -----
    ``z^-d_j`` per channel; not part of eq. (4).
    """
    delay = v.delay_vector("input_delay", input_delay, 3)
    return _line(delay, v.sample_time("dt", dt))


def _line(delay, dt: float) -> control.StateSpace:
    """Build the delay line for checked delays and sample time."""
    import control

    n = sum(delay)
    a, b = np.zeros((n, n)), np.zeros((n, 3))
    c, d = np.zeros((3, n)), np.zeros((3, 3))
    states, i = [], 0
    for j, dj in enumerate(delay):
        if dj == 0:
            d[j, j] = 1.0
            continue
        b[i, j] = 1.0
        for m in range(1, dj):
            a[i + m, i + m - 1] = 1.0
        c[j, i + dj - 1] = 1.0
        states += [f"u{j + 1}.delay{m + 1}" for m in range(dj)]
        i += dj
    return control.ss(
        a,
        b,
        c,
        d,
        dt,
        inputs=["u1", "u2", "u3"],
        outputs=["ud1", "ud2", "ud3"],
        states=states or None,
        name="input_delay",
    )


def reference_engine(
    u: np.ndarray,
    dt: float,
    kp: np.ndarray,
    kv: np.ndarray,
    amax: np.ndarray,
    x0: np.ndarray,
    delay: Sequence[int] = (0, 0, 0),
    prior: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Run the python-control reference of the saturating servos on checked arguments.

    Parameters
    ----------
    u : ndarray, shape (n, 3)
        Taught data [rad], held over each sample.
    dt : float
        Sample time [s].
    kp, kv, amax : ndarray, shape (3,)
        Gains [1/s] and acceleration limits [rad/s^2] per joint.
    x0 : ndarray, shape (3, 2)
        ``(theta, thetad)`` per joint at ``t = 0``.
    delay : sequence of 3 int, default (0, 0, 0)
        Input delay per joint [samples], a :func:`delay_line` in series.
    prior : ndarray, shape (3,), optional
        The data before the first sample (default ``u[0]``).

    Returns
    -------
    theta, thetad : ndarray, shape (n, 3)
        At the samples [rad, rad/s].

    Notes
    -----
    Eq. (4) as :func:`~mk3s_control.models.servo.arm_servo_nlsys`, sampled
    by :func:`~mk3s_control.models.servo.sample_nlsys` and run by
    ``control.input_output_response``: the ``engine="control"`` of
    :func:`~mk3s_control.closedloop.simulate.simulate_servos`, which checks
    the arguments.
    """
    import control

    from mk3s_control.models.servo import arm_servo_nlsys, sample_nlsys

    t = np.arange(u.shape[0]) * dt
    sys = sample_nlsys(arm_servo_nlsys(kp, kv, amax), dt)
    # states are ordered joint1_theta, joint1_omega, joint2_theta, ...
    x_init = x0.reshape(-1)
    if any(delay):
        line = _line(delay, dt)
        sys = control.interconnect(
            [line, sys],
            connections=[[f"arm_servo$sampled.u{j}", f"input_delay.ud{j}"] for j in (1, 2, 3)],
            inplist=[f"input_delay.u{j}" for j in (1, 2, 3)],
            outlist=list(sys.output_labels),
            inputs=["u1", "u2", "u3"],
            outputs=list(sys.output_labels),
            name="delayed_arm_servo",
        )
        # the shift registers start full of the data before the first sample
        prior = u[0] if prior is None else prior
        x_init = np.concatenate([np.repeat(prior, delay), x_init])
    # initial state positional: control 0.10.1 names it X0, 0.10.2 initial_state (X0 warns)
    res = control.input_output_response(sys, t, u.T, x_init)
    out = np.asarray(res.outputs)
    return out[0:3].T.copy(), out[3:6].T.copy()
