"""Identify the joint servos of eq. (4) from one recorded run (a run log).

For each joint the fit returns ``Kp``, ``Kv``, a pure input delay in whole
samples and, when the log shows the joint saturating, the acceleration limit
of eq. (4), each with a 95 % interval, and the residual RMS [rad].

Method: output error
--------------------
The taught data ``u`` is known exactly (it is what was sent); the measured
angle carries the encoder's quantization and noise.  The fit therefore
*simulates* the model from the logged ``u`` (:mod:`mk3s_control.models.joint_model`:
the ZOH-sampled servo, ``control.sample_system`` of eq. 4, with the delay
and the saturation) and minimises the sum of squared differences to the
logged angle over the parameters (``scipy.optimize.least_squares``).  Under
white output noise this output-error criterion is the prediction-error
estimate with a unit noise model: consistent and unbiased, as the noise
never enters a regressor.  An equation-error (ARX) fit regresses on the
measured angle's own second differences, which amplify a 1e-5 rad encoder
step by ``1 / t_s^2`` (1e6 at 1 ms) into the regressors: an errors-in-variables
bias that does not shrink with more data.

Nuisance parameters: what biases eq. (4)'s gains
------------------------------------------------
Measured on the chapter's taught data with simulated servos
(:mod:`mk3s_control.models.real_servo`, gains off by up to 30 %):

* **Coulomb friction** ``c`` decelerates the joint by ``c sign(thetad)``: a
  position error ``c / (Kp Kv)`` against the motion, which looks like a
  lag.  Fitted without it (c = 0.02 rad/s^2, 3 % of the limit) the delay
  came out 1-6 samples too long and Kp 2-6 % off.  The fit models it: in
  the linear model by superposition, the response to
  ``tanh(thetad / 1e-3 rad/s)`` (the model's own velocity) being a
  regressor with a free coefficient ``c``; in the saturating model, where
  the loop opens and friction acts directly, as a disturbance fed into the
  simulation with ``c`` fitted and the *measured* speed's sign (+-5 ms
  central difference).  Where the measured joint moves
  slower than 5 mrad/s (at rest, at a reversal) friction sticks and creeps
  as no Coulomb model predicts; those samples are left out of the residual.
* **Actuator lag** ``tau`` (a first-order lag on the saturated demand, after
  the amplifier's limit) enters ``1/G(s) = 1 + s/Kp + s^2/(Kp Kv) +
  tau s^3/(Kp Kv)`` only at third order.  A pure delay ``D`` has the same
  third-order term when ``D ~ tau``, at the price of ``1/Kp`` lowered by
  ``D``: fitted without the lag, a 2-4 ms lag went into the delay (2-4
  samples) and Kp came out about ``Kp tau`` too high (3-7 %).  The fit
  therefore also models the lag (``tau >= 0``), but claims one only on
  strong evidence (likelihood ratio above 6.63, chi-square(1) at 99 %):
  a lag and a whole-sample delay differ in the log only through
  fourth-order terms, and a weakly supported lag would shorten a true
  delay.  A lag the log cannot show (about 2-3 ms and less on the
  chapter's data) stays in the delay, which is then at most ``tau / t_s``
  samples longer, and Kp is then up to ``Kp tau / (1 - Kp tau)`` high:
  measured on 48 joints (gains +-30 %, lags 0-3 ms), 44 within 3 %, 4 at
  3.2-3.8 % (2-3 ms lags put into the delay), 1 delay a sample short.
* **Encoder offset** ``b``: a constant added to the measured angle.
* Viscous friction ``b_v``: the fit returns ``Kv + b_v`` and ``Kp Kv /
  (Kv + b_v)``, the servo the compensator sees.  In saturation (loop open)
  ``b_v thetad`` is fed in with ``c``, ``b_v`` fitted (else a 3-sample
  delay became 2 and a 2.7 ms lag on the data-sheet plan, issue 19).

``b`` (and ``c`` in the linear model) enter linearly and are eliminated by
linear least squares inside the residual (variable projection); the gains,
the lag and the limit are found by trust-region least squares
(``scipy.optimize.least_squares``) from a coarse grid start.

Delay
-----
Whole samples ``d = 0 .. max_delay`` (default 10).  A first pass without
the lag fits every delay; its best, ``d_0``, absorbs all latency.  The lag
only adds latency, so a second pass with the lag free searches the pure
delay from ``d_0 + 1`` down.  The result is the best delay of the first
pass, or of the second when its lag is shown (above).  The delay's 95 %
interval is the set of delays whose likelihood ratio ``N ln(S(d) / S_min)``
stays below 3.84 (chi-square, one degree of freedom).

Saturation (when the limit is identified)
-----------------------------------------
Limits from 0.98 of the best linear model's peak demand down to a fifth
of it are tried with the other parameters held.  **The log shows joint j
saturating** when (a) one of them fits better by a likelihood ratio
``N ln(S_linear / S_saturating) > 10.83`` (chi-square(1), 99.9 %), and
(b) after the limit, the gains, the friction, the delay and the lag have
been fitted again with the saturating model, that model still beats the
linear one by the same margin with its limit active (the demand beyond
it) on at least 3 samples.  The saturating fit starts from the better of
the linear fit and a start from the log alone (the limit at the measured
acceleration's 99th percentile, the gains on a grid): a linear fit of a
much-saturated log has the wrong gains (Kv 7 against 15 on the
data-sheet plan), from which the fit found a false optimum.  It searches
the whole delay range again, and claims a lag only when its likelihood
ratio, counted over the residuals' correlation time (independent samples
``N / L``, ``L`` a quarter of the Newey-West bandwidth), passes 6.63:
otherwise a 1-sample delay came out as none and a 0.99-sample lag.  Only
then is the limit identified; otherwise the log says nothing about the
limit and ``max_joint_accel`` is None.  The log-alone start also detects
saturation the linear fit's ladder misses (Kp 2.2 against 15).

Intervals and refusals
----------------------
The covariance is the least-squares sandwich ``(J'J)^-1 J' Omega J
(J'J)^-1`` (:func:`mk3s_control.realarm.lsq_stats.hac_covariance`: ``J`` the
Jacobian of the residuals at the optimum, ``Omega`` the Newey-West estimate
of their covariance, since model errors colour them and ``sigma^2
(J'J)^-1`` would be too narrow).  A gain's 95 % interval is ``exp(ln K +-
1.96 sd(ln K))``, over every delay in the delay interval; it is statistical
and does not cover the biases above.  The fit refuses, with
:class:`IdentificationError`, when a gain's or a shown limit's interval
reaches further than ``max_relative_interval`` (10 %) from the value, when
the scaled ``J'J``'s condition number exceeds 1e12, or when the latency
reaches the end of the delay search: the log then lacks the excitation, and
no number is returned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from operator import attrgetter

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError
from mk3s_control.io.runlog import RunLog
from mk3s_control.models import joint_model as jm
from mk3s_control.realarm.demand_limit import lowpass, second_difference
from mk3s_control.realarm.lsq_stats import hac_covariance, newey_west_bandwidth
from mk3s_control.realarm.servo_fit import JointFit, ServoFit

__all__ = ["IdentificationError", "JointFit", "ServoFit", "identify_joint", "identify_servos"]

#: Velocity [rad/s] at which the Coulomb regressor tanh(thetad / w) reaches 76 %.
FRICTION_SPEED = 1e-3
#: Samples where the measured joint moves slower than this [rad/s] are left out of the
#: residual: there friction sticks and creeps, which no Coulomb model predicts.
REST_SPEED = 5e-3
#: chi-square(1) quantiles: 95 % for the delay interval, 99 % for the lag, 99.9 % for the
#: saturation: a lag or a limit is claimed only on strong evidence.
LR_DELAY = 3.841
LR_LAG = 6.635
LR_SATURATION = 10.83
#: Fewest model samples beyond the limit for the limit to count as active.
MIN_ACTIVE_SAMPLES = 3
#: Condition number of the scaled J'J above which the parameters are not separable.
MAX_CONDITION = 1e12
_Z95 = 1.959964
_SSE = attrgetter("sse")


class IdentificationError(ParameterError):
    """A servo parameter cannot be identified from the log (too little excitation)."""


def identify_servos(
    log: RunLog, *, max_delay: int = 10, max_relative_interval: float = 0.1
) -> ServoFit:
    """Fit eq. (4)'s ``Kp``, ``Kv``, input delay and (if shown) limit to each joint of a log.

    Parameters
    ----------
    log : RunLog
        The recorded run (:func:`mk3s_control.io.runlog.read_run_log`); the
        arm is assumed at rest at ``u[0]`` when it starts.
    max_delay : int, keyword-only, default 10
        Largest input delay searched [samples].
    max_relative_interval : float, keyword-only, default 0.1
        Refuse a gain or limit whose 95 % interval reaches further than this
        share of its value.

    Returns
    -------
    ServoFit

    Raises
    ------
    IdentificationError
        When a parameter of a joint is not identifiable (the message names
        the joint and the parameter, in one line).
    ParameterError
        For a bad ``log`` or option.

    Notes
    -----
    Eq. (4), ``thetadd = sat[Kv {Kp (u(t - d t_s) - theta) - thetad}]``;
    see the module docstring for the method.

    Examples
    --------
    >>> import numpy as np
    >>> from mk3s_control.models.real_servo import simulate_real_servos
    >>> from mk3s_control.io.runlog import RunLog
    >>> t = np.arange(3000) * 1e-3
    >>> u = 0.05 * np.column_stack([np.sin(3 * t), np.sin(5 * t), np.sin(7 * t)])
    >>> r = simulate_real_servos(u, 1e-3, 12.0, 18.0, np.inf, input_delay=1)
    >>> fit = identify_servos(RunLog.from_samples(u, r.measured, 1e-3))
    >>> [round(k, 3) for k in fit.position_gain], fit.input_delay
    ([12.0, 12.0, 12.0], (1, 1, 1))
    """
    if not isinstance(log, RunLog):
        raise ParameterError(f"log must be a RunLog, got {type(log).__name__}")
    dt, share = log.sample_time, max_relative_interval
    joints = tuple(
        identify_joint(u, y, dt, joint=j, max_delay=max_delay, max_relative_interval=share)
        for j, u, y in zip((1, 2, 3), log.u.T, log.theta.T, strict=True)
    )
    return ServoFit(joints=joints, sample_time=log.sample_time)


def identify_joint(
    u: ArrayLike,
    theta: ArrayLike,
    dt: float,
    *,
    joint: int = 1,
    max_delay: int = 10,
    max_relative_interval: float = 0.1,
) -> JointFit:
    """Fit one joint's servo (eq. 4 with delay and, if shown, limit) to its log columns.

    Parameters
    ----------
    u : array_like, shape (n,)
        Taught data sent [rad], held over each sample.
    theta : array_like, shape (n,)
        Measured joint angle [rad].
    dt : float
        Sample time [s].
    joint : int, keyword-only, default 1
        Joint number, used in messages and the result.
    max_delay : int, keyword-only, default 10
        Largest input delay searched [samples], ``>= 1``.
    max_relative_interval : float, keyword-only, default 0.1
        Refusal threshold on a 95 % interval, relative to the value.

    Returns
    -------
    JointFit

    Raises
    ------
    IdentificationError
        When ``Kp``, ``Kv``, the delay or a shown limit is not identifiable.
    ParameterError
        For bad data or options.

    Notes
    -----
    Eq. (4); the method is described in the module docstring.
    """
    u = v.finite_array("u", u)
    y = v.finite_array("theta", theta)
    if u.ndim != 1 or y.shape != u.shape or u.shape[0] < 8:
        raise ParameterError(f"u and theta must have one shape (n,), got {u.shape}, {y.shape}")
    dt = v.sample_time("dt", dt)
    if isinstance(max_delay, bool) or int(max_delay) != max_delay or max_delay < 1:
        raise ParameterError(f"max_delay must be an integer >= 1, got {max_delay!r}")
    share = v.positive_scalar("max_relative_interval", max_relative_interval)
    name = f"joint {joint}"
    if np.ptp(u) <= 1e-12:
        raise IdentificationError(f"{name} is not excited: its taught data never changes")
    return _Fit(u, y, dt, int(max_delay), share, int(joint)).run()


# ----------------------------------------------------------------------------- internals
#: Parameter vector of the model: ln Kp, ln Kv, lag / t_s, ln limit.
_KP, _KV, _LAG, _LIMIT, _COULOMB, _VISCOUS = 0, 1, 2, 3, 4, 5
# friction decelerates: c, b_v >= 0 (negative ones made false optima of the saturating fit)
_LOWER = np.array([math.log(1e-2), math.log(1e-2), 0.0, math.log(1e-4), 0.0, 0.0])
_UPPER_GAIN = math.log(1e5)
#: Lag [samples] below which the model has none; difference step of the lag [samples].
_MIN_LAG = 1e-3
_LAG_STEP = 1e-2
#: Trial limits for the saturation test, as shares of the linear model's peak demand.
_LADDER = np.concatenate([np.arange(0.98, 0.69, -0.025), np.geomspace(0.6, 0.2, 5)])


@dataclass
class _Point:
    """One optimum at a delay: the full parameter vector and which entries were free."""

    delay: int
    x: np.ndarray
    free: tuple
    sse: float

    @property
    def saturating(self) -> bool:
        return _LIMIT in self.free


class _Fit:
    def __init__(self, u, y, dt, max_delay, share, joint):
        self.u, self.y, self.dt = u, y, dt
        self.max_delay, self.share, self.joint = max_delay, share, joint
        self.name = f"joint {joint}"
        self._ud = {}
        self.weight = _in_motion(y, dt)
        # the saturating model's friction from the measured speed (right in saturation)
        self.speed = _speed(y, dt)
        self.sign = np.tanh(self.speed / FRICTION_SPEED)
        self.n = int(self.weight.sum())
        if self.n < 8:
            raise IdentificationError(
                f"{self.name} is not excited: the measured angle never moves faster than "
                f"{REST_SPEED:g} rad/s"
            )
        self.upper = np.array([_UPPER_GAIN] * 2 + [max_delay, _UPPER_GAIN] + [np.inf] * 2)

    # -- model -------------------------------------------------------------------------
    def delayed(self, d):
        if d not in self._ud:
            self._ud[d] = jm.delayed(self.u, d)
        return self._ud[d]

    def simulate(self, x, d):
        """Return ``(response, regressors)`` of the full parameter vector ``x`` at delay ``d``.

        Without a limit the model is linear and Coulomb friction enters by
        superposition: the response to ``sign(thetad)`` (the model's own
        velocity, regularised) is a regressor (coefficient ``c``) beside the
        offset.  With a limit the loop opens while the joint saturates, so
        the friction ``c sign(thetad) + b_v thetad`` (``x[_COULOMB]``,
        ``x[_VISCOUS]``, the measured speed's) is fed into the saturating
        model itself and only the offset is a regressor.
        """
        kp, kv = math.exp(x[_KP]), math.exp(x[_KV])
        # a lag below a thousandth of a sample is no lag (and would make the model stiff)
        tau = float(x[_LAG]) * self.dt if x[_LAG] >= _MIN_LAG else 0.0
        ones = np.ones(self.y.shape[0])
        ud = self.delayed(d)
        if np.isfinite(x[_LIMIT]):
            sign = self.sign
            limit = math.exp(x[_LIMIT])
            push = x[_COULOMB] * sign + x[_VISCOUS] * self.speed
            resp = jm.joint_response(ud, self.dt, kp, kv, limit, lag=tau, disturbance=push)
            return resp, ones[:, None]
        resp = jm.joint_response(ud, self.dt, kp, kv, lag=tau)
        sign = np.tanh(resp.thetad / FRICTION_SPEED)
        fric = jm.disturbance_response(sign, self.dt, kp, kv, lag=tau)
        return resp, np.column_stack([ones, fric])

    def project(self, e, a):
        """Return ``(residual, coefficients)``: ``e`` less its least-squares fit by ``a``.

        Only the samples in motion count (``self.weight``); the small normal
        equations are solved directly.
        """
        w = self.weight
        aw = a * w[:, None]
        ata = aw.T @ a
        try:
            coef = np.linalg.solve(ata, aw.T @ e)
        except np.linalg.LinAlgError:
            coef = np.linalg.lstsq(ata, aw.T @ e, rcond=None)[0]
        return (e - a @ coef) * w, coef

    def residual(self, x, d):
        resp, a = self.simulate(x, d)
        return self.project(self.y - resp.theta, a)[0]

    def coulomb(self, x, d):
        """Friction ``c`` of the point: its own entry, or the linear model's projection."""
        if np.isfinite(x[_LIMIT]):
            return float(x[_COULOMB])
        resp, a = self.simulate(x, d)
        return float(self.project(self.y - resp.theta, a)[1][1])

    def optimise(self, x0, free, d, capped=True) -> _Point:
        """Least squares over the entries ``free`` of the full vector ``x0`` at delay ``d``."""
        x0 = np.array(x0, dtype=float)
        idx = list(free)
        lo, hi = _LOWER[idx], self.upper[idx]
        start = np.clip(x0[idx], lo + 1e-9, hi - 1e-9)

        def fun(z):
            x = x0.copy()
            x[idx] = z
            return self.residual(x, d)

        # a saturating model is piecewise: a larger difference step beats its switching noise
        step = 1e-4 if _LIMIT in free else 1e-6
        # the costly simulation: from warm starts 8 Jacobians gave the same gains to 0.1 %
        nfev = 8 * (len(idx) + 1) if _LIMIT in free and capped else None
        sol = least_squares(fun, start, bounds=(lo, hi), diff_step=step, max_nfev=nfev)
        x = x0.copy()
        x[idx] = sol.x
        return _Point(d, x, tuple(free), float(2.0 * sol.cost))

    # -- steps -------------------------------------------------------------------------
    def grid_start(self) -> np.ndarray:
        best: tuple[float, np.ndarray] | None = None
        for lkp in np.log(np.geomspace(1.0, 300.0, 9)):
            for lkv in np.log(np.geomspace(1.0, 300.0, 9)):
                resp = jm.joint_response(self.u, self.dt, math.exp(lkp), math.exp(lkv))
                e = (self.y - resp.theta) * self.weight
                sse = float(np.sum((e - e.sum() / self.n * self.weight) ** 2))
                if best is None or sse < best[0]:
                    best = (sse, np.array([lkp, lkv, 0.0, np.inf, 0.0, 0.0]))
        assert best is not None  # the 9 x 9 grid is never empty
        return best[1]

    def lr(self, sse, ref):
        return self.n * math.log(max(sse, 1e-300) / max(ref, 1e-300))

    def run(self) -> JointFit:
        best, profile, d0 = self.passes(self.grid_start(), (), self.max_delay)
        limit = False
        level = self.saturation_level(best)
        # the log-alone start costs 49 saturating runs: not where the linear model already
        # fits to the encoder's noise (the measured angle less its 60 rad/s low-pass)
        rough = self.y - lowpass(self.y[:, None], 60.0, self.dt)[:, 0]
        noise = 1.4826 * float(np.median(np.abs(rough - np.median(rough))))
        fits = math.sqrt(best.sse / self.n) < 3.0 * noise
        grid = best.x if level is None and fits else self.sat_grid(best)
        starts = []
        if level is not None:
            x = best.x.copy()
            x[_COULOMB] = max(self.coulomb(best.x, best.delay), 0.0)  # friction decelerates
            x[_LIMIT] = level
            starts = [x, grid]
        elif (
            not fits
            and self.lr(best.sse, np.sum(self.residual(grid, best.delay) ** 2)) > LR_SATURATION
        ):
            starts = [grid]
        if starts:
            # the log shows saturation: fit the limit with the gains, then search the delay
            # and the lag again with the saturating model
            sat_free = (_KP, _KV, _LIMIT, _COULOMB, _VISCOUS)
            # each start as it is, and with the gains and the limit fitted first: on held-out
            # arms each way alone ended in a false optimum for one of six
            first = starts + [
                self.optimise(s, (_KP, _KV, _LIMIT), best.delay, False).x for s in starts
            ]
            start = min((self.optimise(s, sat_free, best.delay, False) for s in first), key=_SSE)
            # the whole delay range: the linear fit's delay is no guide (0 against 3)
            sat_best, sat_profile, sat_d0 = self.passes(
                start.x, (_LIMIT, _COULOMB, _VISCOUS), self.max_delay
            )
            resp, _ = self.simulate(sat_best.x, sat_best.delay)
            amax = math.exp(sat_best.x[_LIMIT])
            over = (np.abs(resp.demand) > amax) | (np.abs(resp.demand_end) > amax)
            if (
                int(over.sum()) >= MIN_ACTIVE_SAMPLES
                and self.lr(best.sse, sat_best.sse) > LR_SATURATION
            ):
                best, profile, d0, limit = sat_best, sat_profile, sat_d0, True
        ref = min(p.sse for p in profile.values())
        delays = sorted(
            {best.delay} | {d for d, p in profile.items() if self.lr(p.sse, ref) <= LR_DELAY}
        )
        at_end = d0 >= self.max_delay or best.x[_LAG] >= self.max_delay - _MIN_LAG
        if delays[-1] >= self.max_delay or at_end:
            raise IdentificationError(
                f"{self.name}: the input delay is not identifiable within 0..{self.max_delay} "
                "samples (raise max_delay, or the log lacks excitation)"
            )
        return self.result(best, profile, delays, limit)

    def corr(self, p):
        """Correlation time [samples] of the residuals at ``p``: how many samples one counts for.

        The likelihood ratio ``N ln(S0 / S1)`` counts ``N`` independent samples;
        residuals correlated over ``L`` samples carry ``N / L``.  On the data-sheet
        plan a lag-free 1-sample delay was fitted as no delay and a 0.99-sample lag
        (LR 5-10 at ``N``; ``L`` 20-40), issue 19's "exact on a lag-free servo".
        """
        res = self.residual(p.x, p.delay)[self.weight > 0]
        return max(1.0, newey_west_bandwidth(res) / 4.0)

    def sat_grid(self, best):
        """Start of the saturating fit from the log alone, not from the linear fit.

        A linear fit of a log that saturates much puts the missing acceleration
        into the gains (Kv 7 against 15), and the saturating fit started there
        can end in a false optimum.  Here the limit starts at the measured
        acceleration's 99th percentile and the gains on a 7 x 7 grid.
        """
        accel = second_difference(lowpass(self.y[:, None], 60.0, self.dt)[:, 0], self.dt)
        x = best.x.copy()
        x[_LIMIT] = math.log(max(float(np.quantile(np.abs(accel), 0.99)), 1e-3))
        x[_COULOMB] = x[_VISCOUS] = x[_LAG] = 0.0
        scan = []
        for lkp in np.log(np.geomspace(3.0, 100.0, 7)):
            for lkv in np.log(np.geomspace(3.0, 100.0, 7)):
                x[_KP], x[_KV] = lkp, lkv
                scan.append((float(np.sum(self.residual(x, best.delay) ** 2)), lkp, lkv))
        _, x[_KP], x[_KV] = min(scan)
        return x

    def passes(self, x, extra, d_max, d_min=0):
        """Search the delay: eq. (4) alone, then with the lag; return ``(best, profile, d0)``.

        Pass 1 fits the gains (and ``extra``) without lag at every delay from
        ``d_min`` to ``d_max``: the delay ``d0`` absorbs all latency.  Pass 2 frees the lag
        and searches the pure delay from ``d0 + 1`` down.  The lag is kept
        only when it fits significantly better than eq. (4) alone.
        """
        x = np.array(x, dtype=float)
        x[_LAG] = 0.0
        free = {}
        for d in range(d_min, d_max + 1):
            free[d] = self.optimise(x, (_KP, _KV, *extra), d)
            x = free[d].x
            # the residual rises on both sides of the latency: stop 3 delays past it
            top = min(free, key=lambda k: free[k].sse)
            if d >= top + 3 and self.lr(free[d].sse, free[top].sse) > 100.0:
                break
        d0 = min(free, key=lambda d: free[d].sse)
        lagged = {}
        prev = None
        for d in range(min(d0 + 1, d_max), d_min - 1, -1):
            starts = [free[d].x]
            if prev is not None:  # one sample of delay moved into the lag, 1/Kp + D kept
                s = prev.x.copy()
                s[_KP] = -math.log(math.exp(-prev.x[_KP]) + self.dt)
                s[_LAG] += 1.0
                starts.append(s)
            prev = lagged[d] = min(
                (self.optimise(s, (_KP, _KV, _LAG, *extra), d) for s in starts), key=_SSE
            )
            if d < d0 and self.lr(prev.sse, min(q.sse for q in lagged.values())) > 100.0:
                break
        best_free = free[d0]
        best_lag = min(lagged.values(), key=_SSE)
        # the lag is kept only when the log shows it: it must beat eq. (4) alone
        show_lag = best_lag.x[_LAG] >= _MIN_LAG
        # the saturating model's residuals are correlated (its switching, the friction): count
        # them by their correlation time there; the linear model's, as independent samples
        scale = self.corr(best_lag) if _LIMIT in extra and show_lag else 1.0
        show_lag = show_lag and self.lr(best_free.sse, best_lag.sse) / scale > LR_LAG
        profile = {}
        for d, p in free.items():
            q = lagged.get(d)
            # a lag at its bound is eq. (4) alone: keep the simpler, better conditioned point
            use_lag = q is not None and q.x[_LAG] >= _MIN_LAG and q.sse < p.sse
            profile[d] = q if use_lag else p
        return (best_lag if show_lag else best_free), profile, d0

    def saturation_level(self, best):
        """Return a start for ln(limit) when the log shows saturation, else None.

        Limits from 0.98 of the linear model's peak demand down to a fifth of
        it (steps of 2.5 % of the peak to 0.7, then coarser) are tried with the
        other parameters held; the log shows saturation when
        one of them fits significantly better (``LR_SATURATION``).
        """
        resp, _ = self.simulate(best.x, best.delay)
        peak = float(np.max(np.maximum(np.abs(resp.demand), np.abs(resp.demand_end))))
        if not peak > 0:
            return None
        trial = best.x.copy()
        scan = []
        trial[_COULOMB] = self.coulomb(best.x, best.delay)
        for level in peak * _LADDER:
            trial[_LIMIT] = math.log(level)
            scan.append((float(np.sum(self.residual(trial, best.delay) ** 2)), level))
        sse, level = min(scan)
        return math.log(level) if self.lr(best.sse, sse) > LR_SATURATION else None

    # -- statistics --------------------------------------------------------------------
    def jacobian(self, p):
        """Central-difference Jacobian of the projected residual in the free entries."""
        cols = []
        for i in p.free:
            h = _LAG_STEP if i == _LAG else (1e-4 if p.saturating else 1e-5)
            xp, xm = p.x.copy(), p.x.copy()
            xp[i] += h
            xm[i] -= h
            span = 2 * h
            if i == _LAG and xm[i] < _MIN_LAG:  # the lag near its bound: one-sided
                xm[i] = p.x[i]
                span = h
            cols.append((self.residual(xp, p.delay) - self.residual(xm, p.delay)) / span)
        return np.column_stack(cols)

    def covariance(self, p):
        """HAC (Newey-West) sandwich covariance of the free entries of ``p``."""
        moving = self.weight > 0
        cov, cond = hac_covariance(self.jacobian(p)[moving], self.residual(p.x, p.delay)[moving])
        if not np.isfinite(cond) or cond > MAX_CONDITION:
            raise IdentificationError(
                f"{self.name}: the parameters are not separately identifiable from this log "
                f"(condition number {cond:.2g}): too little excitation"
            )
        return cov

    def result(self, best, profile, delays, limit_shown) -> JointFit:
        labels = {_KP: "Kp", _KV: "Kv", _LIMIT: "the acceleration limit"}
        bounds: dict[int, list[tuple[float, float]]] = {i: [] for i in labels}
        for d in delays:
            p = profile[d]
            sd = np.sqrt(np.maximum(np.diag(self.covariance(p)), 0.0))
            for k, i in enumerate(p.free):
                if i in bounds:
                    bounds[i].append((p.x[i] - _Z95 * sd[k], p.x[i] + _Z95 * sd[k]))
        intervals = {}
        for i, pairs in bounds.items():
            if not pairs:
                continue
            val = math.exp(best.x[i])
            low = math.exp(min(a for a, _ in pairs))
            high = math.exp(max(b for _, b in pairs))
            rel = max(high / val - 1.0, 1.0 - low / val)
            if rel > self.share:
                raise IdentificationError(
                    f"{self.name}: {labels[i]} is not identifiable from this log (95 % interval "
                    f"+-{100 * rel:.0f} % of {val:.4g}, more than {100 * self.share:.0f} %): "
                    "too little excitation"
                )
            intervals[i] = (low, high)
        resp, a = self.simulate(best.x, best.delay)
        res, coef = self.project(self.y - resp.theta, a)
        kp, kv = math.exp(best.x[_KP]), math.exp(best.x[_KV])
        if limit_shown:
            # b fitted apart: report the linear servo, Kv + b and Kp Kv / (Kv + b)
            scale = {_KV: 1.0 + float(best.x[_VISCOUS]) / kv}
            scale[_KP] = 1.0 / scale[_KV]
            kp, kv = kp * scale[_KP], kv * scale[_KV]
            for i, (low, high) in intervals.items():
                intervals[i] = (scale.get(i, 1.0) * low, scale.get(i, 1.0) * high)
        return JointFit(
            joint=self.joint,
            position_gain=kp,
            velocity_gain=kv,
            input_delay=int(best.delay),
            max_joint_accel=math.exp(best.x[_LIMIT]) if limit_shown else None,
            position_gain_interval=intervals[_KP],
            velocity_gain_interval=intervals[_KV],
            input_delay_interval=(int(delays[0]), int(delays[-1])),
            max_joint_accel_interval=intervals.get(_LIMIT) if limit_shown else None,
            residual_rms=float(np.sqrt(np.sum(res**2) / self.n)),
            actuator_lag=max(float(best.x[_LAG]), 0.0) * self.dt,
            coulomb_friction=self.coulomb(best.x, best.delay),
            offset=float(coef[0]),
        )


def _speed(y, dt) -> np.ndarray:
    """Measured joint speed [rad/s]: central difference over +-5 ms (noise / span)."""
    h = max(1, round(0.005 / dt))
    pad = np.concatenate([np.full(h, y[0]), y, np.full(h, y[-1])])
    return (pad[2 * h :] - pad[: -2 * h]) / (2 * h * dt)


def _in_motion(y, dt) -> np.ndarray:
    """Weights: 1 where the measured joint moves faster than REST_SPEED, else 0."""
    return (np.abs(_speed(y, dt)) >= REST_SPEED).astype(float)
