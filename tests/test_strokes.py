"""Every stroke kept (issue 20): stop points, the corner criterion, vertex misses, toolpath files.

The vertex misses are measured here on the sampled plan, independently of the planner (brute
force over every sample), and held against the planner's own values (``|BR|`` of each arc).
The G-code files under tests/data/ are our own (repeated points, Z-only moves, G2/G3 arcs,
out-and-back strokes, G20 inches).
"""

import json
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from printed import assert_same_printout, matches_printed

import mk3s_control as mk
from mk3s_control.cli.app import main
from mk3s_control.closedloop.metrics import vertex_misses
from mk3s_control.closedloop.promises import promise_violations, vertex_warnings
from mk3s_control.config import ConfigError, config_from_dict, load_config
from mk3s_control.config.digest import config_digest
from mk3s_control.config.tables import CHAPTER_POINTS
from mk3s_control.models.kinematics import Arm
from mk3s_control.planner import (
    ObjectivePath,
    PlannerParams,
    build_proposed_plan,
    check_constraints,
)
from mk3s_control.planner.corners import (
    STOP_MISS,
    VERTEX_SHARE,
    round_corners,
    tangent_corner,
)
from mk3s_control.slack import PLAN_RTOL, SIM_RTOL, beyond, within

DATA = Path(__file__).resolve().parent / "data"
RHO = 1e-3
#: Where the files are placed: their 20-40 mm drawings in a comfortable part of the workspace.
FILES = {
    "strokes_letters.nc": [0.32, -0.02, 0.2],
    "strokes_arcs.nc": [0.32, -0.015, 0.2],
    "strokes_square.nc": [0.33, -0.01, 0.2],
}


def _spike(deg, length=0.1):
    """Out along x to (0.40, 0, 0.2), back at ``deg`` degrees from the way it came."""
    b = math.radians(deg)
    c = np.array([0.40, 0.0, 0.2])
    return [
        (0.30, 0.0, 0.2),
        tuple(c),
        tuple(c + length * np.array([-math.cos(b), math.sin(b), 0])),
    ]


NUDGED = [(0.35, 0, 0.2), (0.40, 0, 0.2), (0.35, 1e-6, 0.2)]  # the silently cut stroke
#: Lettering-like: an M (53 degree tips, a 9.5 degree return) and an out-and-back stroke; no
#: stroke passes over another's vertex (there the nearest planned point would be another
#: stroke's, and the planner's corner-local miss larger than the sampled one).
LETTERS = [
    (0.30, 0.0, 0.2),
    (0.30, 0.03, 0.2),
    (0.315, 0.0, 0.2),
    (0.33, 0.03, 0.2),
    (0.33, 0.0, 0.2),
    (0.335, 0.03, 0.2),
    (0.355, 0.03, 0.2),
    (0.345, 0.03, 0.2),
]


def _sampled_misses(traj, vertices):
    """Brute force: the distance from each vertex to the nearest planned sample [m]."""
    d = np.linalg.norm(traj.x[None, :, :] - np.asarray(vertices)[:, None, :], axis=2)
    return d.min(axis=1)


# ----------------------------------------------------------------- the corner decision
def test_round_corners_agrees_with_the_geometry_of_each_arc():
    # the vectorised formula r (1 - sin(beta/2)) / sin(beta/2) against |BR| of the constructed
    # arc, at full size and reduced, in both modes; a stop exactly where the tube's arc misses
    # by more than 2.5 rho
    rng = np.random.default_rng(5)
    beta = np.radians(
        np.concatenate([[0.0, 1e-7, 20.0, 47.0, 47.5, 54.5, 90.0, 179.0], rng.uniform(1, 179, 40)])
    )
    max_tl = np.where(rng.random(beta.size) < 0.5, np.inf, rng.uniform(1e-4, 5e-3, beta.size))
    b = np.array([0.35, 0.0, 0.2])
    for crit in ("path", "vertex"):
        rc = round_corners(beta, RHO, max_tl, crit)
        full = round_corners(beta, RHO, max_tl, "path")
        for i, angle in enumerate(beta):
            a = b + 0.05 * np.array([1.0, 0.0, 0.0])
            c = b + 0.05 * np.array([math.cos(angle), math.sin(angle), 0.0])
            if angle < 1e-9:
                assert rc.stop[i]
                continue
            tube = tangent_corner(a, b, c, RHO, max_tl[i])
            assert rc.stop[i] == (tube.vertex_miss > STOP_MISS * RHO)
            if rc.stop[i]:
                assert rc.vertex_miss[i] == 0.0 and rc.radius[i] == 0.0
                continue
            arc = tangent_corner(a, b, c, rc.rho_arc[i], max_tl[i])
            assert rc.radius[i] == pytest.approx(arc.radius, rel=1e-12)
            assert rc.vertex_miss[i] == pytest.approx(arc.vertex_miss, rel=1e-9, abs=1e-15)
            # the tube (7) in both modes; r (1 - sin(beta/2)) loses the digits of r / rho
            # (up to 2.6e4 at 179 deg without a length bound)
            assert within(arc.max_deviation, RHO, 1e-9)
            if crit == "vertex":
                assert within(arc.vertex_miss, VERTEX_SHARE * RHO, 1e-9)
                assert rc.radius[i] <= full.radius[i]  # a smaller arc than the tube's


