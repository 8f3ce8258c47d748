"""Every bad or extreme input of issue 13, table-driven: one clear line, or success with the
promise checked; never a traceback, never unbounded work.

Each configuration row runs ``mk3s-control`` in this process (``main``), so the rows that
are refused before any work cost milliseconds; the expected exit status and the key the
message must name are the table's.  Exit 2 = bad input (a limit of mk3s_control.closedloop.limits
included), 1 = a valid input that admits no plan.
"""

import json

import numpy as np
import pytest

import mk3s_control as mk
from mk3s_control.cli.app import main
from mk3s_control.exceptions import LimitWarning, ParameterError
from mk3s_control.slack import PLAN_RTOL, within

# (id, TOML text, command extra args, expected exit status, text the one line must contain)
CONFIG_ROWS = [
    ("settle_time=1e5", "[simulation]\nsettle_time = 1e5\n", [], 2, "simulation.settle_time"),
    ("via_spacing=1e-9", "[planner]\nvia_spacing = 1e-9\n", [], 2, "planner.via_spacing"),
    # a long but legitimate run (1454 s of motion): refused at once under a lowered limit
    (
        "max_joint_accel=1e-5",
        "[servo]\nmax_joint_accel = 1e-5\n",
        ["--max-samples", "100000"],
        2,
        "servo.max_joint_accel",
    ),
    (
        "gains=1e6",
        "[servo]\nposition_gain = 1e6\nvelocity_gain = 1e6\n",
        [],
        2,
        "servo.position_gain/velocity_gain",
    ),
    (
        "conventional_speed=1e-6",
        '[planner]\nmethod = "conventional"\nconventional_speed = 1e-6\n',
        [],
        2,
        "planner.conventional_speed",
    ),
    ("sample_time=1e-8", "[planner]\nsample_time = 1e-8\n", [], 2, "planner.sample_time"),
    ("sample_time=1e-6", "[planner]\nsample_time = 1e-6\n", [], 2, "planner.sample_time"),
    (
        "gains=1e-3",
        "[servo]\nposition_gain = 1e-3\nvelocity_gain = 1e-3\n",
        [],
        2,
        "servo.position_gain/velocity_gain",
    ),
    (
        "poles=-1e7/-1e8",
        '[compensator]\nkind = "goto"\nregulator_poles = [-1e7, -1e7]\nobserver_pole = -1e8\n',
        [],
        2,
        "compensator.regulator_poles",
    ),
    (
        "regulator_poles=-1e-6",
        '[compensator]\nkind = "goto"\nregulator_poles = [-1e-6, -1e-6]\n',
        [],
        2,
        "compensator.regulator_poles",
    ),
    # a 10 s sample time cannot resolve the 15 rad/s servo: refused, naming the key
    ("sample_time=10", "[planner]\nsample_time = 10\n", [], 2, "planner.sample_time"),
    (
        # one point over the limit (closedloop.limits.DEFAULT_MAX_PATH_POINTS, 20,000)
        "20001 points",
        "[path]\npoints = ["
        + ", ".join(f"[{0.3 + 0.05 * (i % 2)}, {0.00001 * i}, 0.2]" for i in range(20_001))
        + "]\n",
        [],
        2,
        "path.points has 20001 points",
    ),
]


@pytest.mark.parametrize(
    "case, text, extra, status, names", CONFIG_ROWS, ids=[r[0] for r in CONFIG_ROWS]
)
def test_extreme_configuration_is_one_line_and_bounded(
    tmp_path, capsys, case, text, extra, status, names
):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", str(cfg), "-o", str(out), "--no-compare", *extra]) == status
    err = capsys.readouterr().err
    assert names in err and err.count("\n") == 1 and "Traceback" not in err, err
    assert not out.exists()  # refused before any computation or output


@pytest.mark.parametrize(
    "text",
    [
        # slow corners (5 mm/s): once "the acceleration/speed headroom did not converge"
        "[planner]\ncorner_speed = 0.005\n",
        # fast joints: once a refinement that did not converge (56 s at 247.7 rad/s^2)
        "[servo]\nmax_joint_accel = 10\n",
    ],
    ids=["slow corner", "max_joint_accel=10"],
)
def test_valid_but_hard_plans_succeed(tmp_path, capsys, text):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    assert main(["plan", str(cfg), "-o", str(tmp_path / "out")]) == 0


