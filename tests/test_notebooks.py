"""Execute every notebook in notebooks/ top to bottom, and check they are committed clean.

Each notebook runs in a fresh ``python3`` kernel with ``notebooks/`` as its
working directory and ``MPLBACKEND=Agg``; any cell error fails its test.  With
``MK3S_EXECUTED_NOTEBOOKS`` set to a folder, the executed notebook is saved there
with the SHA-256 of its source, and the documentation build uses it instead of
running the notebook again (``docs/conf.py``; ``.ci/run`` sets the variable).
"""

import hashlib
import os
import resource
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
#: Seconds allowed for one cell (the slowest cell, a pole sweep, takes well under a minute).
CELL_TIMEOUT = 600
#: CPU seconds a notebook may use, its kernel and the kernel's worker processes together.
#: CPU time, not wall time, so that a loaded machine does not fail the test; on an idle
#: machine the wall time is at most about the CPU time (issue 14: notebook 02 under 30 s).
#: Notebook 05 (issue 10 item 6) plans two robust gain boxes, its bulk: measured at 27 CPU s;
#: with issue 19's commissioning run on the rigid-body arm (pinocchio; identification of a
#: 16 s log, 8 runs of the arm) 90 CPU s on its branch, 140 CPU s after the merge with the
#: saturating identification's wider delay search (issue 19), the limit the budget keeps.
#: Notebook 02 (issue 14: under 30 s) takes 24-28 CPU s on an idle machine, 31-35 CPU s
#: beside the other xdist worker (its sweep's two worker processes share the two cores): its
#: budget guards against a regression (1.5 x), the speed itself is measured, not asserted.
CPU_BUDGET_S = {"02_compensator_pole_choices.ipynb": 45.0, "05_real_servos.ipynb": 200.0}


def test_notebooks_found():
    assert NOTEBOOKS, f"no notebooks in {NOTEBOOK_DIR}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_committed_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    dirty = [
        i
        for i, cell in enumerate(nb.cells)
        if cell.cell_type == "code" and (cell.get("outputs") or cell.get("execution_count"))
    ]
    assert not dirty, f"{path.name}: code cells {dirty} have outputs or execution counts"


# slow: a notebook runs only by running it, in a kernel (6-40 s each); .ci/run runs this tier
# with MK3S_EXECUTED_NOTEBOOKS set, so the documentation build reuses what it executed.
# One xdist worker runs them all, one kernel at a time: twice a kernel started beside another
# one sat idle while its client waited for a reply (two kernels picking their ports at once
# can take the same one; jupyter_client binds and releases each before the kernel binds it).
@pytest.mark.slow
@pytest.mark.xdist_group("kernels")
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs(path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOK_DIR)}},
    )
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as exc:
        pytest.fail(f"{path.name} failed:\n{exc}", pytrace=False)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the kernel has exited: counted
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    assert cpu > 0.5, f"{path.name}: the kernel's CPU time was not counted ({cpu:.2f} s)"
    print(f"{path.name}: {cpu:.1f} CPU s, {wall:.1f} s wall")
    budget = CPU_BUDGET_S.get(path.name)
    if budget is not None:
        assert cpu < budget, f"{path.name}: {cpu:.1f} CPU s ({wall:.1f} s wall) > {budget} s"
    executed = os.environ.get("MK3S_EXECUTED_NOTEBOOKS")
    if executed:
        nb.metadata["mk3s_source_sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
        Path(executed).mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, Path(executed) / path.name)
    errors = [
        out
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.get("outputs", [])
        if out.get("output_type") == "error"
    ]
    assert not errors, f"{path.name}: error outputs {errors}"
    assert os.environ["MPLBACKEND"] == "Agg"
