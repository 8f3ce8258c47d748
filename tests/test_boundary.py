"""Validation at the boundary only (issue 18 item 3).

``Config``, the public functions and the command line check what they are
given; inside a run, functions take validated types (frozen dataclasses,
read-only arrays) and do not check them again.  Measured here: every
function of :mod:`mk3s_control.validation` is wrapped to record who called
it, and a whole run of the pipeline on a validated configuration is
watched.  The only entries allowed are the constructors of values the run
itself computes (a plan's :class:`~mk3s_control.trajectory.Trajectory`, a
planned piece's duration): new values, never a re-check of a validated one.
"""

import collections
import inspect
import sys
from pathlib import Path

import numpy as np
import pytest

import mk3s_control as mk
from mk3s_control import validation
from mk3s_control.closedloop import headroom
from mk3s_control.closedloop.experiment import run_experiment
from mk3s_control.closedloop.simulate import simulate_servos

ROOT = Path(__file__).resolve().parents[1]
#: Where the package is installed (the repository, or site-packages in a non-editable install).
SITE = Path(mk.__file__).resolve().parents[1]
#: (file, function) of the constructors of values computed inside a run.
NEW_VALUES = {
    ("mk3s_control/trajectory.py", "__post_init__"),  # the planner's output
    ("mk3s_control/planner/merge.py", "__init__"),  # a planned piece's duration
    # the objective path built from the configuration's points: where its reachability and
    # singularities are first checked (the configuration checks numbers, not geometry)
    ("mk3s_control/planner/path.py", "__post_init__"),
}
#: The python-control models of a servo chain (closedloop.headroom's L1 norm of h_T): built
#: through the public model constructors, which take raw gains and poles and check them, once
#: per servo and process (cached), not once per plan.
CACHED_MODELS = {
    ("mk3s_control/models/servo.py", "_gains"),
    ("mk3s_control/models/compensator.py", "_check"),
    ("mk3s_control/params.py", "__post_init__"),  # the poles, in compensator._check
}


@pytest.fixture
def entries(monkeypatch):
    """Record (file, function) of every call into validation from outside it."""
    seen = collections.Counter()
    here = validation.__file__
    for name, fn in inspect.getmembers(validation, inspect.isfunction):
        if fn.__module__ != validation.__name__:
            continue

        def wrapped(*args, _fn=fn, **kwargs):
            caller = sys._getframe(1)
            if caller.f_code.co_filename != here:
                path = Path(caller.f_code.co_filename).resolve()
                rel = path.relative_to(SITE).as_posix() if SITE in path.parents else str(path)
                seen[(rel, caller.f_code.co_name)] += 1
            return _fn(*args, **kwargs)

        monkeypatch.setattr(validation, name, wrapped)
    return seen


def test_the_watch_sees_a_re_check(entries):
    # a public function given raw arrays is a boundary: it checks, and the watch sees it
    u = np.zeros((10, 3))
    simulate_servos(u, 1e-3, 15.0, 15.0, 0.72)
    assert ("mk3s_control/closedloop/simulate.py", "_check_inputs") in entries


@pytest.mark.parametrize(
    "changes, method",
    [
        ({}, "proposed"),
        ({}, "conventional"),
        ({"kind": "goto"}, "proposed"),
        ({"kind": "zpetc"}, "proposed"),
        ({"kind": "none", "accel_headroom": "none", "speed_headroom": "none"}, "proposed"),
    ],
)
def test_a_run_checks_only_the_values_it_computes(entries, changes, method):
    config = mk.default_config().replace(**changes) if changes else mk.default_config()
    headroom.clear_cache()  # the first run in a process, whatever ran before
    entries.clear()
    run_experiment(config, method)
    assert set(entries) <= NEW_VALUES | CACHED_MODELS, sorted(set(entries) - NEW_VALUES)
    entries.clear()
    run_experiment(config, method)  # the chain models are cached now
    assert set(entries) <= NEW_VALUES, sorted(set(entries) - NEW_VALUES)


def test_a_run_on_a_real_servo_checks_only_the_values_it_computes(entries):
    config = mk.load_config(ROOT / "examples" / "real_servo.toml")
    headroom.clear_cache()
    entries.clear()
    run_experiment(config)
    assert set(entries) <= NEW_VALUES | CACHED_MODELS, sorted(set(entries) - NEW_VALUES)


@pytest.mark.slow
def test_a_robust_plan_checks_only_the_values_it_computes(entries):
    config = mk.default_config().replace_key("planner.gain_uncertainty", 0.05)
    headroom.clear_cache()
    entries.clear()
    run_experiment(config)
    assert set(entries) <= NEW_VALUES | CACHED_MODELS, sorted(set(entries) - NEW_VALUES)
