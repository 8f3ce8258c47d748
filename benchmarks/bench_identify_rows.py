"""Benchmark ``mk3s-control identify`` against the rows of its log (``--max-rows``'s default).

The chapter's simulated run (``simulate``'s ``response.csv``), held at rest after the motion
to the row counts of the table; each row times reading the log (bounded by ``--max-rows``)
and the whole command (read, fit, write), in this process.  The cost per row sets
:data:`mk3s_control.cli.identify.DEFAULT_MAX_ROWS` (measured on a shared 2-core machine: 1.3-2.9 ms
a row from 2000 to 25 000 rows).  Plain script; prints a table.  The machine is shared: compare the
rows of one run with each other, not absolute times.
Run: python benchmarks/bench_identify_rows.py [ROWS ...]   (default 2000 4000 8000)
"""

import contextlib
import io
import tempfile
import time
from pathlib import Path

import numpy as np
from _args import parse_counts

from mk3s_control.cli.app import main as cli
from mk3s_control.io.runlog import RunLog, read_run_log, write_run_log


def padded(log: RunLog, rows: int) -> RunLog:
    """The log cut or held at its last sample to ``rows`` rows (the arm at rest)."""
    n = len(log)
    if rows <= n:
        return RunLog(log.t[:rows], log.u[:rows], log.theta[:rows])
    extra = rows - n
    t = np.concatenate([log.t, log.t[-1] + log.sample_time * np.arange(1, extra + 1)])
    u = np.vstack([log.u, np.repeat(log.u[-1:], extra, axis=0)])
    theta = np.vstack([log.theta, np.repeat(log.theta[-1:], extra, axis=0)])
    return RunLog(t, u, theta)


def main(sizes):
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        with contextlib.redirect_stdout(io.StringIO()):
            assert cli(["simulate", "--no-compare", "-o", str(d / "run"), "-q"]) == 0
        base = read_run_log(d / "run" / "response.csv")
        print(f"identify on the chapter's run ({len(base)} rows), held at rest to N rows")
        print(f"{'rows':>8} {'read [s]':>9} {'identify [s]':>13} {'per row [ms]':>13}")
        for rows in sizes:
            path = d / f"log{rows}.csv"
            write_run_log(path, padded(base, rows))
            t0 = time.perf_counter()
            read_run_log(path, max_rows=rows)
            t_read = time.perf_counter() - t0
            t0 = time.perf_counter()
            out = d / f"fit{rows}.toml"
            with contextlib.redirect_stdout(io.StringIO()):  # the fit's lines
                status = cli(["identify", str(path), "-o", str(out), "--max-rows", str(rows)])
            t_fit = time.perf_counter() - t0
            assert status == 0, status
            print(f"{rows:>8} {t_read:>9.2f} {t_fit:>13.2f} {1e3 * t_fit / rows:>13.2f}")


if __name__ == "__main__":
    rows = parse_counts(
        __doc__,
        "rows",
        [2000, 4000, 8000],
        "log rows (default 2000 4000 8000)",
        minimum=1,
        many=True,
    ).rows
    main(rows)
