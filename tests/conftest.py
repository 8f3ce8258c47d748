"""Shared fixtures and parameter tables for the model tests."""

import os

import pytest
from hypothesis import settings

from mk3s_control import DEFAULT_LINK_LENGTHS

#: Gain sets (Kp, Kv) [1/s]: the chapter's, an underdamped and an overdamped
#: servo (damping ratio sqrt(Kv/Kp)/2 = 0.5, 0.29, 1.22).
GAINS = [(15.0, 15.0), (30.0, 10.0), (5.0, 30.0)]

#: Compensator pole sets (mu1, mu2, gamma) [rad/s]: the chapter's, distinct
#: real poles, slow poles, and a complex regulator pair.  (Avoid sets where T's zero
#: -Q/P lands on a pole: (-25, -30, -100) with Kp=5, Kv=30 has its zero at -30 exactly.)
POLES = [
    (-60.0, -60.0, -200.0),
    (-40.0, -80.0, -150.0),
    (-20.0, -35.0, -120.0),
    (complex(-50, 30), complex(-50, -30), -250.0),
]

LINKS = [DEFAULT_LINK_LENGTHS, (0.05, 0.30, 0.20)]


@pytest.fixture(params=GAINS, ids=lambda g: f"Kp{g[0]:g}-Kv{g[1]:g}")
def gains(request):
    return request.param


@pytest.fixture(params=POLES, ids=lambda p: f"mu{p[0]}-{p[1]}-g{p[2]:g}")
def poles(request):
    return request.param


# CI must not fail on a new random example that no one has seen: under CI the property
# tests run a fixed, reproducible set of examples (developers keep random exploration).
settings.register_profile("ci", derandomize=True, database=None)
if os.environ.get("CI"):
    settings.load_profile("ci")


class BuiltReport:
    """The chapter's PDF report as the session built it.

    Attributes: ``path`` (the PDF), ``stderr`` (the CLI's progress lines), ``calls``
    (the results of the numeric steps, in order, as ``(name, args, kwargs, result)``)
    so a test can render the pages again from the same numbers without recomputing them.
    """

    def __init__(self, path, stderr, calls):
        self.path, self.stderr, self.calls = path, stderr, calls


@pytest.fixture(scope="session")
def chapter_report(tmp_path_factory):
    """Build the chapter's report once per session, through the CLI (``mk3s-control report``).

    The report is the slowest thing the suite builds (two experiments, 32 model-error runs,
    ten pages); every test that reads it shares this one build.
    """
    import contextlib
    import io

    from mk3s_control.cli.app import main
    from mk3s_control.closedloop import experiment
    from mk3s_control.closedloop import model_error as robustness

    calls = []

    def recording(name, func):
        def wrapper(*args, **kwargs):
            out = func(*args, **kwargs)
            calls.append((name, args, kwargs, out))
            return out

        return wrapper

    out = tmp_path_factory.mktemp("report") / "sub" / "chapter.pdf"
    err = io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(
            experiment, "run_experiment", recording("run_experiment", experiment.run_experiment)
        )
        mp.setattr(
            robustness,
            "compare_compensators",
            recording("compare_compensators", robustness.compare_compensators),
        )
        with contextlib.redirect_stderr(err):
            status = main(["report", "-v", "-o", str(out)])  # -v: a line per step (no tty)
    assert status == 0, err.getvalue()
    return BuiltReport(out, err.getvalue(), calls)


@pytest.fixture(scope="session")
def price_rows():
    """The robust plan's price table (``price_table`` over ``PRICE_GAINS``), once per session.

    Five robust plans, each checked on its gain box: the README's table and the motion-time
    test read the same rows (mark their tests ``xdist_group("price_table")`` so that one
    worker builds them).
    """
    from mk3s_control.closedloop.robust_price import PRICE_GAINS, price_table
    from mk3s_control.config import default_config

    assert PRICE_GAINS == (0.0, 0.05, 0.1, 0.15, 0.2)  # the README's rows
    return price_table(default_config(), gains=PRICE_GAINS)
