"""The README's numbers are the code's: its example outputs and tables, recomputed here.

A README that quotes numbers the code no longer prints misleads the user who copies a
command from it.  Each test below runs what the README says it ran and compares the text
at the precision it is printed with (``tests/printed.py``): the words verbatim, each
number within one unit in its last printed digit (its last digits are the CPU's).
"""

import re
from pathlib import Path

import numpy as np
import pytest
from printed import assert_same_printout, matches_printed

import mk3s_control as mk
from mk3s_control.cli.app import main

README = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")


def _block(command: str) -> str:
    """The text of the README's example output that starts with ``$ <command>``."""
    m = re.search(r"```text\n\$ " + re.escape(command) + r"\n(.*?)```", README, re.S)
    assert m, f"README has no example output of {command!r}"
    return m.group(1)


def _row(first_cell: str) -> list[str]:
    """The cells of the README table row whose first cell is ``first_cell``."""
    for line in README.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[0] == first_cell:
            return cells
    raise AssertionError(f"README has no table row {first_cell!r}")


def test_the_simulate_example_is_what_simulate_prints(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # the example writes to ./results
    assert main(["simulate"]) == 0
    assert_same_printout(capsys.readouterr().out, _block("mk3s-control simulate"))


def test_the_models_example_is_what_models_prints(capsys):
    assert main(["models"]) == 0
    assert_same_printout(capsys.readouterr().out, _block("mk3s-control models"))


def test_the_literal_reading_saturates_as_the_readme_says():
    # "accel_headroom = "none" ... (with the inverse: demand up to 1.48 times the limit,
    # joint 3 saturated 46 % of the time; with Goto: 5.6 times, 55 %, 2.7 mm)"; the speed
    # headroom does not change these (the literal reading plans no closed-loop check)
    text = " ".join(README.split())
    cases = (("inverse", "1.48", "46", None), ("goto", "5.6", "55", "2.7"))
    for kind, demand, share, error in cases:
        for speed in ("auto", "none"):
            m = mk.run_experiment(
                mk.Config(kind=kind, accel_headroom="none", speed_headroom=speed)
            ).metrics
            assert matches_printed(max(m.max_demand_over_limit), demand)
            assert matches_printed(100 * m.saturated_fraction[2], share)
            if error is not None:
                assert matches_printed(1e3 * m.max_contour_error_m, error)
        assert f"demand up to {demand} times the limit" in text or f"{demand} times" in text


@pytest.mark.parametrize(
    "label, budget",
    [('`"none"` (the chapter)', "none"), ("`0.3`", 0.3), ('`"auto"`', "auto")],
)
def test_the_error_budget_table(label, budget):
    _, share, motion, planned, closed = _row(label)
    res = mk.run_experiment(mk.Config(error_budget=budget))
    assert matches_printed(res.plan.servo_share, share), res.plan.servo_share
    assert matches_printed(res.metrics.motion_time_s, motion)
    assert matches_printed(1e3 * res.plan.constraints.max_deviation, planned)
    assert matches_printed(1e3 * res.metrics.max_contour_error_m, closed)


def test_the_automatic_corner_speed_paragraph():
    # "With the chapter's 1 mm tolerance the motion takes 5.726 s instead of 5.748 s; with
    # rho = 5 mm, 5.484 s instead of 6.945 s"
    text = " ".join(README.split())
    m = re.search(
        r"tolerance the motion takes (\S+) s instead of (\S+) s; with rho = 5 mm, "
        r"(\S+) s instead of (\S+) s",
        text,
    )
    assert m, "README has no automatic corner speed paragraph"
    printed = iter(m.groups())
    for rho in (1e-3, 5e-3):
        for corner in ("auto", 0.02):
            cfg = mk.Config(tolerance=rho, corner_speed=corner)
            assert matches_printed(mk.run_experiment(cfg).metrics.motion_time_s, next(printed))


# slow: 16 real servos per compensator kind, each planned and simulated; the table is those
# numbers.  They are the chapter report's (its page "Compensators under model error"), so
# this test reads the rows the session's report computed (conftest.py's chapter_report)
@pytest.mark.slow
@pytest.mark.xdist_group("chapter_report")
def test_the_compensators_under_model_error_table(chapter_report):
    from mk3s_control.reporting.report import ROBUST_SAMPLES, ROBUST_SEED, ROBUST_SPREAD

    assert (ROBUST_SAMPLES, ROBUST_SPREAD, ROBUST_SEED) == (16, 0.2, 0)  # as the README says
    calls = [c for c in chapter_report.calls if c[0] == "compare_compensators"]
    assert len(calls) == 1
    _, args, kwargs, rows = calls[0]
    # the call the README's table describes: the chapter's configuration, these draws
    assert args == (mk.default_config(),)
    assert kwargs == {"samples": ROBUST_SAMPLES, "spread": ROBUST_SPREAD, "seed": ROBUST_SEED}
    for kind in mk.choices.COMPENSATOR_KINDS:
        rr = [r for r in rows if r.kind == kind]
        nominal = next(r for r in rr if r.sample == 0)
        perturbed = [r for r in rr if r.sample > 0]
        assert len(perturbed) == ROBUST_SAMPLES
        errors = 1e3 * np.array([r.max_contour_error_m for r in perturbed])
        label = next(
            line.split("|")[1].strip()
            for line in README.splitlines()
            if line.startswith(f"| `{kind}`")
        )
        cells = _row(label)
        assert matches_printed(nominal.motion_time_s, cells[1])
        assert matches_printed(1e3 * nominal.max_contour_error_m, cells[2])
        assert matches_printed(np.median(errors), cells[3])
        assert matches_printed(max(errors.max(), 1e3 * nominal.max_contour_error_m), cells[4])
        saturating = sum(r.saturated_fraction > 0 for r in perturbed)
        assert cells[5] == f"{saturating}/{ROBUST_SAMPLES}"


def test_the_broken_promise_example(tmp_path, monkeypatch, capsys):
    block = _block(
        "mk3s-control simulate unequal.toml --no-compare     "
        "# [real_servo] position_gain = [12, 15, 18]"
    )
    warning = block.splitlines()[-1]
    monkeypatch.chdir(tmp_path)
    (tmp_path / "unequal.toml").write_text("[real_servo]\nposition_gain = [12, 15, 18]\n")
    assert main(["simulate", "unequal.toml", "--no-compare"]) == 0
    assert_same_printout(capsys.readouterr().err, warning + "\n")


def test_the_conventional_plans_demand_with_either_compensator():
    # "Its demand of 345-431 times the limit ... with Goto's compensator, a filter, the same plan
    # demands 22-28 times the limit"
    text = " ".join(README.split())
    inverse = mk.run_experiment(method="conventional").metrics.max_demand_over_limit
    goto = mk.run_experiment(mk.Config(kind="goto"), method="conventional")
    demand = goto.metrics.max_demand_over_limit
    for phrase, values in (("Its demand of", inverse), ("the same plan demands", demand)):
        m = re.search(re.escape(phrase) + r" (\d+)-(\d+) times the limit", text)
        assert m, f"README has no {phrase!r} ... times the limit"
        assert matches_printed(min(values), m[1]) and matches_printed(max(values), m[2]), values


# slow: five robust plans, each checked on its 65 servos and searched between the corners;
# the table is those numbers, so nothing cheaper prints it (the rows are shared with
# test_robust.py's test_motion_time_non_decreasing_in_g: conftest.py's price_rows)
@pytest.mark.slow
@pytest.mark.xdist_group("price_table")
def test_the_gain_uncertainty_price_table(price_rows):
    gains = (0.0, 0.05, 0.1, 0.15, 0.2)
    rows = price_rows
    assert [r.gain_uncertainty for r in rows] == list(gains)
    for g, r in zip(gains, rows, strict=True):
        label = 'g = 0 (`"none"`)' if g == 0 else f"g = {g:g}"
        cells = _row(label)
        assert r.covered
        assert matches_printed(r.motion_time_s, cells[1])
        assert matches_printed(r.slowdown, cells[2])
        assert matches_printed(1e3 * r.worst_contour_error_m, cells[3])
        assert matches_printed(r.worst_demand_ratio, cells[4])
    m = re.search(r"makes the motion (\S+) s", " ".join(README.split()))
    assert m and matches_printed(rows[2].motion_time_s, m[1])
