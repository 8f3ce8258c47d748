"""Files for robot software: sidecar, metrics.json (both methods), --json, npz, JointTrajectory."""

import csv
import json
from fractions import Fraction

import numpy as np
import pytest

import mk3s_control
from mk3s_control.cli.app import main
from mk3s_control.config import config_from_dict, config_to_toml, load_config
from mk3s_control.outputs.export import (
    joint_trajectory,
    read_npz,
    read_npz_taught,
    time_from_start,
)
from mk3s_control.outputs.metadata import config_digest
from mk3s_control.trajectory import Trajectory, read_taught_data


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """`simulate` of a configuration that is not the default (sample time 2 ms), both methods."""
    tmp = tmp_path_factory.mktemp("sim")
    cfg = tmp / "my.toml"
    cfg.write_text(config_to_toml().replace("sample_time = 0.001", "sample_time = 0.002"))
    out = tmp / "out"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["simulate", str(cfg), "-o", str(out), "--json"]) == 0
    return cfg, out, buf.getvalue()


def _header(path):
    with open(path, newline="") as fh:
        return next(csv.reader(fh))


def test_sidecar_describes_every_column_with_units_and_the_configuration(simulated):
    cfg, out, _ = simulated
    side = json.loads((out / "trajectory.json").read_text())
    # the sidecar's columns are the file's, in order (an independent read of the CSV header)
    assert [c["name"] for c in side["columns"]] == _header(out / "trajectory.csv")
    units = {c["name"]: c["unit"] for c in side["columns"]}
    assert units["t"] == "s" and units["q1"] == "rad" and units["qd2"] == "rad/s"
    assert units["qdd3"] == "rad/s^2" and units["u1"] == "rad" and units["speed"] == "m/s"
    assert all(c["description"] for c in side["columns"])
    traj = Trajectory.from_csv(out / "trajectory.csv")
    assert side["sample_time_s"] == pytest.approx(np.diff(traj.t).mean(), rel=1e-9)
    assert side["sample_time_s"] == pytest.approx(0.002, rel=1e-12)  # the edited key
    assert side["samples"] == len(traj)
    assert side["joint_names"] == ["joint1", "joint2", "joint3"]
    assert side["package"]["version"] == mk3s_control.__version__
    assert set(side["naming"]) == {"q", "u", "theta"}
    assert "planned" in side["naming"]["q"] and "servo" in side["naming"]["theta"]
    # the configuration reads back to the one that ran
    config = load_config(cfg)
    assert config_from_dict(side["configuration"]) == config
    assert side["config_digest"] == config_digest(config)


def test_metrics_json_holds_both_methods_and_the_configuration(simulated):
    cfg, out, stdout = simulated
    from mk3s_control.closedloop.experiment import run_experiment

    doc = json.loads((out / "metrics.json").read_text())
    assert json.loads(stdout) == doc  # --json prints the same document
    assert set(doc["methods"]) == {"proposed", "conventional"}
    config = load_config(cfg)
    assert config_from_dict(doc["configuration"]) == config
    for method in ("proposed", "conventional"):
        m = run_experiment(config, method=method).metrics  # recomputed here
        entry = doc["methods"][method]
        assert entry["method"] == method
        # two runs of one computation agree to ~1e-9 on numpy 1.x, whose AVX-512 loops round
        # differently by memory layout (see .ci/run); bit for bit on numpy 2
        assert entry["motion_time_s"] == pytest.approx(m.motion_time_s, rel=1e-6)
        assert entry["max_contour_error_m"] == pytest.approx(m.max_contour_error_m, rel=1e-6)
        assert entry["saturated_fraction"] == pytest.approx(m.saturated_fraction, abs=1e-6)
    # the top level is the run whose files were written (the proposed one), as before
    assert doc["method"] == "proposed"
    assert doc["max_contour_error_m"] == doc["methods"]["proposed"]["max_contour_error_m"]


def test_no_compare_writes_one_method(tmp_path):
    assert (
        main(["simulate", "--no-compare", "--method", "conventional", "-o", str(tmp_path / "o")])
        == 0
    )
    doc = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert list(doc["methods"]) == ["conventional"] and doc["method"] == "conventional"


def test_models_json(capsys):
    kp, kv, mu1, mu2, gamma = 12.0, 20.0, -50.0, -70.0, -300.0
    args = ["models", "--json", "--kp", "12", "--kv", "20", "--mu1", "-50", "--mu2", "-70"]
    assert main([*args, "--gamma", "-300"]) == 0
    doc = json.loads(capsys.readouterr().out)
    g, f, t = doc["servo"], doc["compensator"], doc["tracking"]
    assert (g["name"], f["name"], t["name"]) == ("G", "F", "T")
    assert (f["input"], f["output"], t["output"]) == ("q", "u", "theta")
    # eq. (4): Kp Kv / (s^2 + Kv s + Kp Kv), typed out here
    np.testing.assert_allclose(g["den"], [1, kv, kp * kv], rtol=1e-15)
    np.testing.assert_allclose(g["num"], [kp * kv], rtol=1e-15)
    assert g["damping_ratio"] == pytest.approx(np.sqrt(kv / kp) / 2, rel=1e-12)
    # T's poles are the chosen ones, its zero -Q/P with Q = -mu1 mu2 gamma; F(0) = +1
    poles = sorted(p["real"] if isinstance(p, dict) else p for p in t["poles_rad_per_s"])
    np.testing.assert_allclose(poles, sorted([mu1, mu2, gamma]), rtol=1e-9)
    assert t["Q"] == pytest.approx(-mu1 * mu2 * gamma, rel=1e-12)
    assert t["zero_rad_per_s"] == pytest.approx(-t["Q"] / t["P"], rel=1e-12)
    assert f["dc_gain"] == pytest.approx(1.0, rel=1e-12)


