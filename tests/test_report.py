"""The PDF report: built once per session (``chapter_report``) and read back with a PDF reader."""

import re

import numpy as np
import pytest
from pypdf import PdfReader

from mk3s_control.cli.app import main
from mk3s_control.config import default_config
from mk3s_control.fileio import MARKER
from mk3s_control.reporting.report import build_report

#: Tests that build a report (the chapter's is built once per session: conftest.py).  Slow:
#: a report is two experiments, 32 model-error runs and ten pages of figures, and what these
#: tests prove is that PDF (its pages, its text, its bytes, its path), which only building
#: it shows.
SLOW = pytest.mark.slow
#: The tests that read the session's chapter report run on one xdist worker, which builds it
#: once (``--dist loadgroup`` in pyproject.toml).
CHAPTER_REPORT = pytest.mark.xdist_group("chapter_report")


def _text(path):
    return "\n".join(page.extract_text() for page in PdfReader(path).pages)


@SLOW
@CHAPTER_REPORT
def test_pages_and_metrics_in_the_text(chapter_report):
    reader = PdfReader(chapter_report.path)
    n = len(reader.pages)
    assert n >= 13  # 13 kinds of page; long tables continue on more
    from mk3s_control import __version__
    from mk3s_control.outputs.metadata import config_digest

    footer = f"mk3s_control {__version__} | configuration {config_digest(default_config())}"
    for k, page in enumerate(reader.pages, start=1):
        page_text = " ".join(page.extract_text().split())
        assert f"page {k} of {n}" in page_text, k
        assert footer in page_text, k
    text = _text(chapter_report.path)
    from mk3s_control.closedloop.experiment import run_experiment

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
        "Corners and saturation intervals",
        "Joint angles and velocities",
        "Taught data u",
    ):
        assert heading in text, heading
    assert "the chapter's experiment (Munasinghe & Nakamura, sec. 4)" in text
    assert "Changed from the chapter's experiment" not in text
    # the default compensator is the model inverse (T = 1): the notes say so, and quote no
    # overshoot of Goto's T, which this configuration does not use
    words = " ".join(text.split())
    assert "The model inverse (inverse) makes the nominal chain follow the plan (T = 1)" in words
    assert "overshoots a unit step" not in words
    # the planner's margins against toppra are round-off: printed as such, the same on every
    # machine (issue 17: +4.1e-14 here, +3.2e-14 there, and the committed PDF changed)
    for what in ("max |qdd|/limit - 1", "max speed/bound - 1"):
        assert words.count(f"{what}: planner < 1e-9,") == 2, what


@SLOW
@CHAPTER_REPORT
def test_cli_progress_and_atomic_output(chapter_report):
    err = chapter_report.stderr
    steps = re.findall(r"^(?:mk3s-control: )?\[(\d+)/(\d+)\]", err, re.M)
    total = int(steps[0][1])
    assert [int(k) for k, _ in steps] == list(range(1, total + 1))
    assert all(int(n) == total for _, n in steps)
    assert chapter_report.path.read_bytes().startswith(b"%PDF")
    # the missing folder "sub" was created, and only the PDF is in it (atomic write), beside
    # the output rule's record of who wrote it (fileio.MARKER)
    names = sorted(p.name for p in chapter_report.path.parent.iterdir())
    assert names == sorted([chapter_report.path.name, MARKER])


def test_bad_path_is_refused_before_any_work(tmp_path, capsys):
    assert main(["report", "-o", str(tmp_path / "x.txt")]) == 2
    assert "must end in .pdf" in capsys.readouterr().err
    assert not (tmp_path / "x.txt").exists()


@SLOW
@CHAPTER_REPORT
def test_deterministic_and_without_timestamps(chapter_report, tmp_path, monkeypatch):
    # Render the pages again from the numbers the session's build computed (replayed, not
    # recomputed: the numeric steps are what takes the time) and compare the bytes: the PDF
    # carries no timestamp or random id.  The numbers themselves are deterministic by
    # construction (fixed seeds); the "bitwise" tests check two computations agree.
    from mk3s_control.closedloop import experiment
    from mk3s_control.closedloop import model_error as robustness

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
    steps = []
    again = build_report(
        default_config(), tmp_path / "again.pdf", progress=lambda *a: steps.append(a)
    )
    assert again.read_bytes() == chapter_report.path.read_bytes()
    # a callable progress gets (step, steps, what) for every step, in order
    total = steps[0][1]
    assert [k for k, _, _ in steps] == list(range(1, total + 1))
    assert all(n == total and what for _, n, what in steps)


def _overshoot_text(kp, kv, mu, gamma):
    import control

    from mk3s_control import tracking_tf

    t = np.linspace(0, 2, 200001)
    return f"{control.step_info(tracking_tf(kp, kv, mu, mu, gamma), T=t)['Overshoot']:.1f} %"


