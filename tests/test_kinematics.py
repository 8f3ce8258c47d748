import warnings

import numpy as np
import pytest
from conftest import LINKS

from mk3s_control import (
    ParameterError,
    SingularityError,
    SingularityWarning,
    UnreachableError,
    end_effector_velocity,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    singularity_measure,
)

RNG = np.random.default_rng(20261212)


def random_configs(n, links, elbow="up", margin=0.05):
    """Configurations away from singularities, with positive radial reach."""
    l1, l2, l3 = links
    out = []
    while len(out) < n:
        q = np.array(
            [
                RNG.uniform(-np.pi + margin, np.pi - margin),
                RNG.uniform(-1.5, 1.5),
                RNG.uniform(margin, np.pi - margin),
            ]
        )
        if elbow == "down":
            q[2] = -q[2]
        reach = l1 + l2 * np.sin(q[1]) + l3 * np.sin(q[1] + q[2])
        if reach > 0.02:
            out.append(q)
    return np.array(out)


@pytest.mark.parametrize(
    "q, expected",
    [
        # arm straight up: (L1, 0, L2 + L3)
        ((0.0, 0.0, 0.0), (0.10, 0.0, 0.50)),
        # turned 90 deg and stretched horizontally: (0, L1 + L2 + L3, 0)
        ((np.pi / 2, np.pi / 2, 0.0), (0.0, 0.60, 0.0)),
        # upper arm horizontal, forearm hanging down: (L1 + L2, 0, -L3)
        ((0.0, np.pi / 2, np.pi / 2), (0.35, 0.0, -0.25)),
    ],
)
def test_forward_kinematics_known_poses(q, expected):
    np.testing.assert_allclose(forward_kinematics(q), expected, atol=1e-15)


def test_shapes_follow_the_input():
    q = random_configs(5, LINKS[0])
    assert forward_kinematics(q).shape == (5, 3)
    assert forward_kinematics(q[0]).shape == (3,)
    assert jacobian(q).shape == (5, 3, 3)
    assert jacobian(q[0]).shape == (3, 3)
    assert inverse_kinematics(forward_kinematics(q)).shape == (5, 3)
    np.testing.assert_allclose(jacobian(q)[2], jacobian(q[2]), rtol=0, atol=0)


@pytest.mark.parametrize("links", LINKS)
def test_jacobian_matches_central_differences(links):
    # h = 1e-6 rad: truncation error ~ h^2 * |d^3 x| ~ 1e-12 m, rounding ~ eps * L / h ~ 1e-10 m
    q = random_configs(50, links)
    h = 1e-6
    jac = jacobian(q, links)
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        fd = (forward_kinematics(q + dq, links) - forward_kinematics(q - dq, links)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, j], fd, atol=1e-8)


@pytest.mark.parametrize("links", LINKS)
@pytest.mark.parametrize("elbow", ["up", "down"])
def test_inverse_of_forward_is_identity_on_the_branch(links, elbow):
    # margin 0.05 rad from sin(theta3) = 0 bounds acos's conditioning by 1/sin(0.05) ~ 20
    q = random_configs(200, links, elbow)
    q_back = inverse_kinematics(forward_kinematics(q, links), links, elbow=elbow)
    np.testing.assert_allclose(q_back, q, atol=1e-9)


def test_elbow_up_is_above_the_wrist_for_the_chapter_start_point():
    q = inverse_kinematics([0.35, 0.0, 0.10])
    l2 = 0.25
    elbow_z = l2 * np.cos(q[1])
    assert q[2] > 0 and elbow_z > 0.10


def test_end_effector_velocity_is_the_time_derivative_of_position():
    # x(t) = FK(q0 + qd t): central difference of x vs J qd, h = 1e-6 s
    q0 = random_configs(20, LINKS[0])
    qd = RNG.normal(size=q0.shape)
    h = 1e-6
    fd = (forward_kinematics(q0 + h * qd) - forward_kinematics(q0 - h * qd)) / (2 * h)
    np.testing.assert_allclose(end_effector_velocity(q0, qd), fd, atol=1e-8)


def test_singularity_measure_vanishes_at_the_singular_poses():
    assert singularity_measure([0.3, 0.2, 0.0]) == 0.0  # elbow straight
    # wrist on joint 1's axis: L1 + L2 sin t2 + L3 sin(t2 + t3) = 0
    t2 = -np.arcsin(0.10 / 0.25)
    assert singularity_measure([0.0, t2, 0.0 + 1e-12]) == pytest.approx(0.0, abs=1e-9)
    q = random_configs(100, LINKS[0])
    meas = singularity_measure(q)
    assert (meas > 0).all() and (meas <= 1).all()


def test_unreachable_point_is_named():
    pts = [[0.35, 0.0, 0.10], [1.0, 0.0, 0.0], [0.0, 0.0, 5.0]]
    with pytest.raises(
        UnreachableError, match=r"x\[1\] = \[1\.0, 0\.0, 0\.0\] is unreachable.*2 unreachable"
    ):
        inverse_kinematics(pts)


def test_near_singular_point_warns_or_raises():
    stretched = forward_kinematics([0.0, 0.5, 1e-5])
    with pytest.warns(SingularityWarning, match=r"x\[0\].*near a singularity"):
        inverse_kinematics(stretched)
    with pytest.raises(SingularityError):
        inverse_kinematics(stretched, on_singular="raise")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        inverse_kinematics(stretched, on_singular="ignore")
    with pytest.warns(SingularityWarning):
        inverse_kinematics([0.0, 0.0, 0.3])  # on joint 1's axis: theta1 undefined


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: forward_kinematics([0.0, np.nan, 0.0]), r"q must be finite.*index \(1,\)"),
        (lambda: forward_kinematics([0.0, 0.0]), r"q must have shape \(3,\) or \(n, 3\)"),
        (lambda: forward_kinematics(np.zeros((2, 3, 3))), "q must have shape"),
        (lambda: forward_kinematics([0, 0, 0], (0.1, 0.0, 0.2)), "link_lengths must be positive"),
        (lambda: jacobian([[0, 0, np.inf]]), "q must be finite"),
        (lambda: inverse_kinematics([0.3, 0.0, 0.1], elbow="left"), "elbow must be one of"),
        (lambda: inverse_kinematics([0.3, 0.0, 0.1], on_singular="x"), "on_singular"),
        (lambda: inverse_kinematics([0.3, 0.0, 0.1], singular_tol=-1), "singular_tol"),
        (lambda: inverse_kinematics("abc"), "x must be an array of real numbers"),
        (lambda: end_effector_velocity([0, 0, 1], [[0, 0, 1]]), "qd must have the shape of q"),
    ],
)
def test_bad_input_is_a_one_line_parameter_error(call, match):
    with pytest.raises(ParameterError, match=match) as info:
        call()
    assert "\n" not in str(info.value)