def test_joint_trajectory_fields_lengths_and_exact_times(simulated, tmp_path):
    _, out, _ = simulated
    dest = tmp_path / "jt.json"
    src = out / "trajectory.csv"
    assert main(["export", str(src), "--format", "joint-trajectory", "-o", str(dest)]) == 0
    msg = json.loads(dest.read_text())
    traj = Trajectory.from_csv(src)
    assert set(msg) == {"header", "joint_names", "points"}
    assert msg["joint_names"] == ["joint1", "joint2", "joint3"]
    assert len(msg["points"]) == len(traj)
    for p in msg["points"]:
        assert set(p) == {"positions", "velocities", "accelerations", "effort", "time_from_start"}
        assert len(p["positions"]) == len(p["velocities"]) == len(p["accelerations"]) == 3
        assert set(p["time_from_start"]) == {"sec", "nanosec"}
        assert all(isinstance(v, int) for v in p["time_from_start"].values())
        assert 0 <= p["time_from_start"]["nanosec"] < 10**9
    ns = [
        p["time_from_start"]["sec"] * 10**9 + p["time_from_start"]["nanosec"]
        for p in msg["points"]
    ]
    assert ns == [2_000_000 * k for k in range(len(traj))]  # 2 ms, exactly
    # the plan, to the bit (JSON floats are shortest round-trip reprs)
    np.testing.assert_array_equal([p["positions"] for p in msg["points"]], traj.q)
    np.testing.assert_array_equal([p["velocities"] for p in msg["points"]], traj.qd)
    np.testing.assert_array_equal([p["accelerations"] for p in msg["points"]], traj.qdd)


def test_joint_trajectory_of_the_taught_data(simulated, tmp_path):
    _, out, _ = simulated
    dest = tmp_path / "taught.json"
    args = ["export", str(out / "trajectory.csv"), "--format", "joint-trajectory"]
    assert main([*args, "-o", str(dest), "--signal", "taught", "--joint-names", "a,b,c"]) == 0
    msg = json.loads(dest.read_text())
    assert msg["joint_names"] == ["a", "b", "c"]
    u = read_taught_data(out / "trajectory.csv")
    np.testing.assert_array_equal([p["positions"] for p in msg["points"]], u)
    assert all(p["velocities"] == [] and p["accelerations"] == [] for p in msg["points"])


def test_time_from_start_is_exact_for_any_sample_time():
    # k / 3 s: never near a half nanosecond, so rounding k * 1e9 / 3 is unambiguous
    stamps = time_from_start(10, 1 / 3)
    ns = [s["sec"] * 10**9 + s["nanosec"] for s in stamps]
    assert ns == [round(Fraction(k * 10**9, 3)) for k in range(10)]
    assert time_from_start(3, 1e-3)[2] == {"sec": 0, "nanosec": 2_000_000}
    assert time_from_start(1001, 1e-3)[1000] == {"sec": 1, "nanosec": 0}


def test_npz_round_trips_through_trajectory(simulated, tmp_path):
    _, out, _ = simulated
    src = out / "trajectory.csv"
    dest = tmp_path / "t.npz"
    assert main(["export", str(src), "--format", "npz", "-o", str(dest)]) == 0
    traj, back = Trajectory.from_csv(src), read_npz(dest)
    for name in ("t", "q", "qd", "qdd", "x", "speed", "labels"):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name))
    np.testing.assert_array_equal(read_npz_taught(dest), read_taught_data(src))
    with np.load(dest, allow_pickle=False) as data:  # no pickled objects inside
        meta = json.loads(str(data["metadata"]))
        assert float(data["sample_time"]) == traj.sample_time
        assert list(data["joint_names"]) == ["joint1", "joint2", "joint3"]
    assert meta["source_sidecar"]["file"] == "trajectory.csv"  # the sidecar came along


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--format", "npz", "--signal", "plan"], "--signal applies to joint-trajectory"),
        (["--format", "joint-trajectory", "--joint-names", "a,a,b"], "joint_names must be 3"),
    ],
)
def test_export_errors_are_one_line(simulated, tmp_path, capsys, extra, match):
    _, out, _ = simulated
    assert main(["export", str(out / "trajectory.csv"), "-o", str(tmp_path / "x"), *extra]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1
    assert not (tmp_path / "x").exists()


def test_taught_signal_needs_taught_data(tmp_path, capsys):
    from mk3s_control.closedloop.experiment import plan_experiment

    src = tmp_path / "plan.csv"
    plan_experiment().trajectory.to_csv(src)  # no u columns
    assert joint_trajectory(Trajectory.from_csv(src))["points"]
    args = ["export", str(src), "--format", "joint-trajectory", "-o", str(tmp_path / "o.json")]
    assert main([*args, "--signal", "taught"]) == 2
    assert "no taught data" in capsys.readouterr().err
