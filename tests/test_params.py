import math

import numpy as np
import pytest

from mk3s_control import CompensatorPoles, ParameterError, RobotParams


def test_defaults_are_the_chapter_experiment():
    p = RobotParams()
    assert p.position_gain == (15.0,) * 3
    assert p.velocity_gain == (15.0,) * 3
    assert p.max_joint_accel == (0.72,) * 3
    assert p.link_lengths == (0.10, 0.25, 0.25)


def test_rated_speed_formula_of_section_2_3():
    # omega_r = 2 pi RPM / (60 N_G), v_r = omega_r * (L2 + L3); checked by hand
    p = RobotParams(rated_rpm=600.0, gear_ratio=100.0, link_lengths=(0.1, 0.3, 0.2))
    omega = 2 * math.pi * 600 / (60 * 100)
    np.testing.assert_allclose(p.rated_joint_speed, [omega] * 3, rtol=1e-15)
    assert p.rated_speed == pytest.approx(omega * 0.5, rel=1e-15)
    # default rated speed equals the chapter's v_r = 0.15 m/s by construction of the defaults
    assert RobotParams().rated_speed == pytest.approx(0.15, rel=1e-12)


def test_slowest_joint_sets_rated_speed():
    p = RobotParams(rated_rpm=(3000, 1500, 3000), gear_ratio=100.0)
    assert p.rated_speed == pytest.approx(2 * math.pi * 1500 / 6000 * 0.5)


def test_frozen_and_hashable():
    p = RobotParams()
    with pytest.raises(AttributeError):
        p.position_gain = (1, 2, 3)
    assert hash(p) == hash(RobotParams())


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("link_lengths", (0.1, -0.25, 0.25), "link_lengths must be positive"),
        ("link_lengths", (0.1, 0.25), "link_lengths must have 3 entries"),
        ("position_gain", 0.0, "position_gain must be positive"),
        ("velocity_gain", (15, float("nan"), 15), "velocity_gain must be finite"),
        ("max_joint_accel", float("inf"), "max_joint_accel must be finite"),
        ("rated_rpm", "fast", "rated_rpm must be 3 real numbers"),
        ("gear_ratio", -3, "gear_ratio must be positive"),
    ],
)
def test_bad_robot_params_name_the_field(field, value, match):
    with pytest.raises(ParameterError, match=match):
        RobotParams(**{field: value})


def test_replace_validates_and_rejects_unknown_fields():
    assert RobotParams().replace(position_gain=12).position_gain == (12.0,) * 3
    with pytest.raises(ParameterError, match="no field 'kp'"):
        RobotParams().replace(kp=3)
    with pytest.raises(ParameterError, match="position_gain"):
        RobotParams().replace(position_gain=-1)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"mu1": 10.0}, "mu1 must be a stable pole"),
        ({"gamma": 0.0}, "gamma must be a stable pole"),
        ({"mu1": complex(-5, 1), "mu2": complex(-5, 2)}, "conjugate pair"),
        ({"mu2": float("nan")}, "mu2 must be finite"),
    ],
)
def test_bad_compensator_poles(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        CompensatorPoles(**kwargs)


def test_conjugate_regulator_pair_gives_real_sum_and_product():
    p = CompensatorPoles(complex(-50, 30), complex(-50, -30), -200)
    assert p.regulator_sum == -100.0
    assert p.regulator_product == pytest.approx(50**2 + 30**2)