@SLOW
def test_report_of_my_config_is_its_own_and_leaves_the_chapter_report_alone(tmp_path, monkeypatch):
    # `report my.toml` without -o: my.pdf beside my.toml; reports/seed-experiment.pdf untouched
    from mk3s_control.config import config_to_toml

    monkeypatch.chdir(tmp_path)
    seed = tmp_path / "reports" / "seed-experiment.pdf"
    seed.parent.mkdir()
    seed.write_bytes(b"the committed report")
    text = config_to_toml().replace("-60.0, -60.0", "-120.0, -120.0")
    text = text.replace("sample_time = 0.001", "sample_time = 0.002")
    text = text.replace('kind = "inverse"', 'kind = "goto"')  # the poles are Goto's
    (tmp_path / "cfg").mkdir()
    (tmp_path / "cfg" / "my.toml").write_text(text)
    assert main(["report", "-q", "cfg/my.toml"]) == 0
    assert seed.read_bytes() == b"the committed report"
    out = tmp_path / "cfg" / "my.pdf"
    words = " ".join(_text(out).split())
    assert "'my.toml', the chapter's experiment with 3 key(s) changed" in words
    assert "the chapter's experiment (Munasinghe" not in words
    assert f"overshoots a unit step by {_overshoot_text(15, 15, -120, -200)}" in words
    assert "10.6 %" not in words  # the chapter's overshoot, which this configuration does not have
    # a key the user set is not an assumption any more; one left at its default still is
    assert "sample_time 0.002 s" in words and "sample_time*" not in words
    assert "link_lengths* (0.1, 0.25, 0.25) m" in words
    assert "compensator.regulator_poles = [-120.0, -120.0]" in words


@SLOW
def test_comparison_report_labels_configurations_by_file_name(tmp_path, monkeypatch):
    from mk3s_control.closedloop.experiment import run_experiment
    from mk3s_control.config import config_to_toml, load_config

    monkeypatch.chdir(tmp_path)
    base = config_to_toml().replace('kind = "inverse"', 'kind = "goto"')  # Goto's poles
    (tmp_path / "slow.toml").write_text(base.replace("-60.0, -60.0", "-30.0, -30.0"))
    (tmp_path / "fast.toml").write_text(base.replace("-60.0, -60.0", "-120.0, -120.0"))
    assert main(["report", "-q", "slow.toml", "fast.toml", "-o", "cmp.pdf"]) == 0
    reader = PdfReader(tmp_path / "cmp.pdf")
    words = " ".join(_text(tmp_path / "cmp.pdf").split())
    assert "comparison of slow, fast" in words
    assert "compensator.regulator_poles: slow = [-30.0, -30.0]; fast = [-120.0, -120.0]" in words
    for name in ("slow", "fast"):
        m = run_experiment(load_config(tmp_path / f"{name}.toml")).metrics  # recomputed here
        assert f"{1e3 * m.max_contour_error_m:.3f}" in words
        assert f"Notes on {name}" in words
    assert f"overshoots a unit step by {_overshoot_text(15, 15, -30, -200)}" in words
    assert f"page {len(reader.pages)} of {len(reader.pages)}" in words
    assert not (tmp_path / "reports").exists()


@pytest.mark.parametrize(
    "configs, expected",
    [
        ([], "reports/seed-experiment.pdf"),
        (["my.toml"], "my.pdf"),
        (["sub/dir/run.toml"], "sub/dir/run.pdf"),
        (["a.toml", "b.toml"], "mk3s-report.pdf"),
    ],
)
def test_default_report_path(configs, expected):
    from pathlib import Path

    from mk3s_control.reporting.report import default_report_path

    assert default_report_path(configs) == Path(expected)


def test_an_assumption_the_user_set_is_no_longer_starred():
    from mk3s_control.config import Config, config_lines

    default = " ".join(config_lines(default_config()))
    assert "sample_time* 0.001 s" in default and "link_lengths* (0.1, 0.25, 0.25) m" in default
    mine = " ".join(config_lines(Config(sample_time=0.002)))
    assert "sample_time 0.002 s" in mine and "sample_time*" not in mine
    assert "link_lengths* (0.1, 0.25, 0.25) m" in mine


def test_text_pages_continue_long_blocks_and_lose_no_line():
    from mk3s_control.reporting.pages import text_pages

    blocks = [("first", [f"a{i}" for i in range(70)]), ("second", ["b0", "b1"])]
    pages = text_pages("title", blocks)
    mono = [t.get_text() for fig in pages for t in fig.texts if t.get_family() == ["monospace"]]
    assert mono == [f"a{i}" for i in range(70)] + ["b0", "b1"]
    heads = [t.get_text() for fig in pages for t in fig.texts if t.get_weight() == "bold"]
    assert heads[0] == "title" and "first (continued)" in heads and "second" in heads
    assert len(pages) >= 2


@SLOW
@CHAPTER_REPORT
def test_the_learning_page_appears_only_when_the_real_servo_differs(chapter_report, tmp_path):
    from mk3s_control.config import load_config
    from mk3s_control.reporting.report import LEARNING_TRIALS

    # the chapter's servo is its model: nothing to learn, no page
    assert "Learning over trials" not in _text(chapter_report.path)
    example = load_config(
        __import__("pathlib").Path(__file__).parents[1] / "examples" / "real_servo.toml"
    )
    out = build_report(example, tmp_path / "real.pdf", progress=False)
    pages = [" ".join(p.extract_text().split()) for p in PdfReader(out).pages]
    chapter_pages = len(PdfReader(chapter_report.path).pages)
    hits = [k for k, text in enumerate(pages) if "Learning over trials" in text]
    assert len(hits) == 1 and f"{LEARNING_TRIALS} trials on the real servo" in pages[hits[0]]
    # just before the symbolic results, one page more than the chapter's report (whose
    # tables continue on as many pages: the same path and the same number of corners)
    assert "Symbolic results" in pages[hits[0] + 1]
    assert len(pages) == chapter_pages + 1
