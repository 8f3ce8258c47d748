"""Benchmark identification and learning on the chapter's path (issue 10).

Plain script; prints a table.  The machine is shared: compare the rows of one
run with each other, not absolute times.
Run: python benchmarks/bench_realservo.py
"""

import time
from pathlib import Path

import numpy as np

from mk3s_control.closedloop.experiment import plan_experiment
from mk3s_control.config import default_config, load_config
from mk3s_control.io.runlog import RunLog
from mk3s_control.models.real_servo import simulate_real_servos
from mk3s_control.params import RobotParams
from mk3s_control.realarm.identify import identify_servos
from mk3s_control.realarm.learning import next_taught_data
from mk3s_control.realarm.trials import run_trials

SETTLE = 500
EFFECTS = dict(coulomb_friction=0.02, viscous_friction=0.05, quantization=1e-5, noise_std=1e-5)
SERVOS = {
    "off by 10-30 %, d 0-2, lag 3 ms": dict(
        kp=[16.2, 12.9, 10.9], kv=[10.6, 17.8, 18.7], input_delay=[1, 1, 2], actuator_lag=3e-3
    ),
    "stiffer, saturating in trial 0": dict(
        kp=[19.0, 12.0, 16.0], kv=[16.0, 13.0, 17.5], input_delay=[1, 0, 2], actuator_lag=0.0
    ),
}


def best_of(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main():
    # Goto's compensator, as tests/test_learning.py (the default model inverse starts its data
    # off the arm's rest, u[0] != q[0], and its plan at the limit leaves the learning no room)
    plan = plan_experiment(default_config().replace(kind="goto", error_budget=0.05))
    traj, base = plan.trajectory, plan.taught
    dt = traj.sample_time
    u0 = np.vstack([base, np.repeat(base[-1:], SETTLE, axis=0)])
    print(f"chapter's path: {len(traj)} samples + {SETTLE} settle rows at {dt * 1e3:g} ms")
    print(
        f"{'servo':<34} {'sim trial [s]':>13} {'identify [s]':>13} {'learn step [s]':>15} "
        f"{'saturated joints':>17}"
    )
    for name, servo in SERVOS.items():
        kw = dict(input_delay=servo["input_delay"], actuator_lag=servo["actuator_lag"], **EFFECTS)

        def trial(u, kw=kw, servo=servo):
            return simulate_real_servos(u, dt, servo["kp"], servo["kv"], 0.72, seed=0, **kw)

        t_sim, run = best_of(lambda u0=u0, trial=trial: trial(u0), 3)
        log = RunLog.from_samples(u0, run.measured, dt)
        t_fit, fit = best_of(lambda log=log: identify_servos(log), 1)
        model = dict(
            input_delay=list(fit.input_delay),
            actuator_lag=[j.actuator_lag for j in fit.joints],
            coulomb_friction=[max(j.coulomb_friction, 0.0) for j in fit.joints],
        )
        robot = fit.robot_params(RobotParams())

        def step(run=run, robot=robot, model=model):
            return next_taught_data(traj.q, base, u0, run.measured, dt, robot, **model)

        t_learn, _ = best_of(step, 3)
        sat = "".join("x" if s else "-" for s in run.saturated.any(axis=0))
        print(f"{name:<34} {t_sim:>13.3f} {t_fit:>13.2f} {t_learn:>15.3f} {sat:>17}")
    print("one learning trial = sim trial (the arm) + learn step (the new taught data)")
    # the whole trial as `mk3s-control learn --trials` runs it (simulated arm, learning step)
    config = load_config(Path(__file__).resolve().parents[1] / "examples" / "real_servo.toml")
    records = run_trials(config, 6)
    seconds = np.array([r.seconds for r in records[1:]])
    print(
        f"learn --trials 6 on examples/real_servo.toml ({len(records[0].log)} rows a trial): "
        f"{np.median(seconds):.3f} s per learning trial (median of 5; best {seconds.min():.3f} s)"
    )


if __name__ == "__main__":
    main()
