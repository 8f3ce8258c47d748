"""Parameter sweeps: spec parsing, identical results serial/processes/Dask, errors, resume.

Sweeps here are tiny and vary parameters that keep the compensator model
(corner speed, method, the real servo's gains), so the L1 norm behind the
planner's headroom is computed once per process and a setting takes about
0.1 s on the chapter's path.
"""

import json
import socket
import subprocess
import sys

import numpy as np
import pytest
from schema_values import invalid_values, valid_values

from mk3s_control import sweep as sw
from mk3s_control.cli.app import main
from mk3s_control.config import all_keys, config_from_dict, default_config
from mk3s_control.slack import SIM_RTOL, within
from mk3s_control.sweep import (
    SweepError,
    SweepInterrupted,
    read_results,
    run_sweep,
    runner,
    setting_config,
    sweep_spec,
)

CORNER = {"name": "planner.corner_speed", "values": [0.015, 0.02]}
METHOD = {"name": "planner.method", "values": ["proposed", "conventional"]}
KP_REL = {"name": "real_servo.position_gain", "uniform": [0.8, 1.2], "relative": True}

SPEC_TOML = """\
samples = 2
seed = 3

[[parameter]]
name = "planner.corner_speed"
values = [0.015, 0.02]

[[parameter]]
name = "real_servo.velocity_gain"
joint = 2
normal = [1.0, 0.05]
relative = true
"""


