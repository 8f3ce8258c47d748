"""Stop points are shown to the user (issue 20): metrics.json, the console, the sweep, the report.

The path has one reversal and one 11-degree spike, so by the geometry alone (both corners
far below the 47 degrees where a full-size arc misses its vertex by 2.5 rho) it has two stop
points; a collinear point before them makes the path's indices differ from the plan's own
(the planner drops it), so the indices reported must be the path's.  The sampled plan is
checked to rest at those vertices: an independent reason for the indices.
"""

import json
import math

import numpy as np
import pytest
from printed import matches_printed

from mk3s_control.cli.app import main
from mk3s_control.closedloop.experiment import run_experiment
from mk3s_control.closedloop.metrics import SUMMARY_ROWS, path_stop_points, summary_table
from mk3s_control.config import config_from_dict
from mk3s_control.models.kinematics import Arm
from mk3s_control.planner import ObjectivePath, build_proposed_plan
from mk3s_control.sweep import METRIC_COLUMNS, run_sweep, sweep_spec

RHO = 1e-3


def _stops_path():
    """Out along x (past a collinear point), back (a reversal), up, right, an 11 degree spike."""
    b = math.radians(11.0)
    pts = np.array(
        [
            (0.30, 0.0, 0.2),
            (0.33, 0.0, 0.2),  # collinear: on the way out, dropped by the planner
            (0.38, 0.0, 0.2),  # reversal: beta = 0
            (0.34, 0.0, 0.2),  # 90 degrees
            (0.34, 0.04, 0.2),  # 90 degrees
            (0.38, 0.04, 0.2),  # the spike's tip: 11 degrees
            (0.38 - 0.03 * math.cos(b), 0.04 + 0.03 * math.sin(b), 0.2),
        ]
    )
    return pts, (2, 5)


#: A path without sharp corners: 90 and 120 degree corners only.
SMOOTH = [(0.30, 0.0, 0.2), (0.36, 0.0, 0.2), (0.36, 0.05, 0.2), (0.32, 0.05 + 0.04 * 3**0.5, 0.2)]


def test_the_stop_points_are_the_path_s_sharp_corners_and_the_plan_rests_there():
    pts, stops = _stops_path()
    path = ObjectivePath(pts)
    beta = np.degrees(path.corner_angles)
    assert [k + 1 for k in np.flatnonzero(beta < 47.0)] == list(stops)  # the geometry
    plan = build_proposed_plan(path)
    assert len(plan.points) == len(pts) - 1  # the collinear point is dropped
    assert path_stop_points(plan) == stops
    traj = plan.sample()
    x = Arm.of(path.link_lengths).forward(np.asarray(traj.q))
    speed = np.linalg.norm(np.gradient(x, traj.sample_time, axis=0), axis=1)
    for k in stops:
        near = int(np.argmin(np.linalg.norm(x - pts[k], axis=1)))
        # at rest at the vertex: the nearest sample is at most half a sample from the rest, so
        # within a * t_s^2 / 8 and a * t_s / 2 of it (a < 1 m/s^2 at the end effector)
        assert np.linalg.norm(x[near] - pts[k]) < 1e-6
        assert speed[near] < 1e-3
    assert path_stop_points(build_proposed_plan(ObjectivePath(SMOOTH))) == ()


def test_simulate_writes_and_prints_the_stop_points(tmp_path, capsys, monkeypatch):
    pts, stops = _stops_path()
    monkeypatch.chdir(tmp_path)
    (tmp_path / "stops.toml").write_text(
        "[path]\npoints = " + json.dumps(pts.tolist()) + "\n", encoding="utf-8"
    )
    assert main(["simulate", "stops.toml", "--no-compare", "-o", "out"]) == 0
    printed = capsys.readouterr().out
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text(encoding="utf-8"))
    assert doc["stop_point_count"] == 2 and doc["stop_points"] == list(stops)
    assert doc["methods"]["proposed"]["stop_points"] == list(stops)
    miss = doc["max_vertex_miss_m"]
    assert miss == max(doc["vertex_misses_m"]) and miss > 0  # the 90-degree corners' arcs
    line = printed.strip().splitlines()[-1]
    head = "proposed: 2 stop points at path points 2, 5; largest vertex miss "
    assert line.startswith(head), line
    mm, ratio = line[len(head) :].split(" mm (")
    assert matches_printed(1e3 * miss, mm) and matches_printed(miss / RHO, ratio.split()[0])
    rows = dict(ln.rsplit(None, 1) for ln in printed.splitlines()[2:-1])
    assert rows["stop points"] == "2"
    assert matches_printed(1e3 * miss, rows["max vertex miss [mm]"])


def test_the_summary_table_and_the_sweep_have_the_stops_and_the_largest_miss():
    cfg = config_from_dict({"path": {"points": SMOOTH}})
    m = run_experiment(cfg).metrics
    assert m.stop_point_count == 0 and m.stop_points == ()
    labels = [label for label, _ in SUMMARY_ROWS]
    assert {"stop points", "max vertex miss [mm]"} <= set(labels)
    table = summary_table({"proposed": m})  # the report's summary table is this one
    assert table[1 + labels.index("stop points")].split()[-1] == "0"
    assert {"stop_point_count", "max_vertex_miss_m"} <= set(METRIC_COLUMNS)
    pts, stops = _stops_path()
    spec = sweep_spec(
        {"parameter": [{"name": "planner.corner_speed", "values": [0.02]}]},
        base=config_from_dict({"path": {"points": pts.tolist()}}),
    )
    (row,) = run_sweep(spec).rows
    assert row["status"] == "ok", row["error"]
    assert row["stop_point_count"] == len(stops)
    assert row["max_vertex_miss_m"] == pytest.approx(
        run_experiment(spec.base).metrics.max_vertex_miss_m, rel=1e-12
    )


def test_plan_prints_the_same_stop_points_and_miss_as_simulate(tmp_path, capsys, monkeypatch):
    # the plan's line measures its own samples; simulate's, the joint plan mapped forward: the
    # same positions to rounding, so the same line at its printed precision
    pts, stops = _stops_path()
    monkeypatch.chdir(tmp_path)
    (tmp_path / "stops.toml").write_text(
        "[path]\npoints = " + json.dumps(pts.tolist()) + "\n", encoding="utf-8"
    )
    assert main(["plan", "stops.toml", "-o", "planned"]) == 0
    planned = capsys.readouterr().out.strip().splitlines()
    assert main(["simulate", "stops.toml", "--no-compare", "-o", "out"]) == 0
    simulated = capsys.readouterr().out.strip().splitlines()[-1]
    line = [ln for ln in planned if ln.startswith("proposed: 2 stop points")]
    assert line == [simulated], (planned, simulated)
    assert "at path points 2, 5;" in simulated and list(stops) == [2, 5]
