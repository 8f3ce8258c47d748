"""The exact indexed distance from a polyline against the brute force (constraint 7's error).

Both methods evaluate the same projection formula for a segment; the index
only chooses which segments are evaluated.  So they agree up to the rounding
of the squared distance: a few ulps of ``|x - a|^2``, bounded here by
``64 eps s^2`` with ``s`` the coordinates' scale.  A segment wrongly skipped
would show as a difference of the size of the sample spread (mm to m).
"""

import numpy as np
import pytest

from mk3s_control.exceptions import ParameterError
from mk3s_control.planner.nearest import segment_distance
from mk3s_control.planner.path import ObjectivePath


def _paths(rng):
    yield "random", rng.uniform(-1, 1, (200, 3))
    steps = rng.normal(size=(300, 3)) * rng.uniform(1e-3, 1, (300, 1))
    yield "walk (mixed lengths)", np.cumsum(steps, axis=0)
    base = rng.uniform(-1, 1, (5, 3))
    idx = rng.integers(0, 5, 400)
    idx = idx[np.r_[True, np.diff(idx) != 0]]
    yield "revisiting (5 points, 400 visits)", base[idx]
    t = np.arange(120)
    yield "self-crossing zigzag", np.c_[t % 2 * 0.1, 0.01 * (t % 7) - 0.03, 0.0 * t]
    ang = np.linspace(0, 12 * np.pi, 500)
    yield "spiral, crossed twice", np.c_[np.cos(ang) * (1 + 0.01 * ang), np.sin(ang), 0 * ang]


@pytest.mark.parametrize("seed", [0, 1])
def test_indexed_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    for name, pts in _paths(rng):
        lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
        near = pts[rng.integers(0, len(pts), 2000)] + rng.normal(size=(2000, 3)) * 1e-3
        on = pts[:-1] + rng.uniform(0, 1, (len(pts) - 1, 1)) * np.diff(pts, axis=0)
        x = np.concatenate([rng.uniform(lo, hi, (2000, 3)), near, on, pts])
        brute = segment_distance(pts, x, method="brute")
        fast = segment_distance(pts, x, method="indexed")
        scale = float(np.abs(np.concatenate([pts, x])).max())
        tol = 64 * np.finfo(float).eps * scale**2
        assert np.max(np.abs(brute**2 - fast**2)) <= tol, name


def test_far_points_fall_back_to_every_segment():
    # points far from a dense path fail the first guard; the widened search is still exact
    rng = np.random.default_rng(3)
    pts = np.cumsum(rng.normal(size=(500, 3)) * 0.01, axis=0)
    x = rng.normal(size=(300, 3)) * 50.0
    brute = segment_distance(pts, x, method="brute")
    fast = segment_distance(pts, x, method="indexed")
    assert np.max(np.abs(brute**2 - fast**2)) <= 64 * np.finfo(float).eps * 300.0**2


def test_objective_path_distance_is_exact_on_a_long_path():
    t = np.arange(400)
    pts = np.c_[0.30 + 0.04 * (t % 2), 0.0002 * t - 0.04, 0.2 + 0.0 * t]
    path = ObjectivePath(pts)
    rng = np.random.default_rng(4)
    x = pts[rng.integers(0, 400, 5000)] + rng.normal(size=(5000, 3)) * 2e-3
    brute = segment_distance(pts, x, method="brute")
    assert np.max(np.abs(path.distance(x) ** 2 - brute**2)) <= 64 * np.finfo(float).eps


@pytest.mark.parametrize(
    "points, x, method, name",
    [
        ([[0, 0, 0]], [0, 0, 0], "auto", "points"),
        ([[0, 0, 0], [0, 0, 0]], [0, 0, 0], "auto", "points"),
        ([[0, 0, 0], [1, 0, 0]], [0, 0], "auto", "x"),
        ([[0, 0, 0], [1, 0, 0]], [0, np.nan, 0], "auto", "x"),
        ([[0, 0, 0], [1, 0, 0]], [0, 0, 0], "grid", "method"),
    ],
)
def test_bad_inputs_name_the_parameter(points, x, method, name):
    with pytest.raises(ParameterError, match=name):
        segment_distance(points, x, method=method)
