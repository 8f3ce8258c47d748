"""Benchmark the two closed-loop engines on the chapter's experiment.

Plain script; prints a table.  The machine is shared: compare the ratio of
the two engines measured in this run, not absolute times.
Run: python benchmarks/bench_simulate.py
"""

import time

import numpy as np

from mk3s_control.closedloop.experiment import plan_experiment
from mk3s_control.closedloop.simulate import simulate_servos


def main():
    print(
        f"{'method':<13} {'samples':>8} {'control [s]':>12} {'fast [s]':>10} {'ratio':>7} "
        f"{'max |dtheta| [rad]':>19}"
    )
    for method in ("proposed", "conventional"):
        plan = plan_experiment(method=method)
        u = np.vstack([plan.taught, np.repeat(plan.taught[-1:], 500, axis=0)])
        r = plan.config.robot_params
        args = (
            u,
            plan.trajectory.sample_time,
            r.position_gain,
            r.velocity_gain,
            r.max_joint_accel,
        )
        # the arm at rest at the plan's start, as closed_loop.evaluate starts it
        x0 = np.column_stack([plan.trajectory.q[0], plan.trajectory.qd[0]])
        t0 = time.perf_counter()
        ref = simulate_servos(*args, engine="control", initial_state=x0)
        t_ref = time.perf_counter() - t0
        t_fast = np.inf
        for _ in range(5):
            t0 = time.perf_counter()
            fast = simulate_servos(*args, engine="fast", initial_state=x0)
            t_fast = min(t_fast, time.perf_counter() - t0)
        err = np.abs(fast.theta - ref.theta).max()
        print(
            f"{method:<13} {len(u):>8d} {t_ref:>12.3f} {t_fast:>10.4f} {t_ref / t_fast:>7.0f} "
            f"{err:>19.2e}"
        )


if __name__ == "__main__":
    main()
