"""The PDF report: built in a temp dir and read back with a PDF reader."""

import re

import pytest
from pypdf import PdfReader

from mk3s_control.cli import main
from mk3s_control.config import default_config
from mk3s_control.experiment import run_experiment
from mk3s_control.report import build_report


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "r.pdf"
    build_report(default_config(), out, progress=False)
    return out


def _text(path):
    return "\n".join(page.extract_text() for page in PdfReader(path).pages)


def test_pages_and_metrics_in_the_text(report):
    reader = PdfReader(report)
    assert len(reader.pages) == 10
    text = _text(report)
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


def test_deterministic_and_without_timestamps(report, tmp_path):
    again = tmp_path / "again.pdf"
    build_report(default_config(), again, progress=False)
    assert again.read_bytes() == report.read_bytes()
    assert not re.search(rb"/CreationDate|/ModDate", report.read_bytes())


def test_cli_report_progress_and_bad_path(tmp_path, capsys):
    out = tmp_path / "sub" / "x.pdf"
    # stderr is not a terminal here: no progress bar, but -v logs each step
    assert main(["report", "-v", "-o", str(out)]) == 0
    captured = capsys.readouterr()
    assert "[1/12]" in captured.err and "[12/12]" in captured.err
    assert out.exists() and out.read_bytes().startswith(b"%PDF")
    assert main(["report", "-o", str(tmp_path / "x.txt")]) == 2
    assert "must end in .pdf" in capsys.readouterr().err
    assert not (tmp_path / "x.txt").exists()
