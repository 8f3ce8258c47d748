"""The one rule for floating-point slack (issue 17), and printed numbers at their precision.

A promise (acceleration, speed, tolerance) counts as kept within a relative slack: 1e-12
for planned quantities, 1e-6 for simulated ones (``mk3s_control.slack``).  The checks, the
warnings and the tests all use it; these tests hold the rule itself, the warning it spares
(a corner 3.4e-7 above ``v_t`` on a held-out contour warned "0.02 m/s > v_t 0.02 m/s"),
and the README helper of ``tests/printed.py``.
"""

import dataclasses
import math

import numpy as np
import pytest
from printed import assert_same_printout, matches_printed, numbers

from mk3s_control.closedloop.experiment import run_experiment
from mk3s_control.closedloop.promises import promise_violations
from mk3s_control.slack import PLAN_RTOL, ROUNDOFF, SIM_RTOL, format_excess, within


@pytest.mark.parametrize(
    ("value", "bound", "rtol", "kept"),
    [
        (0.02000000000000028, 0.02, PLAN_RTOL, True),  # issue 17: the chapter's plan here
        (0.02 * (1 + 2e-12), 0.02, PLAN_RTOL, False),
        (0.0200000067, 0.02, PLAN_RTOL, False),  # a simulated corner: past the plan's slack,
        (0.0200000067, 0.02, SIM_RTOL, True),  # within the simulation's
        (0.02 * (1 + 2e-6), 0.02, SIM_RTOL, False),
        (0.019, 0.02, PLAN_RTOL, True),
        (1.0, 1.0, 0.0, True),  # the bound itself, with no slack
        (math.nan, 1.0, SIM_RTOL, False),  # a missing value keeps nothing
        ([0.5, 1.0 + 5e-13], 1.0, PLAN_RTOL, True),  # arrays: every element
        ([0.5, 1.0 + 5e-12], 1.0, PLAN_RTOL, False),
        (np.array([1.0, 2.0]), np.array([1.0, 1.9]), SIM_RTOL, False),  # broadcast bounds
    ],
)
def test_within_is_value_at_most_bound_times_one_plus_the_slack(value, bound, rtol, kept):
    assert within(value, bound, rtol) is kept


def test_the_slacks_are_ordered_and_the_round_off_threshold_between_them():
    assert 0 < PLAN_RTOL < ROUNDOFF < SIM_RTOL < 1e-3


@pytest.mark.parametrize(
    ("excess", "text"),
    [
        (4.1e-14, "< 1e-9"),  # issue 17: +4.1e-14 on one machine, +3.2e-14 on another
        (-2.2e-16, "< 1e-9"),
        (0.0, "< 1e-9"),
        (9.9e-10, "< 1e-9"),
        (1e-9, "+1.0e-09"),
        (5.8e-4, "+5.8e-04"),
        (-2.2e-7, "-2.2e-07"),
    ],
)
def test_round_off_prints_as_below_1e_9(excess, text):
    assert format_excess(excess) == text


@pytest.fixture(scope="module")
def chapter_run():
    return run_experiment()


def _with_metrics(res, **changes):
    return dataclasses.replace(res, metrics=dataclasses.replace(res.metrics, **changes))


def test_no_warning_for_a_simulated_value_within_the_slack_of_its_bound(chapter_run):
    assert promise_violations(chapter_run) == ()
    inside = _with_metrics(
        chapter_run,
        max_corner_speed_m_per_s=0.0200000067,  # the held-out contour's corner
        max_line_speed_m_per_s=0.15 * (1 + 9e-7),
        max_contour_error_m=1e-3 * (1 + 9e-7),
        max_demand_over_limit=(1 + 9e-7, 0.5, 0.5),
    )
    assert promise_violations(inside) == ()


def test_a_warning_past_the_slack_prints_digits_that_show_the_excess(chapter_run):
    past = _with_metrics(
        chapter_run,
        max_corner_speed_m_per_s=0.02 * (1 + 3e-6),
        max_line_speed_m_per_s=0.15 * (1 + 3e-6),
        max_contour_error_m=1e-3 * (1 + 3e-6),
        max_demand_over_limit=(0.5, 1 + 3e-6, 0.5),
    )
    text = "; ".join(promise_violations(past))
    assert text == (
        "max contour error 1.000003 mm > tolerance 1 mm (x1.000003); joints j2 saturate "
        "(demand up to 1.000003 x the limit, 0 % of the time); line speed 0.1500004 m/s > "
        "v_r 0.15 m/s; corner speed 0.0200001 m/s > v_t 0.02 m/s"
    )


# ------------------------------------------------------------------ tests/printed.py
@pytest.mark.parametrize(
    ("value", "printed", "ok"),
    [
        ("17.735", "17.734", True),  # issue 17: the fit's fifth digit on this machine
        (17.7345, "17.734", True),
        ("17.736", "17.734", False),
        ("17.733", "17.734", True),
        ("13.001", "13", True),  # %g drops trailing zeros: the unit is the printed one
        ("13.53", "13.528", False),  # 13.530 is two units off
        (0.9994, "0.999", True),
        (0.9979, "0.999", False),
        ("1.05e-05", "1.04e-05", True),
        ("1.06e-05", "1.04e-05", False),
        (46.4, "46", True),
        (47.2, "46", False),
    ],
)
def test_a_printed_number_matches_within_one_unit_of_its_last_digit(value, printed, ok):
    assert matches_printed(value, printed) is ok


def test_numbers_are_split_from_names_ranges_and_ratios():
    text, found = numbers("j1/j3 saturate 17.73 (17.499-17.734) x2.38, mk3s-control -60 1e-9")
    assert found == ["17.73", "17.499", "17.734", "2.38", "-60", "1e-9"]
    assert text[0] == "j1/j3 saturate " and text[3] == ") x"


def test_a_printout_compares_its_words_exactly_and_its_numbers_by_their_last_digit():
    readme = "2     13.528 (13-13.528)       17.73 (17.499-17.734)    3 (0-3)\n"
    assert_same_printout(
        "2     13.528 (13-13.528)       17.73 (17.499-17.735)    3 (0-3)\n", readme
    )
    with pytest.raises(AssertionError, match="off by more than one unit"):
        assert_same_printout(
            "2     13.528 (13-13.528)       17.73 (17.499-17.737)    3 (0-3)\n", readme
        )
    with pytest.raises(AssertionError, match="the text differs"):
        assert_same_printout(
            "2     13.528 (13-13.528)       17.73 (17.499-17.734)    3 (1-3) \n", readme
        )
