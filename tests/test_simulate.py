"""The fast engine against python-control's, and both against exact solutions."""

import control
import numpy as np
import pytest

from mk3s_control import ParameterError, sample_nlsys, servo_nlsys, servo_tf
from mk3s_control.closedloop.simulate import simulate_servos

DT = 1e-3
T = np.arange(1500) * DT


def _inputs():
    smooth = np.column_stack(
        [0.3 * np.sin(2 * T), -0.2 + 0.05 * T**2, 0.1 * np.cos(3 * T)]
    )  # demands up to 1.2 rad/s^2: saturates joints 1 and 3 part of the time
    steps = np.column_stack(
        [0.5 * (T > 0.2), -0.3 * (T > 0.5) + 0.3 * (T > 1.0), 0.2 * np.sign(np.sin(4 * T))]
    )
    return {"smooth": smooth, "steps": steps}


@pytest.mark.parametrize("name", ["smooth", "steps"])
@pytest.mark.parametrize(
    "kp, kv, amax",
    [(15.0, 15.0, 0.72), ((15.0, 30.0, 5.0), (15.0, 10.0, 30.0), (0.72, 0.5, 1.0))],
)
def test_fast_engine_agrees_with_python_control(name, kp, kv, amax):
    u = _inputs()[name]
    ref = simulate_servos(u, DT, kp, kv, amax, engine="control")
    fast = simulate_servos(u, DT, kp, kv, amax, engine="fast")
    assert ref.saturated.any(), "the case must exercise saturation"
    # the bound: 1e-6 rad; the reference integrates with rtol 1e-10
    np.testing.assert_allclose(fast.theta, ref.theta, atol=1e-6, rtol=0)
    np.testing.assert_allclose(fast.thetad, ref.thetad, atol=1e-6, rtol=0)
    assert np.abs(fast.theta - ref.theta).max() < 1e-7  # observed ~2e-8
    # flags may differ only where the demand is within rounding of the limit
    differ = fast.saturated != ref.saturated
    amax_v = np.broadcast_to(amax, (3,))
    assert np.all(
        np.abs(np.abs(ref.demand[differ]) - np.broadcast_to(amax_v, u.shape)[differ]) < 1e-5
    )


@pytest.mark.parametrize("engine", ["fast", "control"])
def test_without_saturation_both_equal_the_exact_zoh_servo(engine):
    u = _inputs()["smooth"]
    resp = simulate_servos(u, DT, 15.0, 15.0, np.inf, engine=engine)
    for j in range(3):
        # ZOH discretisation is exact for held input; start at rest at u[0]
        g = control.ss(servo_tf(15.0, 15.0, DT))
        x0 = np.linalg.solve(np.eye(2) - g.A, g.B[:, 0] * u[0, j])
        # initial state positional: control 0.10.1 calls it X0, 0.10.2 initial_state
        exact = control.forced_response(g, T, u[:, j], x0).outputs
        np.testing.assert_allclose(resp.theta[:, j], exact, atol=1e-9)
    assert not resp.saturated.any()


@pytest.mark.parametrize("engine", ["fast", "control"])
def test_saturated_step_follows_the_parabola(engine):
    u = np.tile([1.0, -1.0, 0.0], (800, 1))
    x0 = np.zeros((3, 2))
    resp = simulate_servos(u, DT, 15.0, 15.0, 0.72, engine=engine, initial_state=x0)
    t = resp.t
    # demand 225 rad/s^2 >> 0.72 until the joint is close: exact parabola a t^2 / 2
    sat = resp.saturated[:, 0]
    assert sat[:500].all()
    np.testing.assert_allclose(resp.theta[:500, 0], 0.36 * t[:500] ** 2, atol=1e-9)
    np.testing.assert_allclose(resp.theta[:500, 1], -0.36 * t[:500] ** 2, atol=1e-9)
    np.testing.assert_allclose(resp.theta[:, 2], 0.0, atol=0)
    assert np.abs(resp.thetadd).max() <= 0.72


def test_at_rest_stays_at_rest():
    u = np.tile([0.3, -0.2, 1.2], (200, 1))
    resp = simulate_servos(u, DT, 15.0, 15.0, 0.72)
    np.testing.assert_allclose(resp.theta, u, atol=1e-14)
    np.testing.assert_allclose(resp.thetad, 0.0, atol=1e-14)


def test_sample_nlsys_matches_sample_system_for_the_linear_servo():
    sysd = sample_nlsys(servo_nlsys(15.0, 15.0, np.inf), DT)
    assert sysd.dt == DT and sysd.input_labels == ["u"]
    u = _inputs()["smooth"][:, 0]
    res = control.input_output_response(sysd, T, u)
    lin = control.forced_response(servo_tf(15.0, 15.0, DT), T, u).outputs
    np.testing.assert_allclose(res.outputs[0], lin, atol=1e-9)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"u": np.zeros((10, 2))}, r"u must have shape \(n, 3\)"),
        ({"u": np.full((10, 3), np.nan)}, "u must be finite"),
        ({"dt": 0.0}, "dt must be positive"),
        ({"kp": -1.0}, "kp must be positive"),
        ({"accel_max": 0.0}, "accel_max must be positive"),
        ({"engine": "euler"}, "engine must be one of"),
        ({"substeps": 0}, "substeps must be a positive integer"),
        ({"initial_state": np.zeros(3)}, r"initial_state must have shape \(3, 2\)"),
    ],
)
def test_bad_simulation_input(kwargs, match):
    args = {"u": np.zeros((10, 3)), "dt": DT, "kp": 15.0, "kv": 15.0, "accel_max": 0.72}
    args.update(kwargs)
    u, dt, kp, kv, amax = (args.pop(k) for k in ("u", "dt", "kp", "kv", "accel_max"))
    with pytest.raises(ParameterError, match=match):
        simulate_servos(u, dt, kp, kv, amax, **args)


def test_sample_nlsys_rejects_discrete_or_linear_input():
    with pytest.raises(ParameterError, match="continuous-time"):
        sample_nlsys(servo_tf(15, 15), DT)
