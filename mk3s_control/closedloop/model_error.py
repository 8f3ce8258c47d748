"""Compensators under model error: the real servo gains differ from the model's.

The compensator and the planner use the nominal gains (``[servo]``);
the servos that run have each joint's ``Kp`` and ``Kv`` scaled by factors
drawn uniformly from ``[1 - spread, 1 + spread]``, independently per joint,
so the joints lag differently and the end effector leaves the path.  The
same draws are used for every compensator, so the comparison is paired.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mk3s_control.closedloop.loop import COMPENSATORS, evaluate
from mk3s_control.config import Config, default_config
from mk3s_control.exceptions import ParameterError

__all__ = ["RobustnessRow", "gain_errors", "compare_compensators"]


@dataclass(frozen=True)
class RobustnessRow:
    """One compensator, one real servo.

    Attributes
    ----------
    kind : str
        Compensator kind.
    sample : int
        0 for the nominal servo, 1.. for the perturbed ones.
    kp_factor, kv_factor : tuple of 3 float
        Real gain over model gain per joint.
    motion_time_s : float
        Planned motion time [s] (the plan depends on the compensator through
        the acceleration headroom).
    max_contour_error_m : float
        Largest distance from the objective path [m].
    saturated_fraction : float
        Largest fraction of the motion time any joint is saturated.
    """

    kind: str
    sample: int
    kp_factor: tuple
    kv_factor: tuple
    motion_time_s: float
    max_contour_error_m: float
    saturated_fraction: float


def gain_errors(samples: int, spread: float, seed: int) -> np.ndarray:
    """Draw per-joint gain factors, the first row nominal.

    Parameters
    ----------
    samples : int
        Number of perturbed servos (>= 0).
    spread : float
        Half width of the uniform distribution of the factors, in [0, 1).
    seed : int
        Seed of :func:`numpy.random.default_rng`.

    Returns
    -------
    ndarray, shape (samples + 1, 2, 3)
        ``[k, 0]`` the ``Kp`` factors, ``[k, 1]`` the ``Kv`` factors of
        sample ``k``; row 0 is all ones.
    """
    if int(samples) != samples or samples < 0:
        raise ParameterError(f"samples must be a non-negative integer, got {samples!r}")
    spread = float(spread)
    if not (0.0 <= spread < 1.0):
        raise ParameterError(f"spread must be in [0, 1), got {spread!r}")
    rng = np.random.default_rng(int(seed))
    draws = rng.uniform(1.0 - spread, 1.0 + spread, size=(int(samples), 2, 3))
    return np.concatenate([np.ones((1, 2, 3)), draws])


def compare_compensators(
    config: Config | None = None,
    kinds: Sequence[str] = COMPENSATORS,
    *,
    samples: int = 16,
    spread: float = 0.2,
    seed: int = 0,
) -> list[RobustnessRow]:
    """Closed-loop contour error and saturation of each compensator, nominal and perturbed.

    Parameters
    ----------
    config : Config, optional
        Base configuration (the proposed method is planned with it);
        default the chapter's experiment.
    kinds : sequence of str
        Compensator kinds, from ``("goto", "none", "inverse", "zpetc")``.
    samples : int, keyword-only, default 16
        Perturbed servos per compensator.
    spread : float, keyword-only, default 0.2
        Relative gain error: factors uniform in ``[1 - spread, 1 + spread]``.
    seed : int, keyword-only, default 0
        Seed of the draws (the same draws for every kind).

    Returns
    -------
    list of RobustnessRow
        ``len(kinds) * (samples + 1)`` rows, nominal first for each kind.

    Raises
    ------
    ParameterError
        For an unknown kind or bad ``samples``/``spread``.

    Notes
    -----
    Eq. (4) and (16); constraint (7) measured on the simulated robot.
    """
    from mk3s_control.closedloop.experiment import plan_experiment

    config = default_config() if config is None else config
    kinds = tuple(kinds)
    for k in kinds:
        if k not in COMPENSATORS:
            raise ParameterError(f"kinds must be among {COMPENSATORS}, got {k!r}")
    factors = gain_errors(samples, spread, seed)
    rows = []
    for kind in kinds:
        cfg = config.replace(kind=kind, method="proposed")
        plan = plan_experiment(cfg)
        robot = cfg.robot_params
        for i, (fkp, fkv) in enumerate(factors):
            real = robot.derive(
                position_gain=tuple(np.asarray(robot.position_gain) * fkp),
                velocity_gain=tuple(np.asarray(robot.velocity_gain) * fkv),
            )
            loop = evaluate(
                plan.trajectory,
                plan.path,
                robot,
                compensator=kind,
                poles=cfg.poles,
                real_robot=real,
                settle_time=cfg.simulation.settle_time,
            )
            n = loop.planned_samples
            rows.append(
                RobustnessRow(
                    kind=kind,
                    sample=i,
                    kp_factor=tuple(float(x) for x in fkp),
                    kv_factor=tuple(float(x) for x in fkv),
                    motion_time_s=plan.trajectory.duration,
                    max_contour_error_m=float(loop.contour_error.max()),
                    saturated_fraction=float(loop.response.saturated[:n].mean(axis=0).max()),
                )
            )
    return rows
