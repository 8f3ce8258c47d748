"""Commissioning test arms from the data sheet: trials, motion time against the optimum, wall time.

Plain script (needs the ``bench`` extra for toppra); prints one table, a row
per test arm: the trials (kinds), the final trial's distance from its plan
and from the objective path (in ``rho``), whether any trial saturated (the
simulation's own flags), the final motion time against the time-optimal
motion (toppra) at the arm's true limits, and the wall time of the run.

The test arms are eq. (4) servos with the effects of ``[real_servo]``
(:mod:`mk3s_control.models.real_servo`), numbers of this benchmark's own:
gains up to 15 % off per joint, delays of 0-3 samples, amplifier lags up
to 3 ms, Coulomb friction, a quantized, noisy encoder.  Their true limit
in the direction of motion is the drive's less the Coulomb friction, and
the optimum is taken at that.

The rigid-body arm (helper ``arms``'s, pinocchio; ``--rigid``) takes minutes a
run; its true limits are the least, along the safe trial, of what full drive
gives per direction (``RigidArm.available_accel``).

Run: python benchmarks/bench_commission.py [n_arms] [--rigid]
"""

from __future__ import annotations

import time

import numpy as np
from _args import parse_counts

from mk3s_control.config import default_config
from mk3s_control.optimal import time_optimal
from mk3s_control.realarm.arms import simulated_arm
from mk3s_control.realarm.commission import commission

#: The test arms: Kp and Kv factors per joint, delays, lag [s], Coulomb friction [rad/s^2].
ARMS = (
    ((0.90, 1.13, 0.87), (1.10, 0.87, 0.90), (1, 0, 2), 0.002, 0.01),
    ((1.15, 0.85, 1.05), (0.85, 1.15, 1.00), (3, 1, 0), 0.0, 0.02),
    ((0.85, 0.95, 1.15), (1.15, 1.05, 0.85), (0, 3, 1), 0.003, 0.005),
    ((1.08, 1.12, 0.92), (0.93, 0.88, 1.14), (2, 2, 3), 0.001, 0.015),
)


def arm_config(index: int):
    """The data sheet's configuration with test arm ``index`` as its ``[real_servo]``."""
    kp, kv, delay, lag, fric = ARMS[index]
    c = default_config()
    model = c.robot_params
    c = c.replace_key(
        "real_servo.position_gain", [f * k for f, k in zip(kp, model.position_gain, strict=True)]
    )
    c = c.replace_key(
        "real_servo.velocity_gain", [f * k for f, k in zip(kv, model.velocity_gain, strict=True)]
    )
    c = c.replace_key("real_servo.input_delay", list(delay))
    c = c.replace_key("real_servo.actuator_lag", [lag] * 3)
    c = c.replace_key("real_servo.coulomb_friction", [fric] * 3)
    c = c.replace_key("real_servo.quantization", [1e-5] * 3)
    c = c.replace_key("real_servo.noise_std", [1e-5] * 3)
    return c.replace_key("real_servo.noise_seed", index)


def _row(name, config, arm, limits, runs_of) -> None:
    """Commission one arm and print its row; ``limits`` are its true ones."""
    from mk3s_control.closedloop.experiment import plan_experiment

    rho = config.planner.tolerance
    t0 = time.perf_counter()
    try:
        res = commission(config, arm)
    except Exception as err:  # a benchmark row, not a test: say why and go on
        print(f"{name:>8} failed: {type(err).__name__}: {err}", flush=True)
        return
    wall = time.perf_counter() - t0
    path = plan_experiment(config.replace_key("planner.accel_headroom", "none")).path
    robot = config.robot_params.replace(max_joint_accel=tuple(limits))
    t_opt = time_optimal(path, robot, config.planner_params).duration
    final = res.trials[res.final_trial]
    runs = runs_of()
    trial_runs = [r for i, r in enumerate(runs) if not (res.probe is not None and 1 <= i <= 3)]
    sat = any(bool(np.any(r.saturated)) for r in trial_runs)
    kinds = ",".join(r.kind for r in res.trials)
    print(
        f"{name:>8} {kinds:<34} {final.path_error / rho:>10.4f} "
        f"{final.contour_error / rho:>10.4f} {'yes' if sat else 'no':>4} "
        f"{res.motion_time:>7.3f} {t_opt:>7.3f} {res.motion_time / t_opt:>6.3f} {wall:>9.1f}",
        flush=True,
    )


def main(n_arms: int = len(ARMS), rigid: bool = False) -> None:
    """Commission the test arms and print the table.

    ``n_arms`` of this file's arms, two of helper ``arms``'s random servo arms
    (seeds 1, 2) and, with ``rigid``, the rigid-body arm (light, heavy).
    """
    from mk3s_control.realarm.arms import SimulatedArm
    from mk3s_control.realarm.servo_arms import random_servo_arm

    print(
        f"{'arm':>8} {'trials':<34} {'plan [rho]':>10} {'path [rho]':>10} {'sat':>4} "
        f"{'T [s]':>7} {'T* [s]':>7} {'T/T*':>6} {'wall [s]':>9}"
    )
    ds = default_config()
    for i in range(n_arms):
        config = arm_config(i)
        arm = simulated_arm(config)
        real = config.real_robot_params
        fric = config.real_servo_effects.coulomb_friction
        limits = [a - c for a, c in zip(real.max_joint_accel, fric, strict=True)]
        _row(f"table {i}", config, arm, limits, lambda arm=arm: arm.runs)
    for seed in (1, 2):
        true = random_servo_arm(seed)
        sim = SimulatedArm.from_params(true.robot, true.effects)
        limits = true.available_accel().min(axis=1)
        _row(f"random {seed}", ds, sim, limits, lambda sim=sim: sim.runs)
    if rigid:
        from mk3s_control.realarm.rigid_arm import rigid_arm

        for payload in ("light", "heavy"):
            body = rigid_arm(payload)
            runs: list = []

            def arm(t, u, body=body, runs=runs):
                run = body.run(t, u)
                runs.append(run)
                return run.log

            probe = body.run(*_probe_data(ds))
            limits = np.nanmin(body.available_accel(probe), axis=(0, 2))
            _row(payload, ds, arm, limits, lambda runs=runs: runs)


def _probe_data(config):
    """Taught data that holds the path's start (the rigid arm's limits are read along it)."""
    from mk3s_control.realarm.commission import commission_setup, safe_config

    setup = commission_setup(safe_config(config))
    u = setup.held(setup.base)
    return setup.times(u.shape[0]), u


if __name__ == "__main__":
    args = parse_counts(
        __doc__,
        "n_arms",
        len(ARMS),
        "table arms, the first N (default all; the random arms always run)",
        minimum=0,
        maximum=len(ARMS),
        flags=[("--rigid", "also the rigid-body arm")],
    )
    main(args.n_arms, rigid=args.rigid)
