"""The coupled rigid-body test arm (mk3s_control.realarm.rigid_arm), held against hand physics.

pinocchio's kinematics, gravity and inverse dynamics of the shipped URDF are compared with
eq. (1) and with formulas derived by hand for the same masses; the arm is then run on the
data-sheet plan and must show issue 19's findings (joint 3 saturates; in the worst
direction less acceleration than the data sheet's).
"""

import functools
import math

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from mk3s_control.models.kinematics import forward_kinematics  # noqa: E402
from mk3s_control.realarm import rigid_arm as ra  # noqa: E402

G = ra.GRAVITY
# the URDF's numbers, read by eye from mk3s_control/realarm/data/mk3s.urdf
M2, R2, M3, R3, L2, L3, I3YY = 2.5, 0.125, 1.5, 0.125, 0.25, 0.25, 0.008


def poses(n=20, seed=0):
    return np.random.default_rng(seed).uniform(-1.5, 1.5, (n, 3))


def test_the_urdf_is_the_geometry_of_eq_1():
    model = ra.load_model(0.0)
    data = model.createData()
    tool = model.getFrameId("tool")
    for q in poses():
        pin.framesForwardKinematics(model, data, q)
        # eq. (1) of the chapter, the toolbox's own kinematics: rounding only
        np.testing.assert_allclose(data.oMf[tool].translation, forward_kinematics(q), atol=1e-12)


@pytest.mark.parametrize("payload", [0.0, 2.0])
def test_gravity_torque_is_the_gradient_of_the_hand_computed_potential(payload):
    model = ra.load_model(payload)
    data = model.createData()
    for q in poses(seed=1):
        s2, s23 = math.sin(q[1]), math.sin(q[1] + q[2])
        # V = g (m2 r2 cos t2 + m3 (L2 cos t2 + r3 cos t23) + mp (L2 cos t2 + L3 cos t23))
        g2 = -G * (M2 * R2 * s2 + M3 * (L2 * s2 + R3 * s23) + payload * (L2 * s2 + L3 * s23))
        g3 = -G * (M3 * R3 + payload * L3) * s23
        got = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(got, [0.0, g2, g3], atol=1e-12)


def test_one_joint_moving_alone_obeys_its_hand_derived_equation_of_motion():
    payload = 2.0
    model = ra.load_model(payload)
    data = model.createData()
    rng = np.random.default_rng(2)
    # joint 3 about its own axis: J = J_r + I_yy + m3 r3^2 + mp L3^2 (+ the payload sphere's
    # own 2/5 m r^2, r = 1 mm: 8e-7); its own speed causes no torque on itself
    j33 = ra.ARMATURE[2] + I3YY + M3 * R3**2 + payload * L3**2 + 0.4 * payload * 1e-6
    for q in poses(5, seed=3):
        w, a = rng.normal(0, 1), rng.normal(0, 1)
        tau = pin.rnea(model, data, q, np.array([0, 0, w]), np.array([0, 0, a]))
        g3 = -G * (M3 * R3 + payload * L3) * math.sin(q[1] + q[2])
        assert tau[2] == pytest.approx(j33 * a + g3, rel=1e-12, abs=1e-12)


def test_the_rotor_inertia_dominates_the_diagonal():
    model = ra.load_model(2.0)
    m = pin.crba(model, model.createData(), np.array(ra.REFERENCE_POSE))
    links = np.diag(m) - np.array(ra.ARMATURE)
    assert np.all(links < 0.2 * np.array(ra.ARMATURE))


def test_held_at_rest_the_arm_stays_at_its_sag():
    arm = ra.rigid_arm("heavy", noise_std=0.0, quantization=0.0)
    n = 300
    u = np.tile([0.1, 0.3, 1.4], (n, 1))
    u[-50:, 0] += 1e-3  # a log must show motion; the first 250 samples are at rest
    run = arm.run(np.arange(n) * 1e-3, u)
    # the drive's settled state is a static equilibrium: nothing moves (integration rounding)
    assert np.max(np.abs(run.theta[:250] - run.theta[0])) < 1e-12
    # the sag is the gravity error, at the sagged pose, over the servo's stiffness J Kv Kp
    model = ra.load_model(2.0)
    g = pin.computeGeneralizedGravity(model, model.createData(), run.theta[0])
    sag = np.array(arm.gravity_error) * g / (arm.drive_inertia * 225.0)
    np.testing.assert_allclose(run.theta[0] - u[0], sag, rtol=1e-9, atol=1e-15)


def test_without_pinocchio_the_message_is_one_line(monkeypatch):
    import builtins

    real = builtins.__import__

    def fake(name, *args, **kwargs):
        if name == "pinocchio":
            raise ImportError(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(ValueError, match=r"^the rigid-body arm needs pinocchio[^\n]*$"):
        ra._pinocchio()


@functools.lru_cache(maxsize=2)
def sheet_run(payload):
    from mk3s_control.closedloop.experiment import plan_experiment
    from mk3s_control.config import default_config

    u = plan_experiment(default_config()).taught
    u = np.vstack([np.repeat(u[:1], 300, 0), u, np.repeat(u[-1:], 300, 0)])
    arm = ra.rigid_arm(payload)
    run = arm.run(np.arange(len(u)) * 1e-3, u)
    return arm, run, arm.available_accel(run)


@pytest.mark.slow  # two 6000-sample runs of the rigid arm (~3 s each)
@pytest.mark.parametrize("payload", ["light", "heavy"])
def test_on_the_data_sheet_plan_joint_3_saturates_and_has_less_than_the_data_sheet(payload):
    arm, run, avail = sheet_run(payload)
    # issue 19's findings on a rigid arm: joint 3 saturated most of the time ...
    assert run.saturated[:, 2].mean() > 0.5
    # ... and in its worst direction, along the path, less than the data sheet's 0.72
    assert avail[:, 2, :].min() < 0.9 * arm.robot.max_joint_accel[2]


@pytest.mark.parametrize("seed", range(5))
def test_random_rigid_arms_have_the_stated_spread(seed):
    arm = ra.random_rigid_arm(seed)
    err = np.abs(arm.gravity_error)
    assert err[0] == 0.0 and np.all((err[1:] >= 0.1) & (err[1:] <= 0.2))
    assert 0.2 <= arm.payload <= 2.5
    share = np.array(arm.coulomb) / arm.torque_limit
    assert np.all((share >= 0.01) & (share <= 0.02))
    assert arm.robot.input_delay == (1, 1, 1)