def test_the_chapters_corners_stay_rounded():
    plan = build_proposed_plan(ObjectivePath(CHAPTER_POINTS))
    assert plan.stops == () and len(plan.corners) == 2
    # 55 and 54 degrees: rho / sin(beta/2) = 2.15 and 2.19 rho, below STOP_MISS
    np.testing.assert_allclose(plan.vertex_misses, [2.151e-3, 2.185e-3], atol=1e-6)


# ----------------------------------------------------------------- plans: stops and misses
@pytest.mark.parametrize("criterion", ["path", "vertex"])
@pytest.mark.parametrize(
    "pts",
    [NUDGED, _spike(11.0), _spike(0.0), LETTERS, list(CHAPTER_POINTS)],
    ids=["nudged reversal", "11 deg spike", "reversal", "letters", "chapter"],
)
def test_the_planner_s_vertex_misses_are_the_sampled_plan_s(pts, criterion):
    path = ObjectivePath(pts)
    robot, planner = mk.RobotParams(), PlannerParams(corner_criterion=criterion)
    plan = build_proposed_plan(path, robot, planner)
    assert len(plan.points) == len(pts)  # no collinear point dropped: one miss per vertex
    traj = plan.sample()
    assert check_constraints(traj, path, robot, planner).ok  # (5)-(7) at every sample
    sampled = _sampled_misses(traj, pts[1:-1])
    # the continuous arc is at least as near as any sample (a sample is on it or on a line),
    # and its nearest point R is within half a sample's travel of a sample
    half_step = 0.5 * float(traj.speed.max()) * traj.sample_time
    arc = np.ones(len(sampled), dtype=bool)
    arc[[k - 1 for k in plan.stops]] = False
    assert np.all(sampled[arc] >= plan.vertex_misses[arc] - 1e-12)
    assert np.all(sampled[arc] <= plan.vertex_misses[arc] + half_step + 1e-9)
    # a stop point is reached: at rest within a sample's travel at the limits (~1e-7 m)
    assert np.all(plan.vertex_misses[~arc] == 0.0) and np.all(sampled[~arc] < 1e-6)
    if criterion == "vertex":
        assert within(sampled, RHO, PLAN_RTOL)  # every vertex within rho, at the samples
    else:
        assert within(sampled, STOP_MISS * RHO, PLAN_RTOL)


