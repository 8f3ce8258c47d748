import numpy as np
import pytest

from mk3s_control import ParameterError, SingularityError, UnreachableError
from mk3s_control.planner import ObjectivePath

CHAPTER = [(0.35, 0, 0.1), (0.41, 0.1, 0.15), (0.28, -0.1, 0.3), (0.35, 0, 0.35)]


def test_chapter_path_geometry():
    p = ObjectivePath(CHAPTER)
    pts = np.array(CHAPTER)
    np.testing.assert_allclose(p.segment_lengths, np.linalg.norm(np.diff(pts, axis=0), axis=1))
    assert p.length == pytest.approx(p.segment_lengths.sum(), rel=1e-15)
    # beta by the law of cosines of section 3.2, against the atan2 form used
    for k, beta in enumerate(p.corner_angles):
        a, b, c = pts[k], pts[k + 1], pts[k + 2]
        ab, bc, ac = (np.linalg.norm(u) for u in (a - b, c - b, c - a))
        assert beta == pytest.approx(np.arccos((ab**2 + bc**2 - ac**2) / (2 * ab * bc)), rel=1e-12)
    assert not p.points.flags.writeable


def test_point_at_and_distance():
    p = ObjectivePath(CHAPTER)
    x, seg = p.point_at([0.0, p.segment_lengths[0], p.length, 2 * p.length])
    np.testing.assert_allclose(x, np.array(CHAPTER)[[0, 1, 3, 3]], atol=1e-15)
    assert seg.tolist() == [0, 1, 2, 2]  # a point at a corner belongs to the outgoing segment
    # points on the path are at distance 0; an offset perpendicular to a segment at its middle
    # (far from other segments) is at the offset distance
    d = p.directions[1]
    n = np.cross(d, [0, 0, 1.0])
    n /= np.linalg.norm(n)
    mid = 0.5 * (p.points[1] + p.points[2])
    np.testing.assert_allclose(p.distance([mid, mid + 1e-3 * n]), [0.0, 1e-3], atol=1e-15)


def test_collinear_interior_point_is_accepted():
    p = ObjectivePath([(0.3, 0, 0.1), (0.35, 0, 0.15), (0.4, 0, 0.2)])
    assert p.corner_angles[0] == pytest.approx(np.pi, abs=1e-12)


@pytest.mark.parametrize(
    "points, exc, match",
    [
        ([(0.35, 0, 0.1)], ParameterError, "m >= 2"),
        ([(0.35, 0, 0.1, 0)] * 2, ParameterError, "shape"),
        ([(0.35, 0, 0.1), (np.nan, 0, 0.1)], ParameterError, "finite"),
        ([(0.35, 0, 0.1), (0.35, 0, 0.1), (0.4, 0, 0.1)], ParameterError, "duplicates"),
        ([(0.35, 0, 0.1), (0.9, 0, 0.1)], UnreachableError, r"points\[1\]"),
        # both ends reachable (d = 0.496 m), the middle passes inside the shoulder circle,
        # where d = hypot(0.1 - 0.02, 0.495) = 0.501 m > L2 + L3
        ([(0.02, 0.13, 0.495), (0.02, -0.13, 0.495)], UnreachableError, "segment 0"),
        # the wrist passes over joint 1's axis
        ([(0.1, 0.05, 0.3), (-0.1, -0.05, 0.3)], SingularityError, "segment 0"),
    ],
)
def test_invalid_paths_are_rejected_naming_the_point(points, exc, match):
    with pytest.raises(exc, match=match):
        ObjectivePath(points)


def test_invalid_options():
    with pytest.raises(ParameterError, match="elbow"):
        ObjectivePath(CHAPTER, elbow="left")
    with pytest.raises(ParameterError, match="link_lengths"):
        ObjectivePath(CHAPTER, link_lengths=(0.1, -0.25, 0.25))
