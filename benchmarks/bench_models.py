"""Benchmark the modelling core: symbolic first use, vectorised kinematics, compensation.

Plain script; prints a table.  Compare ratios within one run: the machine is shared.
Run: python benchmarks/bench_models.py
"""

import time

import numpy as np

import mk3s_control as mk
from mk3s_control.models import symbolic


def timed(fn, repeat=5):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def import_time(module, repeat=5):
    """Best wall time of a fresh interpreter importing ``module`` [s]."""
    import subprocess
    import sys

    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", f"import {module}"], check=True)
        best = min(best, time.perf_counter() - t0)
    return best


def main():
    base = import_time("numpy")
    t_control, t_mk = import_time("control") - base, import_time("mk3s_control") - base
    print(
        f"import control: {1e3 * t_control:.0f} ms, import mk3s_control: {1e3 * t_mk:.0f} ms "
        f"(beyond numpy's; ratio {t_mk / t_control:.2f})"
    )
    rows = []
    t0 = time.perf_counter()
    symbolic.goto_derivation()
    rows.append(("goto_derivation, first call (sympy)", time.perf_counter() - t0, 1))
    t0 = time.perf_counter()
    mk.jacobian([0.1, 0.2, 1.0])
    rows.append(("jacobian, first call (derive + lambdify)", time.perf_counter() - t0, 1))

    rng = np.random.default_rng(0)
    n = 10_000
    q = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-1, 1, n), rng.uniform(0.2, 2.8, n)])
    x = mk.forward_kinematics(q)
    rows.append(("forward_kinematics, vectorised", timed(lambda: mk.forward_kinematics(q)), n))
    rows.append(("jacobian, vectorised", timed(lambda: mk.jacobian(q)), n))
    rows.append(
        ("jacobian, loop over points", timed(lambda: [mk.jacobian(p) for p in q[:1000]], 1), 1000)
    )
    rows.append(
        (
            "inverse_kinematics, vectorised",
            timed(lambda: mk.inverse_kinematics(x, on_singular="ignore")),
            n,
        )
    )
    traj = np.column_stack([np.sin(np.arange(n) * 1e-3)] * 3)
    rows.append(("compensate (n, 3), Tustin", timed(lambda: mk.compensate(traj, 1e-3, 15, 15)), n))

    print(f"{'operation':<45} {'points':>8} {'total [ms]':>11} {'per point [us]':>15}")
    for name, sec, count in rows:
        print(f"{name:<45} {count:>8d} {1e3 * sec:>11.3f} {1e6 * sec / count:>15.3f}")


if __name__ == "__main__":
    main()