@pytest.mark.parametrize(
    "text, names, absent",
    [
        # once "via step 936: eq. (12) acceleration over the limit", then "the via-point
        # pieces deviate": a 1 nm tube leaves the via-point pieces no room, and the
        # time-optimal fallback plans the lines (issue 22); the servo's own error is then
        # more than the tube, and the refusal names the key that gives it room, and no
        # other (the default compensator is the model inverse: none lags less)
        ("[planner]\ntolerance = 1e-9\n", ("planner.tolerance",), ("via_spacing", "kind")),
        # Goto with a regulator pole at -1 rad/s lags the arcs by ~14 mm: no plan within rho
        (
            '[compensator]\nkind = "goto"\nregulator_poles = [-1, -60]\n',
            ("planner.tolerance", 'compensator.kind = "inverse"'),
            ("via_spacing",),
        ),
    ],
    ids=["tolerance=1e-9", "slow Goto poles"],
)
def test_plans_that_cannot_be_made_are_one_line_naming_what_to_change(
    tmp_path, capsys, text, names, absent
):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    assert main(["simulate", str(cfg), "-o", str(tmp_path / "out"), "--no-compare"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mk3s-control: error: no plan:"), err
    for name in names:
        assert name in err, err
    for name in absent:  # advice that would not work is not given
        assert name not in err, err
    assert not (tmp_path / "out" / "trajectory.csv").exists()


def test_sweep_of_a_billion_draws_is_refused_before_drawing(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(
        'samples = 1000000000\nseed = 1\n[[parameter]]\nname = "real_servo.position_gain"\n'
        "uniform = [0.9, 1.1]\nrelative = true\n"
    )
    assert main(["sweep", str(spec), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "1,000,000,000 settings" in err and "--max-settings" in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_sweep_grid_of_1e8_points_is_refused_before_allocating(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(
        '[[parameter]]\nname = "compensator.observer_pole"\nlinspace = [-400, -100, 100000000]\n'
    )
    assert main(["sweep", str(spec), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "100,000,000 values" in err and err.count("\n") == 1


@pytest.mark.parametrize(
    "argv, status, text",
    [
        (["models", "--kp", "1e300", "--kv", "1e300"], 2, "--kp 1e+300"),
        (["models", "--mu1", "-1e3"], 0, "mu1 = -1000"),
        (["models", "--gamma", "-2.5E2"], 0, "gamma = -250"),
    ],
)
def test_models_extremes_and_negative_exponents(capsys, argv, status, text):
    assert main(argv) == status
    captured = capsys.readouterr()
    assert text in (captured.out if status == 0 else captured.err)
    assert captured.err.count("\n") == (0 if status == 0 else 1)


def test_toml_with_a_byte_order_mark_loads(tmp_path):
    cfg = tmp_path / "bom.toml"
    cfg.write_bytes("\ufeff[planner]\ntolerance = 0.002\n".encode())
    assert mk.load_config(cfg).planner.tolerance == 0.002


@pytest.mark.parametrize(
    "text, broken",
    [
        # servos that differ from the model the plan was checked on: unequal lags leave the
        # path on the lines (~2 mm); the chapter's literal reading (no headroom) saturates
        ("[real_servo]\nposition_gain = [12, 15, 18]\n", "max contour error"),
        ('[planner]\naccel_headroom = "none"\nspeed_headroom = "none"\n', "saturate"),
    ],
    ids=["real servo differs", "no headroom"],
)
def test_a_broken_promise_is_one_warning_line_and_in_metrics(tmp_path, capsys, text, broken):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", str(cfg), "-o", str(out), "--no-compare"]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "warning: the proposed run broke its constraints" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["within_constraints"] is False
    assert any(broken in r for r in metrics["constraint_violations"])
    # the numbers behind the warning: the simulated run really breaks a promise
    sat = max(metrics["saturated_fraction"])
    assert metrics["max_contour_error_m"] > 1e-3 or sat > 0


def test_the_chapters_run_keeps_its_promises(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", "-o", str(out), "--no-compare"]) == 0
    assert capsys.readouterr().err == ""
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["within_constraints"] is True and metrics["constraint_violations"] == []


def test_rated_speed_above_the_robots_is_clamped_with_a_warning():
    cfg = mk.Config(rated_speed=100.0, accel_headroom="none", speed_headroom="none")
    with pytest.warns(LimitWarning, match="planner.rated_speed = 100 m/s"):
        plan = mk.plan_experiment(cfg)
    # the robot's rated speed: 2 pi 3000 / (60 * 1047.2) rad/s times L2 + L3 = 0.5 m
    assert cfg.robot_params.rated_speed == pytest.approx(0.15, rel=1e-12)
    # constraint (6) as the planner's own check holds it
    assert within(plan.constraints.max_line_speed, 0.15, PLAN_RTOL)


def test_rated_rpm_bounds_the_planned_speed():
    cfg = mk.Config(rated_rpm=2000.0, accel_headroom="none", speed_headroom="none")
    v_robot = 2 * np.pi * 2000 / (60 * 1047.1975511965977) * 0.5  # 0.1 m/s
    with pytest.warns(LimitWarning):
        plan = mk.plan_experiment(cfg)
    assert within(plan.constraints.max_line_speed, v_robot, PLAN_RTOL)
    # and the motion is slower than the chapter's plan at 0.15 m/s
    assert (
        plan.trajectory.duration
        > mk.plan_experiment(cfg.replace(rated_rpm=3000.0)).trajectory.duration
    )


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: mk.PlannerParams(sample_time=True), "sample_time"),
        (lambda: mk.goto_compensator(15.0, 15.0, dt=True), "dt"),
        (lambda: mk.goto_compensator(True, 15.0), "kp"),
        (lambda: mk.compensate(np.ones(5) + 1j, 1e-3, 15.0, 15.0), "q"),
        (lambda: mk.compensate(np.array([True, False]), 1e-3, 15.0, 15.0), "q"),
        (lambda: mk.compensate(np.full(5, 1e308), 1e-3, 15.0, 15.0), "q is too large"),
        (lambda: mk.RobotParams(link_lengths=(True, 0.25, 0.25)), "link_lengths"),
    ],
)
def test_bool_and_complex_are_not_numbers(call, name):
    with pytest.raises(ParameterError, match=name) as exc:
        call()
    assert "\n" not in str(exc.value)
