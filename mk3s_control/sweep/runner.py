"""Running a sweep: one setting at a time, in local processes or on Dask; resumable output.

:func:`run_sweep` evaluates :func:`evaluate_setting` for every setting not
yet in the output directory, appends each finished row to ``results.csv``
and rewrites the file in setting order at the end (or on Ctrl-C).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from mk3s_control.config.schema import is_real
from mk3s_control.exceptions import Mk3sError
from mk3s_control.fileio import atomic_write_text, check_writable, folder_lock
from mk3s_control.slack import SIM_RTOL, within
from mk3s_control.sweep.parse import load_sweep_spec, sweep_spec
from mk3s_control.sweep.results import (
    RESULTS_FILE,
    SweepResult,
    append_line,
    canonical_row,
    parse_lines,
    row_line,
    write_sorted,
)
from mk3s_control.sweep.spec import (
    JOINTS,
    METRIC_COLUMNS,
    Setting,
    SweepError,
    SweepSpec,
    setting_config,
)

if TYPE_CHECKING:
    import distributed

__all__ = ["SweepInterrupted", "evaluate_setting", "run_sweep"]

_FINGERPRINT = "sweep.json"
_SUMMARY = "summary.pdf"
#: Lock file of a sweep's output directory (holds the running sweep's pid).
_LOCK = ".mk3s-sweep.lock"


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep; ``results.csv`` holds every setting finished so far.

    Parameters
    ----------
    done, total : int
        Settings in ``results.csv`` and settings of the sweep.
    path : pathlib.Path or None
        The results file (``None`` for an in-memory sweep).
    """

    def __init__(self, done: int, total: int, path: Path | None) -> None:
        super().__init__(f"{done} of {total} settings done")
        self.done, self.total, self.path = done, total, path


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def evaluate_setting(setting: Setting) -> dict:
    """Run the pipeline for one setting and return its row (the per-setting work of a sweep).

    A pure function of ``setting``: serial, process-parallel and Dask runs
    call it alike.  Any exception becomes an error row; warnings are
    recorded in the row, never raised.

    Parameters
    ----------
    setting : Setting
        From :meth:`SweepSpec.settings`.

    Returns
    -------
    dict
        Column -> value, keys as in :attr:`SweepSpec.columns` (without a
        ``sample`` key for pure grids): ``status`` is ``"ok"`` or
        ``"error"``; metrics are floats (``nan`` where undefined or on
        error), ``feasible`` a bool.

    See Also
    --------
    mk3s_control.closedloop.experiment.run_experiment : the pipeline run per setting.
    """
    from mk3s_control.closedloop.experiment import run_experiment

    row = {"id": setting.id, "index": setting.index, **dict(setting.values)}
    metrics = dict.fromkeys(METRIC_COLUMNS, float("nan"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            config = setting_config(setting)
            m = run_experiment(config).metrics
        except Exception as exc:  # noqa: BLE001 - a failed setting is a row, not a crash
            row.update(status="error", **metrics, feasible=False)
            row["error"] = _one_line(f"{type(exc).__name__}: {exc}")
        else:
            d = m.to_dict()
            for key in ("max_accel_over_limit", "max_demand_over_limit", "saturated_fraction"):
                for j, x in zip(JOINTS, d.pop(key), strict=True):
                    d[f"{key}_{j}"] = x
            d["saturation_interval_count"] = len(d.pop("saturation_intervals"))
            d["tolerance_m"] = config.planner.tolerance
            for key in METRIC_COLUMNS:
                metrics[key] = float("nan") if d[key] is None else float(d[key])
            feasible = within(m.max_demand_over_limit, 1.0, SIM_RTOL) and within(
                m.max_contour_error_m, config.planner.tolerance, SIM_RTOL
            )
            row.update(status="ok", **metrics, feasible=bool(feasible), error="")
    msgs = dict.fromkeys(_one_line(f"{w.category.__name__}: {w.message}") for w in caught)
    row["warnings"] = "; ".join(msgs)
    return row


# --------------------------------------------------------------------------- run


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _check_output(out: Path, spec: SweepSpec, force: bool):
    """Return (rows already done, results text needs rewrite); writes nothing."""
    if out.exists() and not out.is_dir():
        raise SweepError(f"output path exists and is not a directory: {str(out)!r}")
    if not out.exists():
        return [], False
    fp = out / _FINGERPRINT
    if not fp.exists():
        if any(p.name != _LOCK for p in out.iterdir()) and not force:
            raise SweepError(
                f"output directory {str(out)!r} is not empty and holds no sweep "
                f"({_FINGERPRINT} missing); use --force to write into it"
            )
        return [], False
    try:
        old = json.loads(fp.read_text(encoding="utf-8")).get("fingerprint")
    except (OSError, ValueError, AttributeError):
        old = None
    if old != spec.fingerprint:
        if not force:
            raise SweepError(
                f"{str(out)!r} holds results of a different sweep spec (fingerprint {old} "
                f"!= {spec.fingerprint}); use --force to discard them"
            )
        return [], False
    res = out / RESULTS_FILE
    if not res.exists():
        return [], False
    header, rows, dropped = parse_lines(res.read_text(encoding="utf-8"), spec.columns)
    if header is not None and header != list(spec.columns):
        if not force:
            raise SweepError(
                f"{str(res)!r} has other columns than this sweep writes; use --force to discard it"
            )
        return [], False
    ids = {s.id for s in spec.settings()}
    unique: dict[str, dict] = {}
    for r in rows:
        if r["id"] in ids:
            unique.setdefault(r["id"], r)
    return list(unique.values()), dropped > 0 or len(unique) != len(rows)


def _connect(scheduler, timeout):
    try:
        from distributed import Client
    except ImportError:
        raise SweepError(
            "--scheduler needs Dask: pip install 'mk3s_control[dask]' "
            "(dask[distributed] >= 2023.1)"
        ) from None
    try:
        return Client(scheduler, timeout=timeout)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise SweepError(
            f"cannot reach the Dask scheduler at {scheduler!r} within {timeout:g} s: "
            f"{_one_line(exc)}"
        ) from None


#: Seconds between a worker's checks that its parent is alive.
_WATCH_INTERVAL = 0.25


def _watch_parent(parent: int) -> None:  # pragma: no cover - runs in the worker processes
    """End this worker at once when its parent is gone (kill -9, SIGTERM, a crash)."""
    import signal
    import time

    while True:
        time.sleep(_WATCH_INTERVAL)
        if os.getppid() != parent:  # re-parented: the sweep that started us died
            os.kill(os.getpid(), signal.SIGKILL)  # at once: no pool or atexit cleanup to wait for


def _worker_init(parent: int):  # pragma: no cover - runs in the worker processes
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is handled by the parent
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def _one_blas_thread():
    """Let spawned workers inherit one BLAS/OpenMP thread each (unless the user set them).

    N workers with multi-threaded BLAS each oversubscribe the cores; measured
    on 2 cores, two such workers were slower than one process.  Dask's
    workers limit the threads the same way.
    """
    added = [k for k in _THREAD_VARS if k not in os.environ]
    for k in added:
        os.environ[k] = "1"
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def _iterate(todo, workers, client):
    """Yield rows of ``todo`` as they finish (any order)."""
    if client is not None:
        from distributed import as_completed as dask_as_completed

        futures = client.map(evaluate_setting, todo, key=[f"mk3s-sweep-{s.id}" for s in todo])
        try:
            for fut in dask_as_completed(futures):
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker
                    raise SweepError(
                        f"a Dask task failed ({_one_line(exc)}); the settings finished so far "
                        "are kept, rerun to resume"
                    ) from None
                yield row
        finally:
            client.cancel([f for f in futures if not f.done()])
        return
    if workers == 1:
        for s in todo:
            yield evaluate_setting(s)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    finished = False
    try:
        with _one_blas_thread():  # the workers are spawned while submitting
            futures = [pool.submit(evaluate_setting, s) for s in todo]
        for fut in as_completed(futures):
            try:
                row = fut.result()
            except BrokenProcessPool:
                raise SweepError(
                    "a worker process died; the settings finished so far are kept, rerun to resume"
                ) from None
            yield row
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:
            _stop_pool(pool)


def _stop_pool(pool) -> None:
    """Stop a process pool at once (Ctrl-C or an error): cancel the queue, end the workers.

    A graceful ``shutdown(wait=True)`` after a KeyboardInterrupt in the
    middle of ``as_completed`` was seen to hang at exit, joining workers
    that never got their stop signal; the workers only ever compute pure
    settings, so ending them loses nothing that was recorded.
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=5)


def run_sweep(
    spec: SweepSpec | dict | str | os.PathLike[str],
    output: str | os.PathLike[str] | None = None,
    *,
    workers: int | None = 1,
    scheduler: str | None = None,
    client: distributed.Client | None = None,
    force: bool = False,
    progress: bool = False,
    connect_timeout: float = 5.0,
    summary: bool = True,
    max_settings: int | None = None,
) -> SweepResult:
    """Run every setting of a sweep; optionally write (and resume) ``output``.

    Parameters
    ----------
    spec : SweepSpec, dict, str or os.PathLike
        The sweep; a dict goes through :func:`sweep_spec`, a path through
        :func:`load_sweep_spec`.
    output : str or os.PathLike, optional
        Directory for ``results.csv``, ``sweep.json`` and ``summary.pdf``;
        settings already in it are skipped (resume).  ``None``: in memory.
    workers : int or None, default 1
        Local processes; 1 runs in this process, ``None`` uses the cores
        available.  Ignored with ``scheduler`` or ``client``.
    scheduler : str, optional
        Address of a Dask distributed scheduler, e.g. ``"tcp://host:8786"``.
    client : distributed.Client, optional
        An existing Dask client (not closed here); not with ``scheduler``.
    force : bool, default False
        Discard results in ``output`` that belong to another spec.
    progress : bool, default False
        Show a tqdm progress bar on stderr (settings done, rate, time left).
    connect_timeout : float, default 5.0
        Seconds to wait for the Dask scheduler.
    summary : bool, default True
        Write ``summary.pdf`` when every setting is done.
    max_settings : int, optional
        Limit on the settings of a spec given as a dict or path (default
        :data:`~mk3s_control.closedloop.limits.DEFAULT_MAX_SETTINGS`).

    Returns
    -------
    SweepResult
        All settings done, in setting order.

    Raises
    ------
    SweepError
        For a bad spec or option, an unreachable scheduler, or an output
        directory holding another spec's results (nothing is written then).
    ParameterError
        If another running sweep holds ``output`` (its lock file names its
        pid; a lock left by a dead sweep is taken over), or ``output``
        cannot be written.
    SweepInterrupted
        On Ctrl-C, after ``results.csv`` was made consistent.
    """
    if isinstance(spec, dict):
        spec = sweep_spec(spec, max_settings=max_settings)
    elif isinstance(spec, (str, os.PathLike)):
        spec = load_sweep_spec(spec, max_settings=max_settings)
    if not isinstance(spec, SweepSpec):
        raise SweepError(f"spec must be a SweepSpec, dict or path, got {type(spec).__name__}")
    if scheduler is not None and client is not None:
        raise SweepError("give either scheduler or client, not both")
    if workers is None:
        workers = _default_workers()
    if not (isinstance(workers, int) and not isinstance(workers, bool)) or workers < 1:
        raise SweepError(f"workers must be an integer >= 1, got {workers!r}")
    if not (is_real(connect_timeout) and connect_timeout > 0):
        raise SweepError(
            f"connect_timeout must be a positive number of s, got {connect_timeout!r}"
        )
    out = None if output is None else Path(output)
    if out is None:
        return _run_locked(
            spec, None, force, workers, scheduler, client, progress, summary, connect_timeout
        )
    check_writable(out)
    _check_output(out, spec, force)  # refuse a foreign folder before creating anything
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        with folder_lock(out, name=_LOCK, what="sweep output directory"):
            return _run_locked(
                spec, out, force, workers, scheduler, client, progress, summary, connect_timeout
            )
    except Mk3sError:
        if created and [p.name for p in out.iterdir()] == [_LOCK]:
            shutil.rmtree(out, ignore_errors=True)  # refused before any work: leave no trace
        raise


def _run_locked(spec, out, force, workers, scheduler, client, progress, summary, timeout):
    settings = spec.settings()
    done_rows, rewrite = ([], False) if out is None else _check_output(out, spec, force)
    own_client = False
    if scheduler is not None:
        client = _connect(scheduler, timeout)
        own_client = True
    try:
        return _run(spec, settings, out, done_rows, rewrite, workers, client, progress, summary)
    finally:
        if own_client:
            client.close()


def _run(spec, settings, out: Path | None, done_rows, rewrite, workers, client, progress, summary):
    columns = spec.columns
    done = {r["id"]: r for r in done_rows}
    fd = None
    res_path: Path | None = None
    if out is not None:
        meta = {
            "fingerprint": spec.fingerprint,
            "settings": len(settings),
            "spec": spec.normalized(),
        }
        atomic_write_text(out / _FINGERPRINT, json.dumps(meta, indent=2) + "\n")
        res_path = out / RESULTS_FILE
        if rewrite or not done or not res_path.exists():
            write_sorted(res_path, done.values(), columns)
        fd = os.open(res_path, os.O_WRONLY | os.O_APPEND)
    todo = [s for s in settings if s.id not in done]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=len(settings),
            initial=len(settings) - len(todo),
            unit="setting",
            desc="sweep",
            file=sys.stderr,
            dynamic_ncols=True,
            disable=None,  # quiet when stderr is not a terminal
        )
    n_new = 0
    complete = False
    try:
        if todo:
            if out is not None and (out / _SUMMARY).exists():
                (out / _SUMMARY).unlink()  # rewritten when every setting is done
            rows_in = _iterate(todo, workers, client)
            try:
                for row in rows_in:
                    line = row_line(row, columns)
                    if fd is not None:
                        append_line(fd, line.encode("utf-8"))
                    done[row["id"]] = canonical_row(line, columns)
                    n_new += 1
                    if bar is not None:
                        bar.update(1)
            finally:
                rows_in.close()  # stops the workers at once on Ctrl-C or an error
        complete = True
    except KeyboardInterrupt:
        raise SweepInterrupted(len(done), len(settings), res_path) from None
    finally:
        if bar is not None:
            bar.close()
        if fd is not None and res_path is not None:  # fd is open on res_path
            os.close(fd)
            try:
                write_sorted(res_path, done.values(), columns)
            except OSError:
                if complete:
                    raise
                # already failing (e.g. a full disk): results.csv keeps its whole rows
    rows = tuple(sorted(done.values(), key=lambda r: r["index"]))
    result = SweepResult(spec=spec, rows=rows, output=out, new=n_new)
    if complete and out is not None and summary:
        from mk3s_control.sweep.plots import write_summary

        write_summary(result, out / _SUMMARY)
    return result
