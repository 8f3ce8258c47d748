"""Toolpaths from files (issue 20 items 1-2): the G-code reader, point files, placement, merging.

The files here are written by the tests themselves (small, with known
geometry); the public toolpaths the benchmark measures are not used.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mk3s_control.exceptions import ParameterError
from mk3s_control.io.gcode import GcodeError, read_gcode
from mk3s_control.io.toolpath import (
    DUPLICATE_DISTANCE,
    load_toolpath,
    place,
    preprocess,
    read_points,
)
from mk3s_control.planner.nearest import segment_distance
from mk3s_control.slack import PLAN_RTOL, within

MM = 1e-3


def close(actual, expected):
    # positions computed by a few float operations from the file's numbers: a picometre
    np.testing.assert_allclose(np.asarray(actual, float), np.asarray(expected, float), atol=1e-12)


def test_moves_in_mm_from_the_first_programmed_position():
    g = read_gcode(
        "%\n(a comment) G21 G90\nG0 Z5 ; safe height\nG0 X10 Y0\nG1 Z0 F300\nX20 S1000 M3\n",
        chord_error=1e-5,
    )
    # the start is the first programmed position: X and Y are taken from their first values
    close(
        g.points,
        [
            [10 * MM, 0, 5 * MM],
            [10 * MM, 0, 5 * MM],
            [10 * MM, 0, 5 * MM],
            [10 * MM, 0, 0],
            [20 * MM, 0, 0],
        ],
    )
    assert g.lines.tolist() == [3, 3, 4, 5, 6]
    assert g.rapid.tolist() == [False, True, True, False, False]


def test_inches_and_incremental_moves():
    g = read_gcode("G20 G91\nG1 X1 Y0 Z0\nX1\nG21 Y10\n", chord_error=1e-5)
    close(g.points[-3:], [[0.0254, 0, 0], [0.0508, 0, 0], [0.0508, 0.010, 0]])


def _on_circle(points, centre, r):
    return np.abs(np.linalg.norm(points - centre, axis=1) - r).max()


@pytest.mark.parametrize("e", [1e-4, 1e-5, 1e-6])
def test_a_full_circle_has_chords_within_the_chord_error(e):
    r = 10 * MM
    g = read_gcode("G17 G1 X10 Y0 Z0\nG2 X10 Y0 I-10 J0\n", chord_error=e)
    arc = g.points[2:]
    centre = np.array([0.0, 0.0, 0.0])
    assert _on_circle(arc, centre, r) < 1e-15
    assert np.allclose(arc[-1], [r, 0, 0])
    # the sagitta of every chord, from the midpoints: at most e, and the count is the fewest
    mids = 0.5 * (np.vstack([[r, 0, 0], arc[:-1]]) + arc)
    sagitta = r - np.linalg.norm(mids - centre, axis=1)
    # the sagitta is a difference of two numbers near r: a few of r's ulps beside the promise
    assert within(sagitta.max(), e + 4 * np.spacing(r), PLAN_RTOL)
    assert len(arc) == math.ceil(2 * math.pi / (2 * math.acos(1 - e / r)))
    # clockwise seen from +z: the second point has y < 0
    assert arc[0, 1] < 0


@pytest.mark.parametrize(
    "code, centre",
    [
        ("G3 X0 Y10 R10", (0.0, 0.0)),  # a quarter, counter-clockwise, the short way
        ("G2 X0 Y10 R10", (10.0, 10.0)),  # clockwise, the short way
        ("G3 X0 Y10 R-10", (10.0, 10.0)),  # counter-clockwise, the long way
        ("G3 X0 Y10 I-10 J0", (0.0, 0.0)),
    ],
)
def test_radius_and_centre_arcs(code, centre):
    g = read_gcode(f"G1 X10 Y0 Z0\n{code}\n", chord_error=1e-6)
    c = np.array([*centre, 0.0]) * MM
    assert _on_circle(g.points[1:], c, 10 * MM) < 1e-12
    assert np.allclose(g.points[-1], [0, 10 * MM, 0])


def test_arcs_in_the_other_planes_and_a_helix():
    zx = read_gcode("G18 G1 X0 Y0 Z10\nG2 X10 Z0 I0 K-10\n", chord_error=1e-6)
    assert np.allclose(zx.points[1:, 1], 0.0)  # y is the normal: unchanged
    assert _on_circle(zx.points[1:], np.zeros(3), 10 * MM) < 1e-12
    yz = read_gcode("G19 G1 X0 Y10 Z0\nG3 Y0 Z10 J-10 K0\n", chord_error=1e-6)
    assert np.allclose(yz.points[1:, 0], 0.0)
    helix = read_gcode("G17 G1 X10 Y0 Z0\nG3 X10 Y0 Z5 I-10 J0\n", chord_error=1e-6)
    z = helix.points[1:, 2]
    assert np.all(np.diff(z) > 0) and z[-1] == pytest.approx(5 * MM)


def test_non_moves_and_unknown_words_are_ignored():
    g = read_gcode(
        "G21\nN10 G0 X0 Y0 Z0\nG28 X5 Y5\nG92 X100\nG4 P1\nT1 M6\n/G1 X1\nG1 X2 Q7\n",
        chord_error=1e-5,
    )
    close(g.points[:, 0], [0, 0, 1 * MM, 2 * MM])


@pytest.mark.parametrize(
    "text, message",
    [
        ("G1 X0 Y0\nG1 X1.2.3\n", "line 2: cannot read the word"),
        ("G1 X0 Y0\nG2 X10 Y0 I3 J0\n", "line 2: the arc's end is off its circle"),
        ("G1 X0 (open comment\n", "line 1: an unclosed comment"),
        ("G2 X1 Y1 I1\n", "line 1: an arc before its start point is known"),
        ("G1 X0 Y0\nG2 X30 Y0 R10\n", "line 2: radius R = 10 mm is too small"),
        ("M3 S100\n", "no move"),
        ("G1 X0 Y0\nG1 X1 #5\n", "line 2: cannot read"),
    ],
)
def test_what_cannot_be_read_is_one_line_naming_the_line(text, message):
    with pytest.raises(GcodeError, match=message) as err:
        read_gcode(text, chord_error=1e-5, name="part.nc")
    assert "\n" not in str(err.value) and str(err.value).startswith("part.nc")


def test_placement_is_extrinsic_x_then_y_then_z():
    x = np.array([[1.0, 0.0, 0.0]])
    close(place(x, rotation_deg=(0, 0, 90)), [[0, 1, 0]])
    # about x first (x unchanged), then about the fixed y: x goes to -z
    close(place(x, rotation_deg=(90, 90, 0)), [[0, 0, -1]])
    # about the fixed y (x goes to -z), then about the fixed z (-z stays): the other order,
    # z first, would give +y
    close(place(x, rotation_deg=(0, 90, 90)), [[0, 0, -1]])
    out = place(x, scale=2.0, rotation_deg=(0, 0, 90), offset=(0.3, 0, 0.2))
    close(out, [[0.3, 2.0, 0.2]])


def test_preprocessing_merges_duplicates_and_short_straight_runs():
    rho = 1e-3
    line = np.column_stack([np.linspace(0, 0.02, 201), np.zeros(201), np.zeros(201)])  # 0.1 mm
    pts = np.vstack([line[:1], line[:1], line, [[0.02, 0.03, 0.0]], [[0.02, 0.03, 0.0]]])
    kept, dups, straight = preprocess(pts, rho)
    assert dups == 3  # the repeated start twice, the repeated end once
    assert straight == 199
    close(kept, [[0, 0, 0], [0.02, 0, 0], [0.02, 0.03, 0]])


def test_preprocessing_keeps_corners_and_out_and_back_strokes():
    rho = 1e-3
    stroke = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.0, 1e-6, 0], [0.0, 0.01, 0]])
    kept, dups, straight = preprocess(stroke, rho)
    assert (dups, straight) == (0, 0) and len(kept) == 4
    # a short out-and-back (0.5 mm, longer than rho/10) is kept too
    short = np.array([[0.0, 0, 0], [5e-4, 0, 0], [0.0, 0, 0], [0.0, 0.01, 0]])
    assert len(preprocess(short, rho)[0]) == 4


def test_a_tiny_out_and_back_leaves_no_repeated_point():
    rho = 1e-3
    pts = np.array([[0.3, 0, 0.2], [0.30005, 0, 0.2], [0.3, 0, 0.2], [0.3, 0.01, 0.2]])
    kept, dups, straight = preprocess(pts, rho)
    assert kept.tolist() == [[0.3, 0, 0.2], [0.3, 0.01, 0.2]] and straight == 2
    assert np.all(np.linalg.norm(np.diff(kept, axis=0), axis=1) > 1e-9)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(*[st.floats(-1e-3, 1e-3, allow_nan=False)] * 3), min_size=3, max_size=40),
    st.floats(1e-4, 5e-3),
)
def test_every_dropped_point_stays_within_a_tenth_of_rho(steps, rho):
    pts = np.cumsum(np.vstack([[0.3, 0, 0.2], np.array(steps)]), axis=0)
    kept, _, _ = preprocess(pts, rho)
    # the ends are kept (an end within 1e-9 m of the point before it is merged into it)
    assert np.array_equal(kept[0], pts[0])
    assert within(np.linalg.norm(kept[-1] - pts[-1]), DUPLICATE_DISTANCE, PLAN_RTOL)
    if len(kept) >= 2:
        # every point of the file is within rho/10 of the merged polyline (plus the 1e-9 m
        # of a merged duplicate); the distance is the planner's exact one
        bound = rho / 10 + DUPLICATE_DISTANCE
        assert within(segment_distance(kept, pts).max(), bound, PLAN_RTOL)


def test_point_files(tmp_path):
    csv = tmp_path / "p.csv"
    csv.write_text("x,y,z\n0.3,0,0.2\n0.35,0.05,0.2\n")
    assert read_points(csv).tolist() == [[0.3, 0, 0.2], [0.35, 0.05, 0.2]]
    csv.write_text("0.3,0,0.2\n0.35,oops,0.2\n")
    with pytest.raises(ParameterError, match="line 2: not three numbers"):
        read_points(csv)
    npy = tmp_path / "p.npy"
    np.save(npy, np.array([[0.3, 0, 0.2], [0.4, 0, 0.2]]))
    assert read_points(npy).shape == (2, 3)
    np.save(npy, np.zeros((3, 2)))
    with pytest.raises(ParameterError, match=r"shape \(n, 3\)"):
        read_points(npy)


def test_load_a_gcode_file_without_its_rapids(tmp_path):
    nc = tmp_path / "part.nc"
    nc.write_text("G21 G90\nG0 X0 Y0 Z5\nG1 Z0\nG1 X10\nG1 X10\nG0 Z5\nG0 X20\nG1 Z0\nG1 Y10\n")
    with_rapids = load_toolpath(nc, tolerance=1e-3, scale=2.0, offset=(0.3, 0, 0.2))
    assert with_rapids.preprocessing.duplicates_merged >= 1
    close(with_rapids.points[0], [0.3, 0, 0.21])
    feed = load_toolpath(nc, tolerance=1e-3, rapids=False, preprocess_path=False)
    assert len(feed.points) < len(with_rapids.points) + with_rapids.preprocessing.duplicates_merged
    with pytest.raises(ParameterError, match="unknown toolpath format"):
        load_toolpath(tmp_path / "x.dxf", tolerance=1e-3)
    with pytest.raises(ParameterError, match="no such file"):
        load_toolpath(tmp_path / "missing.nc", tolerance=1e-3)


def test_the_path_command_describes_a_file(tmp_path, capsys):
    from mk3s_control.cli.app import main

    nc = tmp_path / "part.nc"
    nc.write_text("G21 G90\nG0 X0 Y0 Z5\nG1 Z0\nG1 X20\nG1 X20\nG2 X40 Y0 I10 J0\nG1 Y-20\n")
    assert main(["path", str(nc), "--offset", "0.3", "0", "0.15"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"{nc}: ") and "1 arcs" in out[0]
    assert "x 0.3..0.34" in out[2] and "z 0.15..0.155" in out[2]
    assert "duplicates merged" in out[3] and out[4] == (
        "reachable: yes (the default arm, away from its singularities)"
    )
    # not placed, the path runs through the base axis: said, not refused
    assert main(["path", str(nc)]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("reachable: no: ")
    assert main(["path", str(tmp_path / "missing.nc")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such file" in err
