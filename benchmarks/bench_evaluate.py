"""One closed-loop evaluation of the chapter's experiment against toppra's plan of the same path.

Plain script (needs the ``bench`` extra).  ``run_experiment()`` with warm
caches -- plan (proposed planner, ``accel_headroom = "auto"``), the
closed-loop check, taught data, simulation, metrics -- against toppra's
2000-interval time-optimal parameterisation of the same path (setup and
solve, ``TimeOptimalResult.solve_time``).  The two are interleaved, so that
both see the same load on this shared machine, and each is the best of N;
compare the ratio, not the absolute times.
Run: python benchmarks/bench_evaluate.py [N]
"""

import time

import numpy as np
from _args import parse_counts

from mk3s_control.closedloop.experiment import run_experiment
from mk3s_control.config import default_config
from mk3s_control.optimal import time_optimal
from mk3s_control.planner import ObjectivePath


def main(repeat=15):
    cfg = default_config()
    path = ObjectivePath(cfg.path.points, cfg.robot.link_lengths, elbow=cfg.robot.elbow)
    run_experiment(cfg)  # warm: sympy lambdification, ZOH and compensator caches
    time_optimal(path, gridpoints=2000)
    evals, topps = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = run_experiment(cfg)
        evals.append(time.perf_counter() - t0)
        topps.append(time_optimal(path, gridpoints=2000).solve_time)
    e, t = min(evals), min(topps)
    print(f"chapter's experiment, best of {repeat}, interleaved")
    print(f"{'':<42} {'best [ms]':>10} {'median [ms]':>12}")
    print(
        f"{'run_experiment() (plan + check + metrics)':<42} {1e3 * e:>10.1f} "
        f"{1e3 * np.median(evals):>12.1f}"
    )
    print(
        f"{'toppra, 2000 intervals (setup + solve)':<42} {1e3 * t:>10.1f} "
        f"{1e3 * np.median(topps):>12.1f}"
    )
    median = np.median(evals) / np.median(topps)
    print(
        f"evaluation / toppra: best {e / t:.2f}, median {median:.2f}; "
        f"motion {res.metrics.motion_time_s:.3f} s, re-plans {res.plan.refinements}"
    )


if __name__ == "__main__":
    args = parse_counts(__doc__, "repeat", 15, "best of this many runs (default 15)", minimum=1)
    main(args.repeat)
