"""Pole analysis of one setting: what notebook 02's sliders show, computed.

:func:`analyse_poles` computes, for one setting of mu1 = mu2, gamma, Kp and
Kv, the frequency and step responses of the servo ``G`` (eq. 4), the
compensator ``F`` (eq. 16) and ``T = G F``, the overshoot, the L1 norm
``||h_T||_1`` by which the planner divides the acceleration limits
(``accel_headroom = "auto"``), the flat bandwidth and residual lag, and a
full closed-loop run of the configuration (contour error, saturation,
motion time).  The figure and the sliders are in
:mod:`mk3s_control.reporting.interactive`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.exceptions import Mk3sError

if TYPE_CHECKING:
    from mk3s_control.closedloop.metrics import Metrics
    from mk3s_control.config import Config

__all__ = ["PoleAnalysis", "analyse_poles", "pole_config"]


@dataclass(frozen=True, eq=False)
class PoleAnalysis:
    """What the sliders show for one setting of ``mu1 = mu2``, ``gamma``, ``Kp`` and ``Kv``.

    Attributes
    ----------
    mu, gamma : float
        Regulator poles ``mu1 = mu2`` and observer pole [rad/s].
    kp, kv : float
        Servo gains of every joint [1/s].
    config : Config
        The configuration run (the base with these four values).
    frequencies : ndarray, shape (m,)
        Frequencies [rad/s] of the responses.
    g_response, f_response, t_response : ndarray of complex, shape (m,)
        ``G(jw)``, ``F(jw)``, ``T(jw)``.
    step_time : ndarray, shape (k,)
        Times [s] of the step responses.
    g_step, t_step : ndarray, shape (k,)
        Unit step responses of ``G`` and ``T`` [rad].
    overshoot : float
        Step overshoot of ``T``, ``max y - 1`` (0 if monotone).
    servo_overshoot : float
        Step overshoot of ``G``.
    headroom : float
        The factor ``accel_headroom = "auto"`` divides joint 1's limit by
        (``||h||_1`` of the configured chain: ``T`` for the Goto compensator).
    flat_bandwidth : float
        Largest frequency with ``|T(jw)|`` within 1 % of 1 [rad/s].
    residual_lag : float
        Low-frequency lag of ``T`` [s].
    metrics : Metrics or None
        The closed-loop run's metrics (``None`` if not run or it failed).
    error : str or None
        Why the run failed (e.g. the ``PlanningError``), else ``None``.
    """

    mu: float
    gamma: float
    kp: float
    kv: float
    config: Config
    frequencies: np.ndarray
    g_response: np.ndarray
    f_response: np.ndarray
    t_response: np.ndarray
    step_time: np.ndarray
    g_step: np.ndarray
    t_step: np.ndarray
    overshoot: float
    servo_overshoot: float
    headroom: float
    flat_bandwidth: float
    residual_lag: float
    metrics: Metrics | None = None
    error: str | None = None

    def lines(self) -> list[str]:
        """Return the numbers as short text lines (the sliders' text panel).

        Returns
        -------
        list of str
        """
        out = [
            f"step overshoot of T  {100 * self.overshoot:7.2f} %",
            f"step overshoot of G  {100 * self.servo_overshoot:7.2f} %",
            f"headroom ||h||_1     {self.headroom:7.4f}",
            f"flat bandwidth of T  {self.flat_bandwidth:7.3f} rad/s",
            f"residual lag of T    {1e3 * self.residual_lag:7.3f} ms",
            "",
            "closed loop (proposed plan, chapter's path):",
        ]
        m = self.metrics
        if m is None:
            out.append(f"  not run: {self.error}" if self.error else "  not run")
            return out
        rho = self.config.planner.tolerance
        out += [
            f"  motion time        {m.motion_time_s:8.3f} s",
            f"  max contour error  {1e3 * m.max_contour_error_m:8.3f} mm (rho {1e3 * rho:g})",
            "  saturated j1/j2/j3 "
            + "/".join(f"{100 * x:.1f}" for x in m.saturated_fraction)
            + " %",
            "  max demand / limit " + "/".join(f"{x:.2f}" for x in m.max_demand_over_limit),
        ]
        return out


def pole_config(
    mu: float, gamma: float, kp: float, kv: float, config: Config | None = None
) -> Config:
    """Return a configuration with ``mu1 = mu2 = mu``, ``gamma`` and the gains of every joint.

    Parameters
    ----------
    mu : float
        Regulator poles ``mu1 = mu2`` [rad/s], negative.
    gamma : float
        Observer pole [rad/s], negative.
    kp, kv : float
        Servo gains ``Kp``, ``Kv`` of all three joints [1/s], positive.
    config : Config, optional
        The base; default the chapter's experiment with the Goto compensator
        of eq. (16), whose poles these are (the toolbox's default
        compensator, the model inverse, has none).

    Returns
    -------
    Config
        Validated (a one-line ``ConfigError`` names a bad key).
    """
    from mk3s_control.config import default_config

    cfg = default_config().replace(kind="goto") if config is None else config
    return (
        cfg.replace_key("servo.position_gain", float(kp))
        .replace_key("servo.velocity_gain", float(kv))
        .replace_key("compensator.regulator_poles", [float(mu), float(mu)])
        .replace_key("compensator.observer_pole", float(gamma))
    )


def _overshoot(y) -> float:
    return max(0.0, float(np.max(y)) - 1.0)


def analyse_poles(
    mu: float,
    gamma: float,
    kp: float,
    kv: float,
    *,
    config: Config | None = None,
    run: bool = True,
) -> PoleAnalysis:
    """Analyse one setting of the poles and gains, and run its closed loop.

    Parameters
    ----------
    mu : float
        Regulator poles ``mu1 = mu2`` [rad/s].
    gamma : float
        Observer pole [rad/s].
    kp, kv : float
        Servo gains of every joint [1/s].
    config : Config, optional, keyword-only
        The base configuration (path, limits, compensator kind, ...);
        default the chapter's experiment with the Goto compensator (see :func:`pole_config`).
    run : bool, keyword-only, default True
        Run the whole pipeline (:func:`~mk3s_control.closedloop.experiment.run_experiment`)
        for the contour error, saturation and motion time.

    Returns
    -------
    PoleAnalysis

    Raises
    ------
    ParameterError
        For invalid gains or poles (a run that cannot be planned is not an
        error: its reason is in ``PoleAnalysis.error``).

    Notes
    -----
    Eq. (4) (``G``), eq. (16) (``F``), ``T = G F``; the headroom is that of
    :func:`~mk3s_control.closedloop.experiment.accel_headroom`.
    """
    import control

    from mk3s_control.closedloop.experiment import accel_headroom, run_experiment
    from mk3s_control.models.compensator import goto_compensator, residual_lag, tracking_tf
    from mk3s_control.models.frequency import flat_bandwidth
    from mk3s_control.models.servo import servo_tf

    cfg = pole_config(mu, gamma, kp, kv, config)
    g = servo_tf(kp, kv)
    f = goto_compensator(kp, kv, mu, mu, gamma)
    t = tracking_tf(kp, kv, mu, mu, gamma)
    w = np.logspace(-1, 4, 500)
    slowest = min(np.abs(np.real(g.poles())).min(), np.abs(np.real(t.poles())).min())
    t_step = np.linspace(0.0, min(12.0 / slowest, 5.0), 3001)
    g_step = np.asarray(control.step_response(g, t_step).outputs)
    tt_step = np.asarray(control.step_response(t, t_step).outputs)
    metrics, error = None, None
    if run:
        try:
            metrics = run_experiment(cfg).metrics
        except Mk3sError as exc:
            error = str(exc)
    return PoleAnalysis(
        mu=float(mu),
        gamma=float(gamma),
        kp=float(kp),
        kv=float(kv),
        config=cfg,
        frequencies=w,
        g_response=g(1j * w),
        f_response=f(1j * w),
        t_response=t(1j * w),
        step_time=t_step,
        g_step=g_step,
        t_step=tt_step,
        overshoot=_overshoot(tt_step),
        servo_overshoot=_overshoot(g_step),
        headroom=float(accel_headroom(cfg)[0]),
        flat_bandwidth=flat_bandwidth(t),
        residual_lag=residual_lag(kp, kv, mu, mu, gamma),
        metrics=metrics,
        error=error,
    )
