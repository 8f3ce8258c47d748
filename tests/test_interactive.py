"""The pole sliders of notebook 02: the callback, driven without a browser."""

import control
import numpy as np
import pytest

from mk3s_control import tracking_tf
from mk3s_control.closedloop.experiment import accel_headroom, run_experiment
from mk3s_control.closedloop.poles import analyse_poles
from mk3s_control.config import Config, ServoConfig, default_config
from mk3s_control.exceptions import ParameterError
from mk3s_control.reporting.interactive import PoleExplorer

# the step grid of the overshoot checks: 2 s at 10 us resolves the peak of T to ~1e-8
T_GRID = np.linspace(0, 2, 200001)


def test_analysis_numbers_agree_with_independent_computations():
    a = analyse_poles(-120.0, -300.0, 12.0, 18.0, run=False)
    t = tracking_tf(12.0, 18.0, -120.0, -120.0, -300.0)
    # python-control's step_info measures the overshoot its own way (percent of the final value)
    info = control.step_info(t, T=T_GRID)
    assert 100 * a.overshoot == pytest.approx(info["Overshoot"], abs=0.05)
    # the configuration the analysis built, written out key by key here
    cfg = Config(
        servo=ServoConfig(position_gain=12.0, velocity_gain=18.0),
        kind="goto",
        regulator_poles=(-120.0, -120.0),
        observer_pole=-300.0,
    )
    assert a.config == cfg
    assert a.headroom == accel_headroom(cfg)[0]
    np.testing.assert_allclose(a.t_response, t(1j * a.frequencies), rtol=1e-12)
    assert a.metrics is None and a.error is None


def test_sliders_drive_the_callback():
    pytest.importorskip("ipywidgets")
    explorer = PoleExplorer()
    ui = explorer.widgets()  # the initial setting: the chapter's poles and gains
    assert explorer.updates == 1
    chapter = run_experiment(default_config().replace(kind="goto")).metrics
    # equal up to numpy 1.x's layout-dependent rounding (see .ci/run), bit for bit on numpy 2
    got = explorer.analysis.metrics
    assert got.motion_time_s == pytest.approx(chapter.motion_time_s, rel=1e-6)
    assert got.max_contour_error_m == pytest.approx(chapter.max_contour_error_m, rel=1e-6)
    # move the regulator-pole slider, as a user would: one new analysis and one new run
    explorer.sliders["mu"].value = -120.0
    assert explorer.updates == 2
    a = explorer.analysis
    assert (a.mu, a.gamma, a.kp, a.kv) == (-120.0, -200.0, 15.0, 15.0)
    goto_120 = default_config().replace(kind="goto", regulator_poles=(-120.0, -120.0))
    expected = run_experiment(goto_120).metrics
    assert a.metrics.motion_time_s == pytest.approx(expected.motion_time_s, rel=1e-6)
    assert a.metrics.max_contour_error_m == pytest.approx(expected.max_contour_error_m, rel=1e-6)
    assert a.metrics.motion_time_s != chapter.motion_time_s  # the poles change the headroom
    info = control.step_info(tracking_tf(15, 15, -120, -120, -200), T=T_GRID)
    assert 100 * a.overshoot == pytest.approx(info["Overshoot"], abs=0.05)
    # then a gain: the other sliders keep their values
    explorer.sliders["kv"].value = 20.0
    assert explorer.updates == 3 and explorer.analysis.mu == -120.0
    assert explorer.analysis.config.servo.velocity_gain == (20.0, 20.0, 20.0)
    # the figure was redrawn for the new setting
    assert any("Kv = 20" in t.get_text() for t in explorer.figure.texts)  # the suptitle
    texts = [t.get_text() for ax in explorer.figure.axes for t in ax.texts]
    assert any(f"{explorer.analysis.metrics.motion_time_s:8.3f} s" in t for t in texts)
    assert len(ui.children) == 3


def test_a_run_that_cannot_be_planned_is_shown_not_raised():
    # servos whose error alone needs more than the tolerance cannot be planned for: the
    # sliders show why and go on (a path that turns back on itself was the example; since
    # issue 20 it plans, with a stop point)
    cfg = default_config().replace(error_budget="auto")
    cfg = cfg.replace_key("real_servo.position_gain", [12, 15, 18])
    a = analyse_poles(-60.0, -200.0, 15.0, 15.0, config=cfg)
    assert a.metrics is None and "leaves no room for the path" in a.error
    assert any("not run" in line for line in a.lines())


def test_bad_slider_values_are_refused():
    explorer = PoleExplorer(run=False)
    with pytest.raises(ParameterError, match="unknown slider 'zeta'"):
        explorer.update(zeta=1.0)
    with pytest.raises(ParameterError, match="observer_pole"):
        explorer.update(gamma=5.0)
    with pytest.raises(ParameterError, match="real regulator poles"):
        PoleExplorer(
            default_config().replace(regulator_poles=(complex(-50, 30), complex(-50, -30)))
        )
