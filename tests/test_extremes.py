"""Hypothesis over well-typed extreme values: a clean one-line error or success, never a
traceback of another type, never over the time bound.

Each example changes one key of the chapter's configuration to a value drawn
log-uniformly over many decades (inside what the schema accepts) and runs the whole
pipeline.  ``[simulation] max_samples`` is lowered to 20,000 so that a run either fits
in a few seconds or is refused by the limits before it starts; the time bound is the
test's own (an alarm turns a hang into a failure).  Derandomized: the same examples on
every run, so CI is reproducible.
"""

import signal
import time
import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mk3s_control as mk
from mk3s_control.exceptions import Mk3sError

#: Seconds one example may take: 6 headroom refinements of a 20 s plan at 1 ms took
#: under 8 s on the 2-core CI machine under load; the bound leaves 2x for slower runs.
TIME_BOUND_S = 20.0


def _log(lo, hi):
    return st.floats(min_value=lo, max_value=hi).map(lambda e: 10.0**e)


EXTREMES = st.one_of(
    st.tuples(st.just("planner.sample_time"), _log(-10, 2)),
    st.tuples(st.just("simulation.settle_time"), _log(-6, 9)),
    st.tuples(st.just("planner.via_spacing"), _log(-12, 1)),
    # above ~5 rad/s^2 the headroom refinement runs for a minute and then does not converge
    # (issue 11's rewrite; an xfail row in test_bad_inputs.py): not drawn here
    st.tuples(st.just("servo.max_joint_accel"), _log(-9, 0.5)),
    st.tuples(st.just("servo.position_gain"), _log(-6, 9)),
    st.tuples(st.just("servo.velocity_gain"), _log(-6, 9)),
    st.tuples(st.just("compensator.observer_pole"), _log(-9, 9).map(lambda x: -x)),
    st.tuples(st.just("compensator.regulator_poles"), _log(-9, 9).map(lambda x: [-x, -x])),
    st.tuples(st.just("planner.tolerance"), _log(-12, 0)),
    st.tuples(st.just("planner.conventional_speed"), _log(-9, -0.83)),  # <= v_r 0.15 m/s
    st.tuples(st.just("real_servo.position_gain"), _log(-6, 9)),
)


class _Hung(Exception):
    pass


def _alarm(signum, frame):
    raise _Hung


@settings(
    max_examples=30,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(EXTREMES, st.sampled_from(["proposed", "conventional"]))
def test_extreme_value_is_a_clean_error_or_success_within_the_bound(change, method):
    key, value = change
    base = mk.Config().replace_key("simulation.max_samples", 20_000)
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(int(3 * TIME_BOUND_S))
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # singularity and clamp warnings are not errors
            try:
                cfg = base.replace_key(key, value)
                mk.run_experiment(cfg, method=method)
            except Mk3sError as exc:  # a clean, typed, one-line refusal
                assert "\n" not in str(exc) and str(exc)
    except _Hung:
        pytest.fail(f"{key} = {value!r} ({method}) still running after {3 * TIME_BOUND_S} s")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    elapsed = time.perf_counter() - t0
    assert elapsed < TIME_BOUND_S, f"{key} = {value!r} ({method}) took {elapsed:.1f} s"