def test_vertex_misses_is_the_distance_to_the_polyline_of_the_samples():
    # against brute force over every chord of a random polyline
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.normal(0, 1e-3, (300, 3)), axis=0)
    v = x[rng.integers(0, 300, 25)] + rng.normal(0, 3e-4, (25, 3))
    a, ab = x[:-1], np.diff(x, axis=0)
    w = v[:, None, :] - a[None]
    lam = np.clip(np.einsum("kij,ij->ki", w, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
    brute = np.linalg.norm(w - lam[..., None] * ab, axis=2).min(axis=1)
    got = vertex_misses(x, v)
    # the nearest sample's two chords: exact unless another chord is nearer, and then by
    # less than half the longest chord
    assert np.all(got >= brute - 1e-15)
    assert np.all(got <= brute + 0.5 * np.linalg.norm(ab, axis=1).max())
    assert np.mean(np.isclose(got, brute, rtol=0, atol=1e-15)) > 0.9
    assert vertex_misses(x, np.zeros((0, 3))).shape == (0,)


# ----------------------------------------------------------------- closed loop
@pytest.mark.parametrize(
    "pts, criterion",
    [(NUDGED, "path"), (_spike(11.0), "path"), (LETTERS, "path"), (LETTERS, "vertex")],
    ids=["nudged reversal", "11 deg spike", "letters path", "letters vertex"],
)
def test_stop_points_keep_the_closed_loop_within_rho_without_saturation(pts, criterion):
    cfg = mk.Config().replace_key("path.points", pts)
    cfg = cfg.replace_key("planner.corner_criterion", criterion)
    res = mk.run_experiment(cfg)
    m = res.metrics
    assert within(m.max_contour_error_m, RHO, SIM_RTOL)
    assert within(max(m.max_demand_over_limit), 1.0, SIM_RTOL)
    assert max(m.saturated_fraction) == 0.0
    assert promise_violations(res) == () and vertex_warnings(res) == ()
    # the metrics' misses are the sampled plan's (independent brute force)
    planned = Arm.of(cfg.robot_params).forward(res.trajectory.q)
    brute = np.linalg.norm(planned[None] - np.asarray(pts[1:-1])[:, None], axis=2).min(axis=1)
    assert np.all(np.asarray(m.vertex_misses_m) <= brute + 1e-15)
    assert m.max_vertex_miss_m == max(m.vertex_misses_m)
    if criterion == "vertex":
        assert within(m.max_vertex_miss_m, RHO, PLAN_RTOL)
    if pts is NUDGED:  # the whole 50 mm out and back is drawn: the tip is reached
        assert m.vertex_misses_m[0] < 1e-6


def test_a_shortened_stroke_is_one_warning_phrase():
    # a run whose plan misses vertices by 9.8 and 3 mm in path mode (a plan from elsewhere):
    # named, the worst first, and none in vertex mode (there it is a broken promise)
    metrics = SimpleNamespace(vertex_misses_m=(1e-3, 9.8e-3, 3e-3))
    for crit, warned in (("path", True), ("vertex", False)):
        cfg = mk.Config().replace_key("planner.corner_criterion", crit)
        run = SimpleNamespace(method="proposed", config=cfg, metrics=metrics)
        got = vertex_warnings(run)
        if warned:
            assert got == ("vertex 2 missed by 9.8 mm > 2.5 x tolerance 1 mm (and 1 more)",)
        else:
            assert got == ()
    conv = SimpleNamespace(method="conventional", config=mk.Config(), metrics=metrics)
    assert vertex_warnings(conv) == ()
    # a miss within the slack of its bound is no warning (issue 20's 0.0200000067 m/s case)
    near = SimpleNamespace(vertex_misses_m=(2.5e-3 * (1 + 1e-13),))
    assert (
        vertex_warnings(SimpleNamespace(method="proposed", config=mk.Config(), metrics=near)) == ()
    )


# ----------------------------------------------------------------- toolpath files
def _file_config(name, criterion="path", **path):
    body = {"file": str(DATA / name), "offset": FILES[name], **path}
    return config_from_dict({"path": body, "planner": {"corner_criterion": criterion}})


@pytest.mark.parametrize("criterion", ["path", "vertex"])
@pytest.mark.parametrize("name", list(FILES))
def test_gcode_files_plan_and_simulate_within_rho(name, criterion):
    cfg = _file_config(name, criterion)
    res = mk.run_experiment(cfg)
    m = res.metrics
    assert within(m.max_contour_error_m, RHO, SIM_RTOL)
    assert within(max(m.max_demand_over_limit), 1.0, SIM_RTOL) and max(m.saturated_fraction) == 0
    assert promise_violations(res) == () and vertex_warnings(res) == ()
    pts = np.asarray(cfg.path_points)
    sampled = _sampled_misses(res.trajectory, pts[1:-1])
    # the chords through the samples come nearer than the samples by at most half a step
    half_step = 0.5 * float(res.trajectory.speed.max()) * res.trajectory.sample_time
    got = np.asarray(m.vertex_misses_m)
    assert np.all(got <= sampled + 1e-15) and np.all(got >= sampled - half_step)
    if criterion == "vertex":
        assert within(sampled, RHO, PLAN_RTOL)  # every vertex within rho, at every sample
    # the planned path starts at the first programmed position and ends at the last
    x = res.trajectory.x
    assert np.linalg.norm(x[0] - pts[0]) < 1e-9 and np.linalg.norm(x[-1] - pts[-1]) < 1e-9


def test_the_files_hold_what_the_tests_say():
    letters = _file_config("strokes_letters.nc")
    pre = letters.toolpath.preprocessing
    assert pre.duplicates_merged >= 1  # the repeated point
    pts = np.asarray(letters.path_points) - FILES["strokes_letters.nc"]
    # G20: the T's 1 inch stem is 25.4 mm; the bar goes out 0.4 in and back 0.8 in
    np.testing.assert_allclose(pts[2], [0, 0.0254, 0], atol=1e-12)
    np.testing.assert_allclose(pts[3], [-0.01016, 0.0254, 0], atol=1e-12)
    np.testing.assert_allclose(pts[4], [0.01016, 0.0254, 0], atol=1e-12)
    plan = build_proposed_plan(ObjectivePath(letters.path_points))
    assert 3 in plan.stops  # the out-and-back's tip is a stop point
    arcs = _file_config("strokes_arcs.nc")
    assert arcs.toolpath.arcs == 2 and arcs.toolpath.preprocessing.duplicates_merged >= 1


# ----------------------------------------------------------------- the configuration
def test_a_relative_file_is_relative_to_the_configuration(tmp_path, monkeypatch):
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "sq.nc").write_bytes((DATA / "strokes_square.nc").read_bytes())
    cfg_file = tmp_path / "parts" / "run.toml"
    cfg_file.write_text('[path]\nfile = "sq.nc"\noffset = [0.33, -0.01, 0.2]\n')
    monkeypatch.chdir(tmp_path)  # not the configuration's folder
    cfg = load_config(cfg_file)
    assert Path(cfg.path.file) == tmp_path / "parts" / "sq.nc"
    assert cfg.path_points == _file_config("strokes_square.nc").path_points
    # a changed file is another run: the digest covers the file's bytes, not only its name
    before = config_digest(cfg)
    with open(tmp_path / "parts" / "sq.nc", "a") as f:
        f.write("G1 X5\n")
    assert config_digest(load_config(cfg_file)) != before


@pytest.mark.parametrize(
    "text, words",
    [
        ('file = "missing.nc"', "path.file: "),
        ('file = "bad.nc"', "path.file: "),
        (
            'file = "sq.nc"\npoints = [[0.35, 0, 0.1], [0.3, 0.05, 0.2]]',
            "path.file and path.points",
        ),
        ("file = 3", "path.file must be a file name"),
        ("rapids = 1", "path.rapids must be true or false"),
        ("offset = [0.1, 0.2]", "path.offset must be a list of 3 numbers"),
        ("scale = 0", "path.scale must be a number > 0"),
    ],
)
def test_path_key_errors_are_one_line_naming_the_key(tmp_path, capsys, text, words):
    (tmp_path / "sq.nc").write_bytes((DATA / "strokes_square.nc").read_bytes())
    (tmp_path / "bad.nc").write_text("G21\nG1 X1 Y\nG1 X2 Y2 Q\n")
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[path]\n{text}\n")
    with pytest.raises(ConfigError) as exc:
        load_config(cfg)
    msg = str(exc.value)
    assert msg.startswith(words) and "\n" not in msg, msg
    assert main(["simulate", str(cfg), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err and "Traceback" not in err


def test_corner_criterion_is_checked_where_it_is_given():
    with pytest.raises(ConfigError, match='^planner.corner_criterion must be "path" or "vertex"'):
        mk.Config(corner_criterion="tips")
    with pytest.raises(ValueError, match="^corner_criterion must be one of"):
        PlannerParams(corner_criterion="tips")


def test_the_path_command_describes_a_configuration(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        f'[path]\nfile = "{DATA / "strokes_letters.nc"}"\noffset = [0.32, -0.02, 0.2]\n'
    )
    assert main(["path", str(cfg)]) == 0
    out = capsys.readouterr().out.splitlines()
    tp = load_config(cfg).toolpath
    pre = tp.preprocessing
    assert out[0].startswith(f"{tp.source}: {pre.points_kept} points ({pre.points_read} read")
    assert f"{pre.duplicates_merged} duplicates merged" in out[3]
    assert out[-1].startswith("reachable: yes")
    chapter = tmp_path / "p.toml"
    chapter.write_text("[planner]\ntolerance = 0.002\n")
    assert main(["path", str(chapter)]) == 0
    assert capsys.readouterr().out.startswith("[path] points: 4 points")


def test_simulate_on_a_file_reports_the_preprocessing(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[path]\nfile = "{DATA / "strokes_square.nc"}"\noffset = [0.33, -0.01, 0.2]\n')
    out = tmp_path / "out"
    assert main(["simulate", str(cfg), "-o", str(out), "--no-compare"]) == 0
    printed = capsys.readouterr()
    assert printed.err == ""
    assert printed.out.startswith("path: ") and "1 duplicates and 0 points" in printed.out
    metrics = json.loads((out / "metrics.json").read_text())
    side = json.loads((out / "trajectory.json").read_text())
    for doc in (metrics["toolpath"], side["toolpath"]):
        assert doc["points_read"] == 8 and doc["duplicates_merged"] == 1
        assert doc["points_kept"] == 7 and doc["collinear_merged"] == 0
    assert metrics["shortened_strokes"] == [] and len(metrics["vertex_misses_m"]) == 5


# ----------------------------------------------------------------- the README's numbers
README = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
ROOT = Path(__file__).resolve().parents[1]


def _block(command):
    m = re.search(r"```text\n\$ " + re.escape(command) + r"\n(.*?)```", README, re.S)
    assert m, f"README has no example output of {command!r}"
    return m.group(1)


def test_the_readme_s_toolpath_examples_are_what_the_commands_print(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)  # the example's file names are relative to the repository
    assert main(["path", "examples/letters.toml"]) == 0
    assert_same_printout(
        capsys.readouterr().out, _block("mk3s-control path examples/letters.toml")
    )
    out = tmp_path / "letters"
    assert main(["simulate", "examples/letters.toml", "--no-compare", "-o", str(out)]) == 0
    printed = capsys.readouterr().out.replace(str(out), "results/letters")
    command = "mk3s-control simulate examples/letters.toml --no-compare -o results/letters"
    assert_same_printout(printed, _block(command))


def test_the_readme_s_corner_numbers():
    text = " ".join(README.split())
    path, vertex = (
        mk.run_experiment(mk.Config(corner_criterion=c)).metrics for c in ("path", "vertex")
    )
    said = re.search(
        r"miss their vertices by ([\d.]+) and ([\d.]+) mm \(with `\"vertex\"`: ([\d.]+) mm, in "
        r"([\d.]+) s of motion instead of ([\d.]+) s\)",
        text,
    )
    assert said, "README's corner sentence changed"
    for value, printed in zip(
        (
            *(1e3 * np.asarray(path.vertex_misses_m)),
            1e3 * vertex.max_vertex_miss_m,
            vertex.motion_time_s,
            path.motion_time_s,
        ),
        said.groups(),
        strict=True,
    ):
        assert matches_printed(value, printed), (value, printed)
    nudged = mk.run_experiment(mk.Config().replace_key("path.points", NUDGED)).metrics
    assert "50 mm out and back (vertex missed by < 1e-6 m, 2.254 s, no saturation)" in text
    assert nudged.vertex_misses_m[0] < 1e-6 and matches_printed(nudged.motion_time_s, "2.254")
    assert max(nudged.saturated_fraction) == 0.0


def test_beyond_is_the_complement_of_within_element_by_element():
    rng = np.random.default_rng(1)
    bound = rng.uniform(0.1, 2.0, 200)
    value = bound * (1 + rng.choice([-1e-3, -1e-9, 0, 5e-7, 2e-6, 1e-3], 200))
    mask = beyond(value, bound, SIM_RTOL)
    assert mask.tolist() == [
        not within(float(x), float(b), SIM_RTOL) for x, b in zip(value, bound, strict=True)
    ]
    # a simulated demand at 1 + 5e-7 times its limit is not saturation
    assert not beyond(1 + 5e-7, 1.0, SIM_RTOL) and beyond(1 + 2e-6, 1.0, SIM_RTOL)


def test_toppra_rests_at_the_stop_points_too():
    # the time-optimal comparison on the same path: at a stop point two lines meet without
    # an arc (q'(s) jumps), so toppra must come to rest there as the planner does
    pytest.importorskip("toppra")
    from mk3s_control.optimal import compare_with_optimal

    c = compare_with_optimal(ObjectivePath(NUDGED))
    r = c.optimal
    stops = r.geometry.stop_points
    assert stops.size == 1
    at = np.isclose(r.gridpoints, stops[0], rtol=0, atol=1e-12)
    assert at.sum() == 1 and r.path_velocity[at][0] <= 1e-6  # at rest (1 um/s for toppra)
    assert within(r.violations.accel_ratio, 1.0, 1e-6)
    # toppra's time converges from above at first order in the grid (2000 intervals here):
    # the planner is within 1.02 of it (issue 20's target) and not far below it
    assert 0.99 <= c.planner_time / c.optimal_time <= 1.02