def _write_spec(tmp_path, text=SPEC_TOML, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --------------------------------------------------------------------------- spec parsing


def test_grids_form_a_cartesian_product_first_parameter_slowest():
    spec = sweep_spec({"parameter": [CORNER, METHOD]})
    settings = spec.settings()
    assert len(spec) == len(settings) == 4
    values = [dict(s.values) for s in settings]
    assert [v["planner.corner_speed_m_per_s"] for v in values] == [0.015, 0.015, 0.02, 0.02]
    assert [v["planner.method"] for v in values] == ["proposed", "conventional"] * 2
    assert [s.index for s in settings] == [0, 1, 2, 3]
    assert len({s.id for s in settings}) == 4


def test_linspace_gives_evenly_spaced_values():
    spec = sweep_spec(
        {"parameter": [{"name": "compensator.observer_pole", "linspace": [-400, -100, 4]}]}
    )
    vals = [dict(s.values)["compensator.observer_pole_rad_per_s"] for s in spec.settings()]
    np.testing.assert_allclose(vals, [-400, -300, -200, -100], rtol=0, atol=1e-12)


@pytest.mark.parametrize("form", [{"uniform": [0.8, 1.2]}, {"normal": [1.0, 0.1]}])
def test_random_draws_are_reproducible_from_the_seed(form):
    param = {"name": "real_servo.position_gain", "relative": True, **form}

    def draws(seed):
        spec = sweep_spec({"parameter": [param], "samples": 5, "seed": seed})
        return np.array([[v for c, v in s.values if c != "sample"] for s in spec.settings()])

    a, b, c = draws(1), draws(1), draws(2)
    assert a.shape == (5, 3)  # independent draw per joint
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert len(np.unique(a)) == a.size
    if "uniform" in form:
        assert np.all((a >= 0.8) & (a < 1.2))


def test_relative_real_servo_gains_keep_the_compensator_model():
    spec = sweep_spec({"parameter": [KP_REL], "samples": 3, "seed": 0})
    assert spec.parameter_columns == (
        "sample",
        *(f"real_servo.position_gain_j{j}_rel" for j in (1, 2, 3)),
    )
    for s in spec.settings():
        factors = np.array([v for c, v in s.values if c != "sample"])
        cfg = setting_config(s)
        assert cfg.servo.position_gain == (15.0, 15.0, 15.0)  # the model is nominal
        np.testing.assert_allclose(cfg.real_robot_params.position_gain, 15.0 * factors, rtol=1e-15)
        assert cfg.real_robot_params.velocity_gain == cfg.servo.velocity_gain


def test_joint_index_changes_only_that_joint():
    spec = sweep_spec(
        {"parameter": [{"name": "servo.velocity_gain", "joint": 2, "values": [10.0, 20.0]}]}
    )
    assert spec.parameter_columns == ("servo.velocity_gain_j2_per_s",)
    cfg = setting_config(spec.settings()[1])
    assert cfg.servo.velocity_gain == (15.0, 20.0, 15.0)


def test_relative_real_servo_follows_a_swept_model_gain():
    spec = sweep_spec(
        {
            "parameter": [
                {"name": "servo.position_gain", "values": [10.0]},
                {
                    "name": "real_servo.position_gain",
                    "joint": 1,
                    "values": [1.1],
                    "relative": True,
                },
            ]
        }
    )
    cfg = setting_config(spec.settings()[0])
    assert cfg.servo.position_gain == (10.0, 10.0, 10.0)
    np.testing.assert_allclose(cfg.real_robot_params.position_gain, (11.0, 10.0, 10.0), rtol=1e-15)


def test_regulator_poles_alias_sets_both_and_mu1_sets_one():
    both = sweep_spec({"parameter": [{"name": "compensator.regulator_poles", "values": [-40]}]})
    one = sweep_spec({"parameter": [{"name": "compensator.mu1", "values": [-40]}]})
    p_both = setting_config(both.settings()[0]).poles
    p_one = setting_config(one.settings()[0]).poles
    assert (p_both.mu1, p_both.mu2) == (-40.0, -40.0)
    assert (p_one.mu1, p_one.mu2) == (-40.0, -60.0)


def test_grid_points_share_the_same_random_draws():
    spec = sweep_spec({"parameter": [CORNER, KP_REL], "samples": 3, "seed": 5})
    rows = [dict(s.values) for s in spec.settings()]
    assert len(rows) == 6
    assert [r["sample"] for r in rows] == [0, 1, 2, 0, 1, 2]
    col = "real_servo.position_gain_j1_rel"
    assert [r[col] for r in rows[:3]] == [r[col] for r in rows[3:]]


def test_ids_and_fingerprint_are_stable_and_depend_on_the_base():
    a = sweep_spec({"parameter": [CORNER]})
    b = sweep_spec({"parameter": [CORNER]})
    c = sweep_spec(
        {"parameter": [CORNER]}, base=config_from_dict({"planner": {"tolerance": 2e-3}})
    )
    assert [s.id for s in a.settings()] == [s.id for s in b.settings()]
    assert a.fingerprint == b.fingerprint != c.fingerprint
    assert not {s.id for s in a.settings()} & {s.id for s in c.settings()}


def test_base_file_is_relative_to_the_spec(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "cfg.toml").write_text("[planner]\ntolerance = 0.002\n")
    path = _write_spec(tmp_path / "sub", 'base = "cfg.toml"\n' + SPEC_TOML)
    spec = sw.load_sweep_spec(path)
    assert spec.base.planner.tolerance == 0.002


@pytest.mark.parametrize(
    "data, words",
    [
        ({"parameter": [{"name": "servo.kp", "values": [1]}]}, "unknown parameter 'servo.kp'"),
        ({"parameter": [{"name": "compensator.gamma", "values": [1]}]}, "unknown parameter"),
        ({"parameter": [{"name": "path.points", "values": [1]}]}, "path.points must be a list"),
        ({"parameter": [{"name": "planner.tolerance", "values": []}]}, "empty grid"),
        ({"parameter": [{"name": "planner.tolerance", "linspace": [1, 2, 0]}]}, "empty grid"),
        ({"parameter": [KP_REL], "samples": 0, "seed": 1}, "samples must be >= 1"),
        ({"parameter": [KP_REL], "seed": 1}, "give samples"),
        ({"parameter": [KP_REL], "samples": 3}, "give seed"),
        ({"parameter": [CORNER], "samples": 3}, "no parameter is random"),
        ({"parameter": []}, "no [[parameter]]"),
        ({"parameter": [CORNER], "sample": 3}, "unknown sweep spec key 'sample'"),
        ({"parameter": [{**CORNER, "step": 1}]}, "parameter[0].step"),
        ({"parameter": [{**CORNER, "seed": 1}]}, "must come before the first [[parameter]]"),
        ({"parameter": [{**CORNER, "uniform": [0, 1]}]}, "exactly one of"),
        ({"parameter": [{"name": "planner.method", "values": ["fast"]}]}, "planner.method"),
        ({"parameter": [{"name": "planner.method", "uniform": [0, 1]}]}, "needs a numeric key"),
        ({"parameter": [{**KP_REL, "uniform": [1.2, 0.8]}], "samples": 1, "seed": 0}, "low <"),
        ({"parameter": [{**KP_REL, "joint": 4}], "samples": 1, "seed": 0}, "joint must be"),
        ({"parameter": [{**CORNER, "joint": 1}]}, "joint is only for per-joint keys"),
        ({"parameter": [CORNER, CORNER]}, "already sets"),
        ({"base": {"servo": {"kp": 1}}, "parameter": [CORNER]}, "base: unknown key servo.kp"),
    ],
)
def test_bad_specs_are_one_line_errors_naming_the_parameter(data, words):
    with pytest.raises(SweepError) as exc:
        sweep_spec(data)
    msg = str(exc.value)
    assert words in msg and "\n" not in msg


# --------------------------------------------------------------------------- running


def test_a_failing_setting_is_an_error_row_and_the_sweep_goes_on():
    # corner speed above the rated speed (0.15 m/s) is invalid for that setting only
    spec = sweep_spec({"parameter": [{"name": "planner.corner_speed", "values": [0.02, 0.2]}]})
    res = run_sweep(spec)
    good, bad = res.rows
    assert good["status"] == "ok" and good["error"] == "" and good["motion_time_s"] > 0
    assert bad["status"] == "error" and not bad["feasible"]
    assert "corner_speed" in bad["error"] and "\n" not in bad["error"]
    assert np.isnan(bad["max_contour_error_m"])
    assert res.errors() == [bad]


def test_api_table_best_and_plot():
    res = run_sweep({"parameter": [CORNER, METHOD]})
    arr = res.to_array()
    assert arr.shape == (4,) and arr.dtype["motion_time_s"] == np.float64
    assert arr.dtype["feasible"] == np.bool_
    feas = arr[arr["feasible"]]
    assert len(feas) >= 1 and set(feas["planner.method"]) == {"proposed"}  # conventional saturates
    (best,) = res.best(1)
    assert best["feasible"] and best["motion_time_s"] == feas["motion_time_s"].min()
    for r in res.ok():
        demand = [r[f"max_demand_over_limit_j{j}"] for j in (1, 2, 3)]
        error = r["max_contour_error_m"]
        kept = within(demand, 1.0, SIM_RTOL) and within(error, r["tolerance_m"], SIM_RTOL)
        assert r["feasible"] == kept
    from mk3s_control.sweep.plots import plot_sweep

    figs = plot_sweep(res)
    assert len(figs) == 2 and all(f.axes for f in figs[1:])


def _csv(path):
    return (path / "results.csv").read_text(encoding="utf-8")


# slow: a process pool and a Dask cluster, started and stopped (their start-up is the cost,
# not the four settings); only running them shows that they give the serial run's rows
@pytest.mark.slow
@pytest.mark.bitwise
def test_serial_processes_and_dask_give_identical_results(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = sw.load_sweep_spec(_write_spec(tmp_path))
    assert len(spec) == 4
    serial = run_sweep(spec, tmp_path / "serial", workers=1)
    procs = run_sweep(spec, tmp_path / "procs", workers=2)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        dask = run_sweep(spec, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert _csv(tmp_path / "serial") == _csv(tmp_path / "procs") == _csv(tmp_path / "dask")
    assert serial.rows == procs.rows == dask.rows
    assert all(r["status"] == "ok" for r in serial.rows)
    # the real servo's Kv of joint 2 is drawn, so the samples differ in their metrics
    assert len({r["max_contour_error_m"] for r in serial.rows}) == 4


@pytest.mark.bitwise
def test_resume_after_an_interruption_and_a_torn_line(tmp_path, monkeypatch):
    spec = sweep_spec({"parameter": [CORNER, METHOD]})
    ref = run_sweep(spec, tmp_path / "ref", summary=False)
    calls = []
    real = runner.evaluate_setting

    def flaky(setting):
        calls.append(setting.index)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(setting)

    monkeypatch.setattr(runner, "evaluate_setting", flaky)
    out = tmp_path / "out"
    with pytest.raises(SweepInterrupted) as exc:
        run_sweep(spec, out)
    assert (exc.value.done, exc.value.total) == (2, 4)
    rows = read_results(out)
    assert [r["index"] for r in rows] == [0, 1]
    assert not (out / "summary.pdf").exists()
    # a crash in the middle of an append leaves a line without its newline
    with open(out / "results.csv", "a", encoding="utf-8") as fh:
        fh.write(_csv(tmp_path / "ref").splitlines()[3][:40])
    calls.clear()
    monkeypatch.setattr(runner, "evaluate_setting", real)
    res = run_sweep(spec, out)
    assert res.new == 2
    assert _csv(out) == _csv(tmp_path / "ref")
    assert [r["id"] for r in res.rows] == [r["id"] for r in ref.rows]
    assert (out / "summary.pdf").exists()
    again = run_sweep(spec, out)  # everything done: nothing runs
    assert again.new == 0 and _csv(out) == _csv(tmp_path / "ref")


def test_a_different_spec_in_the_directory_is_refused_unless_forced(tmp_path):
    out = tmp_path / "out"
    run_sweep({"parameter": [CORNER]}, out, summary=False)
    before = _csv(out)
    other = {"parameter": [METHOD]}
    with pytest.raises(SweepError, match="different sweep spec.*--force"):
        run_sweep(other, out)
    assert _csv(out) == before
    res = run_sweep(other, out, force=True, summary=False)
    assert [r["planner.method"] for r in read_results(out)] == ["proposed", "conventional"]
    assert json.loads((out / "sweep.json").read_text())["fingerprint"] == res.spec.fingerprint


def test_a_non_sweep_directory_is_refused(tmp_path):
    (tmp_path / "mine.txt").write_text("keep")
    with pytest.raises(SweepError, match="holds no sweep"):
        run_sweep({"parameter": [CORNER]}, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]


# --------------------------------------------------------------------------- CLI


def test_cli_sweep_writes_results_and_summary(tmp_path, capsys):
    pypdf = pytest.importorskip("pypdf")
    spec = _write_spec(tmp_path)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "-o", str(out), "--workers", "1", "-q"]) == 0
    text = capsys.readouterr().out
    # random draws: the grid points are ranked over their draws, no draw is called "best"
    assert "4 settings (4 run now, 0 resumed)" in text and "best:" not in text
    assert "grid points ranked by feasible share" in text
    assert "1. planner.corner_speed_m_per_s = " in text and "2. planner.corner_speed" in text
    rows = read_results(out)
    assert len(rows) == 4 and {r["sample"] for r in rows} == {0, 1}
    # text page, the distributions per grid point, the metrics against the 1 random column
    reader = pypdf.PdfReader(out / "summary.pdf")
    assert len(reader.pages) == 3
    assert "real_servo.velocity_gain_j2" in reader.pages[2].extract_text()
    assert main(["sweep", str(spec), "-o", str(out), "--workers", "1", "-q"]) == 0
    assert "(0 run now, 4 resumed)" in capsys.readouterr().out


BAD_SPECS = {
    "unknown-name": '[[parameter]]\nname = "compensator.gama"\nvalues = [-100]\n',
    "empty-grid": '[[parameter]]\nname = "compensator.observer_pole"\nvalues = []\n',
    "zero-samples": (
        'samples = 0\nseed = 1\n[[parameter]]\nname = "real_servo.position_gain"\n'
        "uniform = [0.9, 1.1]\nrelative = true\n"
    ),
    "not-toml": "[[parameter]\n",
}


@pytest.mark.parametrize("case", sorted(BAD_SPECS))
def test_cli_bad_spec_is_a_one_line_error(tmp_path, capsys, case):
    spec = _write_spec(tmp_path, BAD_SPECS[case])
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mk3s-control: error:") and err.count("\n") == 1
    assert not out.exists()


def test_cli_unreachable_scheduler_fails_fast_and_writes_nothing(tmp_path, capsys):
    pytest.importorskip("distributed")
    import time

    spec = _write_spec(tmp_path)
    out = tmp_path / "out"
    address = f"tcp://127.0.0.1:{_closed_port()}"
    t0 = time.perf_counter()
    code = main(["sweep", str(spec), "-o", str(out), "--scheduler", address, "--timeout", "1"])
    assert code == 2 and time.perf_counter() - t0 < 10
    err = capsys.readouterr().err
    assert "cannot reach the Dask scheduler" in err and err.count("\n") == 1
    assert not out.exists()


def test_cli_different_spec_refused_then_forced(tmp_path, capsys):
    out = tmp_path / "out"
    one = _write_spec(tmp_path, '[[parameter]]\nname = "planner.corner_speed"\nvalues = [0.02]\n')
    two = _write_spec(
        tmp_path, '[[parameter]]\nname = "planner.corner_speed"\nvalues = [0.015]\n', "two.toml"
    )
    assert main(["sweep", str(one), "-o", str(out), "-q", "--workers", "1"]) == 0
    capsys.readouterr()
    assert main(["sweep", str(two), "-o", str(out), "-q", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "different sweep spec" in err and err.count("\n") == 1
    assert main(["sweep", str(two), "-o", str(out), "-q", "--workers", "1", "--force"]) == 0
    assert [r["planner.corner_speed_m_per_s"] for r in read_results(out)] == [0.015]


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--workers", "0"], "--workers: must be an integer >= 1"),
        (["--workers", "two"], "--workers: must be an integer >= 1"),
        (["--timeout", "-1"], "--timeout: must be a positive number"),
    ],
)
def test_cli_bad_option_values_are_usage_errors(tmp_path, capsys, extra, words):
    spec = _write_spec(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(["sweep", str(spec), "-o", str(tmp_path / "out"), *extra])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_cli_workers_and_scheduler_are_exclusive(tmp_path, capsys):
    spec = _write_spec(tmp_path)
    argv = ["sweep", str(spec), "-o", str(tmp_path / "out"), "--workers", "2"]
    assert main([*argv, "--scheduler", "tcp://127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert "not both" in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_cli_interrupt_keeps_results_and_says_how_to_resume(tmp_path, capsys, monkeypatch):
    real = runner.evaluate_setting
    calls = []

    def flaky(setting):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(setting)

    monkeypatch.setattr(runner, "evaluate_setting", flaky)
    spec = _write_spec(tmp_path)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "-o", str(out), "-q", "--workers", "1"]) == 130
    err = capsys.readouterr().err
    assert "interrupted; 1 of 4 settings" in err and "resume" in err and err.count("\n") == 1
    assert len(read_results(out)) == 1


def test_import_loads_neither_dask_nor_tqdm():
    code = (
        "import sys, mk3s_control, mk3s_control.sweep; "
        "print(any(m.split('.')[0] in ('dask', 'distributed', 'tqdm') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_by_grid_point_summarises_the_draws_of_each_grid_point():
    res = run_sweep({"parameter": [CORNER, KP_REL], "samples": 2, "seed": 1})
    groups = res.by_grid_point()
    assert [g["planner.corner_speed_m_per_s"] for g in groups] == [0.015, 0.02]
    for g in groups:
        rows = [
            r
            for r in res.rows
            if r["planner.corner_speed_m_per_s"] == g["planner.corner_speed_m_per_s"]
        ]
        assert g["settings"] == 2 and g["failed"] == 0
        assert g["feasible_fraction"] == sum(r["feasible"] for r in rows) / 2
        assert g["worst_max_contour_error_m"] == max(r["max_contour_error_m"] for r in rows)
        assert g["median_max_contour_error_m"] <= g["worst_max_contour_error_m"]


# --------------------------------------------------------------------------- schema


def test_every_configuration_key_is_a_sweep_parameter():
    assert set(all_keys()) <= set(sw.SWEEPABLE)
    assert set(sw.SWEEPABLE) - set(all_keys()) == {"compensator.mu1", "compensator.mu2"}


@pytest.mark.parametrize("path", list(all_keys()))
def test_the_sweep_accepts_every_value_the_configuration_accepts(tmp_path, path):
    # the generic form of the bug of issue 12 (compensator.kind = "zpetc" was refused)
    pairs = valid_values(all_keys()[path])
    raws = [raw for raw, _ in pairs]
    # as mk3s-control sweep reads it: a spec file (JSON values are TOML values)
    spec_file = _write_spec(
        tmp_path, f'[[parameter]]\nname = "{path}"\nvalues = {json.dumps(raws)}\n'
    )
    spec = sw.load_sweep_spec(spec_file)
    assert len(spec) == len(raws)
    assert [setting_config(s).get_key(path) for s in spec.settings()] == [w for _, w in pairs]
    cfg_rows = [dict(s.values) for s in spec.settings()]
    assert all(set(r) == set(spec.parameter_columns) for r in cfg_rows)


@pytest.mark.parametrize("path", list(all_keys()))
def test_the_sweep_refuses_what_the_configuration_refuses(path):
    k = all_keys()[path]
    for raw in invalid_values(k):
        if k.kind == "pair" and isinstance(raw, float):
            continue  # the sweep's shorthand: one number for mu1 = mu2
        with pytest.raises(SweepError) as exc:
            sweep_spec({"parameter": [{"name": path, "values": [raw]}]})
        assert f"{path} must be" in str(exc.value) and "\n" not in str(exc.value)


def test_the_new_compensator_kinds_run_in_a_sweep():
    res = run_sweep({"parameter": [{"name": "compensator.kind", "values": ["inverse", "zpetc"]}]})
    assert [r["compensator.kind"] for r in res.rows] == ["inverse", "zpetc"]
    assert all(r["status"] == "ok" for r in res.rows), [r["error"] for r in res.rows]


def test_vector_grid_values_get_one_column_per_entry_with_the_schema_unit():
    spec = sweep_spec(
        {
            "parameter": [
                {"name": "servo.max_joint_accel", "values": [0.7, [0.6, 0.7, 0.8]]},
                {"name": "compensator.regulator_poles", "values": [[-50, -70]]},
                {"name": "path.points", "values": [[[0.35, 0, 0.1], [0.3, 0.05, 0.2]]]},
            ]
        }
    )
    assert spec.parameter_columns == (
        "servo.max_joint_accel_j1_rad_per_s2",
        "servo.max_joint_accel_j2_rad_per_s2",
        "servo.max_joint_accel_j3_rad_per_s2",
        "compensator.regulator_poles_mu1_rad_per_s",
        "compensator.regulator_poles_mu2_rad_per_s",
        "path.points_m",
    )
    first, second = spec.settings()
    assert dict(first.values)["servo.max_joint_accel_j2_rad_per_s2"] == 0.7
    assert json.loads(dict(first.values)["path.points_m"]) == [[0.35, 0, 0.1], [0.3, 0.05, 0.2]]
    cfg = setting_config(second)
    assert cfg.servo.max_joint_accel == (0.6, 0.7, 0.8)
    assert (cfg.poles.mu1, cfg.poles.mu2) == (-50.0, -70.0)
    assert cfg.path.points == ((0.35, 0.0, 0.1), (0.3, 0.05, 0.2))


def test_relative_values_need_numbers_in_the_base():
    with pytest.raises(SweepError, match="needs real numbers in the base, planner.accel_headroom"):
        sweep_spec(
            {"parameter": [{"name": "planner.accel_headroom", "values": [1.5], "relative": True}]}
        )
    with pytest.raises(SweepError, match="relative = true needs a numeric key"):
        sweep_spec({"parameter": [{"name": "path.points", "values": [1.0], "relative": True}]})
    spec = sweep_spec(
        {"parameter": [{"name": "planner.accel_headroom", "values": [1.5], "relative": True}]},
        base=default_config().replace(accel_headroom=1.2),
    )
    assert setting_config(spec.settings()[0]).planner.accel_headroom == pytest.approx(1.8)


def test_grid_points_are_ranked_by_feasible_share_then_worst_case():
    from mk3s_control.sweep import SweepResult, summary_lines

    spec = sweep_spec(
        {
            "samples": 3,
            "seed": 0,
            "parameter": [
                {"name": "compensator.observer_pole", "values": [-100.0, -200.0, -300.0]},
                KP_REL,
            ],
        }
    )
    col = "compensator.observer_pole_rad_per_s"
    # per grid point: (feasible flags of the 3 draws, max contour errors [m])
    table = {
        -100.0: ([True, False, False], [0.9e-3, 1.2e-3, 1.1e-3]),
        -200.0: ([True, True, False], [0.9e-3, 0.95e-3, 2.0e-3]),  # most feasible: first
        -300.0: ([True, False, False], [0.9e-3, 1.5e-3, 1.05e-3]),  # ties -100, worse worst
    }
    rows = []
    for g, (feas, err) in table.items():
        for k in range(3):
            rows.append(
                {
                    "index": len(rows),
                    col: g,
                    "status": "ok",
                    "feasible": feas[k],
                    "max_contour_error_m": err[k],
                    "motion_time_s": 6.0,
                    **{f"saturated_fraction_j{j}": 0.0 for j in (1, 2, 3)},
                }
            )
    ranked = SweepResult(spec=spec, rows=tuple(rows)).ranked_grid_points()
    assert [g[col] for g in ranked] == [-200.0, -100.0, -300.0]
    assert [g["rank"] for g in ranked] == [1, 2, 3]
    assert ranked[0]["feasible_fraction"] == pytest.approx(2 / 3)
    lines = summary_lines(SweepResult(spec=spec, rows=tuple(rows)))
    assert lines[1].startswith(f"  1. {col} = -200: feasible 67 %")
    assert not any(line.startswith("best:") for line in lines)  # no draw is "best"
