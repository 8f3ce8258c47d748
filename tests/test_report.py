"""The PDF report: built once per session (``chapter_report``) and read back with a PDF reader."""

import re

import pytest
from pypdf import PdfReader

from mk3s_control.cli import main
from mk3s_control.config import default_config
from mk3s_control.report import build_report

pytestmark = pytest.mark.slow


def _text(path):
    return "\n".join(page.extract_text() for page in PdfReader(path).pages)


def test_pages_and_metrics_in_the_text(chapter_report):
    reader = PdfReader(chapter_report.path)
    assert len(reader.pages) == 10
    text = _text(chapter_report.path)
    from mk3s_control.experiment import run_experiment

    for method in ("proposed", "conventional"):
        m = run_experiment(method=method).metrics
        # the metric values as the title page prints them, computed independently here
        for value in (f"{m.motion_time_s:.3f}", f"{1e3 * m.max_contour_error_m:.3f}"):
            assert value in text, (method, value)
    for heading in (
        "Fig. 6 reproduced",
        "Fig. 7 reproduced",
        "Corners in their planes",
        "Contour error",
        "Goto compensator",
        "Compensators under model error",
        "Against the time-optimal planner",
        "Symbolic results",
    ):
        assert heading in text, heading


def test_cli_progress_and_atomic_output(chapter_report):
    err = chapter_report.stderr
    assert "[1/12]" in err and "[12/12]" in err
    assert chapter_report.path.read_bytes().startswith(b"%PDF")
    # the missing folder "sub" was created, and only the PDF is in it (atomic write)
    assert [p.name for p in chapter_report.path.parent.iterdir()] == [chapter_report.path.name]


def test_bad_path_is_refused_before_any_work(tmp_path, capsys):
    assert main(["report", "-o", str(tmp_path / "x.txt")]) == 2
    assert "must end in .pdf" in capsys.readouterr().err
    assert not (tmp_path / "x.txt").exists()


def test_deterministic_and_without_timestamps(chapter_report, tmp_path, monkeypatch):
    # Render the pages again from the numbers the session's build computed (replayed, not
    # recomputed: the numeric steps are what takes the time) and compare the bytes: the PDF
    # carries no timestamp or random id.  The numbers themselves are deterministic by
    # construction (fixed seeds); the "bitwise" tests check two computations agree.
    from mk3s_control import experiment, robustness

    assert not re.search(rb"/CreationDate|/ModDate", chapter_report.path.read_bytes())
    recorded = chapter_report.calls
    names = [name for name, *_ in recorded]
    assert names.count("run_experiment") >= 2 and "compare_compensators" in names

    def replay(name):
        def wrapper(*args, **kwargs):
            for rec_name, rec_args, rec_kwargs, out in recorded:
                if rec_name == name and rec_args == args and rec_kwargs == kwargs:
                    return out
            raise AssertionError(f"the session's build did not call {name}{args}{kwargs}")

        return wrapper

    monkeypatch.setattr(experiment, "run_experiment", replay("run_experiment"))
    monkeypatch.setattr(robustness, "compare_compensators", replay("compare_compensators"))
    again = build_report(default_config(), tmp_path / "again.pdf", progress=False)
    assert again.read_bytes() == chapter_report.path.read_bytes()
