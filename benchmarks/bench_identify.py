"""Identification of held-out servo arms: wall time and accuracy, on linear and saturating logs.

Plain script.  For each log kind -- the chapter's plan below the limit (goto,
``accel_headroom = 1.25``), the data-sheet plan at 100 % of the limit (it
saturates), and issue 21's 4000-row saturating ramp -- a lag-free held-out
servo arm (:func:`mk3s_control.realarm.servo_arms.random_servo_arm`) runs the
taught data and :func:`mk3s_control.realarm.identify.identify_servos` fits it.
Printed: rows, wall time, whether the delays are exact, the largest ``Kp``
error.  The machine is shared: compare the rows with each other.
Run: python benchmarks/bench_identify.py [SEEDS]
"""

import time

import numpy as np
from _args import parse_counts

from mk3s_control.closedloop.experiment import plan_experiment
from mk3s_control.config import default_config
from mk3s_control.exceptions import ParameterError
from mk3s_control.realarm.identify import identify_servos
from mk3s_control.realarm.servo_arms import random_servo_arm


def _logs():
    cfg = default_config()
    out = {}
    for name, c in (
        ("chapter, headroom 1.25", cfg.replace(kind="goto", accel_headroom=1.25)),
        ("data sheet, 100 %", cfg),
    ):
        u = plan_experiment(c).taught
        out[name] = np.vstack([np.repeat(u[:1], 300, 0), u, np.repeat(u[-1:], 500, 0)])
    # issue 21: a ramp of 4000 rows that asks for more than the limit at its corners
    ramp = np.zeros((4000, 3))
    ramp[300:3000] = np.linspace(0, 0.6, 2700)[:, None] * [1.0, -0.8, 0.6]
    ramp[3000:] = ramp[2999]
    out["saturating ramp"] = ramp
    return out


def main(seeds=2):
    head = f"{'log':<24} {'rows':>6} {'seed':>5} {'time [s]':>9}"
    print(f"{head} {'delay exact':>12} {'max Kp err':>11}")
    for name, u in _logs().items():
        t = np.arange(len(u)) * 1e-3
        for seed in range(seeds):
            arm = random_servo_arm(seed, lag=False)
            log = arm(t, u)
            t0 = time.perf_counter()
            try:
                fit = identify_servos(log)
                ok = "yes" if fit.input_delay == arm.input_delay else f"no {fit.input_delay}"
                err = np.max(np.abs(np.array(fit.position_gain) / arm.position_gain - 1))
                res = f"{ok:>12} {100 * err:>10.2f}%"
            except ParameterError as exc:
                res = f"refused: {exc}"[:60]
            dt = time.perf_counter() - t0
            print(f"{name:<24} {len(u):>6} {seed:>5} {dt:>9.1f} {res}")


if __name__ == "__main__":
    args = parse_counts(__doc__, "seeds", 2, "held-out arms per log kind (default 2)", minimum=1)
    main(args.seeds)
