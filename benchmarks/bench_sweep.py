"""Benchmark a parameter sweep on the chapter's experiment: serial vs processes vs Dask.

The sweep is examples/sweep_poles.toml cut to N draws (3 regulator-pole
settings x N draws of +-10 % Kp/Kv model error), written to a temporary
directory.  Each mode starts cold (the L1 norms of the three pole sets are
computed once per process), and the times include starting the process pool;
the Dask LocalCluster is started before the clock (a cluster is a
long-lived service).  The machine is shared: compare the rates measured in
one run, not absolute numbers.
Run: python benchmarks/bench_sweep.py [N]   (default N = 40, 120 settings)
"""

import tempfile
import time
from pathlib import Path

from _args import parse_counts

from mk3s_control.closedloop.headroom import clear_cache
from mk3s_control.sweep import load_sweep_spec, run_sweep, sweep_spec

SPEC = Path(__file__).resolve().parents[1] / "examples" / "sweep_poles.toml"


def main(samples=40):
    base = load_sweep_spec(SPEC)
    spec = sweep_spec(
        {
            "samples": samples,
            "seed": base.seed,
            "parameter": [
                {
                    "name": p.name,
                    **({"values": list(p.args)} if not p.random else {p.kind: list(p.args)}),
                    "relative": p.relative,
                }
                for p in base.parameters
            ],
        }
    )
    n = len(spec)
    print(f"{n} settings of {SPEC.name} (3 pole settings x {samples} draws)")
    print(f"{'mode':<34} {'time [s]':>9} {'settings/s':>11} {'speed-up':>9}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        clear_cache()
        t0 = time.perf_counter()
        ref = run_sweep(spec, Path(tmp) / "serial", workers=1, summary=False)
        rows.append(("serial (workers=1)", time.perf_counter() - t0))
        t0 = time.perf_counter()
        par = run_sweep(spec, Path(tmp) / "procs", workers=2, summary=False)
        rows.append(("processes (--workers 2)", time.perf_counter() - t0))
        try:
            from distributed import LocalCluster
        except ImportError:
            print("(dask[distributed] not installed: no Dask row)")
            dask = None
        else:
            with LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster:
                t0 = time.perf_counter()
                dask = run_sweep(
                    spec, Path(tmp) / "dask", scheduler=cluster.scheduler_address, summary=False
                )
                rows.append(("Dask LocalCluster (2 workers)", time.perf_counter() - t0))
        same = ref.rows == par.rows and (dask is None or dask.rows == ref.rows)
    t_serial = rows[0][1]
    for name, t in rows:
        print(f"{name:<34} {t:>9.2f} {n / t:>11.2f} {t_serial / t:>9.2f}")
    print(f"identical results in every mode: {same}")


if __name__ == "__main__":
    args = parse_counts(
        __doc__, "samples", 40, "model-error draws per pole setting (default 40)", minimum=1
    )
    main(args.samples)
