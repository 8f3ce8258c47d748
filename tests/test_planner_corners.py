import math

import numpy as np
import pytest

from mk3s_control import ParameterError
from mk3s_control.planner.corners import (
    arc_points,
    chapter_corner,
    corner_angle,
    corner_sampling,
    tangent_corner,
)
from mk3s_control.slack import PLAN_RTOL, within

# (A, B, C, rho): the chapter's two corners, a right angle, sharp (15 deg) and shallow corners
CORNERS = [
    ((0.35, 0, 0.1), (0.41, 0.1, 0.15), (0.28, -0.1, 0.3), 1e-3),
    ((0.41, 0.1, 0.15), (0.28, -0.1, 0.3), (0.35, 0, 0.35), 1e-3),
    ((0.3, 0, 0.1), (0.4, 0, 0.1), (0.4, 0.1, 0.1), 5e-4),
    ((0.2, 0, 0.2), (0.4, 0, 0.2), (0.2, 0.2 * math.tan(math.radians(15)), 0.2), 2e-3),
    ((0.2, 0, 0.2), (0.3, 0, 0.25), (0.4, 0.01, 0.305), 1e-4),
]
IDS = ["chapter-1", "chapter-2", "right", "sharp15", "shallow"]


def line_dist(x, p, q):
    """Distance of x from the infinite line through p and q (independent helper)."""
    d = (q - p) / np.linalg.norm(q - p)
    w = np.atleast_2d(x) - p
    return np.linalg.norm(w - np.outer(w @ d, d), axis=1)


def unit(a):
    return a / np.linalg.norm(a)


@pytest.mark.parametrize("a, b, c, rho", CORNERS, ids=IDS)
def test_chapter_construction_follows_section_3_2(a, b, c, rho):
    a, b, c = map(np.array, (a, b, c))
    g = chapter_corner(a, b, c, rho)
    s = math.sin(g.beta / 2)
    tol = 1e-12  # m: rounding on coordinates of order 0.5 m
    # beta by the law of cosines of section 3.2
    ab, bc, ac = (np.linalg.norm(v) for v in (a - b, c - b, c - a))
    assert g.beta == pytest.approx(math.acos((ab**2 + bc**2 - ac**2) / (2 * ab * bc)), rel=1e-12)
    # A'B' and B'C' are the objective lines offset by rho, away from the triangle
    for p, q, other in ((g.A_prime, g.B_prime, c), (g.C_prime, g.B_prime, a)):
        lp, lq = (a, b) if other is c else (c, b)
        np.testing.assert_allclose(line_dist([p, q], lp, lq), [rho, rho], atol=tol)
        n_out = unit(np.cross(np.cross(lq - lp, other - lp), lq - lp))  # towards the triangle
        assert (p - lp) @ n_out < 0 and (q - lp) @ n_out < 0
    # eq. (8) and tangency: centre at distance r from D, E, R; D, E on the outer lines with
    # the radius perpendicular to them
    assert g.radius == pytest.approx(2 * rho / (1 - s), rel=1e-14)
    for p in (g.D, g.E, g.R):
        assert np.linalg.norm(p - g.centre) == pytest.approx(g.radius, rel=1e-12)
    np.testing.assert_allclose(line_dist(g.D, g.A_prime, g.B_prime), 0, atol=tol)
    np.testing.assert_allclose(line_dist(g.E, g.C_prime, g.B_prime), 0, atol=tol)
    assert abs(unit(g.D - g.centre) @ unit(g.B_prime - g.A_prime)) < 1e-10
    assert abs(unit(g.E - g.centre) @ unit(g.B_prime - g.C_prime)) < 1e-10
    # R: inner point at distance rho from both objective lines
    np.testing.assert_allclose(line_dist(g.R, a, b), rho, atol=tol)
    np.testing.assert_allclose(line_dist(g.R, c, b), rho, atol=tol)
    # DB' = EB' = r / tan(beta/2) = the printed {r + 2 rho / sin(beta/2)} cos(beta/2)
    printed = (g.radius + 2 * rho / s) * math.cos(g.beta / 2)
    for p in (g.D, g.E):
        assert np.linalg.norm(p - g.B_prime) == pytest.approx(printed, rel=1e-11)
    assert g.tangent_length == pytest.approx(printed, rel=1e-12)
    # F: on AC and on the bisector; the printed eps_F is F's distance from BC (not CF)
    np.testing.assert_allclose(line_dist(g.F, a, c), 0, atol=tol)
    assert corner_angle(a, b, g.F) == pytest.approx(g.beta / 2, rel=1e-10)
    c_hat = corner_angle(b, c, a)
    eps_f = bc * math.tan(c_hat) * math.tan(g.beta / 2) / (math.tan(c_hat) + math.tan(g.beta / 2))
    assert line_dist(g.F, b, c)[0] == pytest.approx(eps_f, rel=1e-10)
    # everything lies in the plane of ABC
    n = unit(np.cross(a - b, c - b))
    for p in (g.A_prime, g.B_prime, g.C_prime, g.F, g.R, g.D, g.E, g.centre):
        assert abs((p - b) @ n) < tol


@pytest.mark.parametrize("a, b, c, rho", CORNERS, ids=IDS)
def test_tangent_arc_is_tangent_to_the_objective_lines_and_inside_the_tolerance(a, b, c, rho):
    a, b, c = map(np.array, (a, b, c))
    g = tangent_corner(a, b, c, rho)
    s = math.sin(g.beta / 2)
    assert g.radius == pytest.approx(rho / (1 - s), rel=1e-14)
    np.testing.assert_array_equal(g.A_prime, a)
    # D on segment AB and E on BC, radius perpendicular to them
    for p, q in ((g.D, a), (g.E, c)):
        assert line_dist(p, b, q)[0] < 1e-12
        assert 0 < (p - b) @ (q - b) < np.linalg.norm(q - b) ** 2
    assert abs(unit(g.D - g.centre) @ unit(b - a)) < 1e-10
    assert abs(unit(g.E - g.centre) @ unit(c - b)) < 1e-10
    # the same inner point R as the chapter's arc; the arc's largest distance from the
    # objective lines is rho, at R (dense check, 2001 points)
    np.testing.assert_allclose(g.R, chapter_corner(a, b, c, rho).R, atol=1e-12)
    x, tangent, normal = arc_points(g, np.linspace(0, g.angle, 2001))
    dev = np.minimum(line_dist(x, a, b), line_dist(x, c, b))
    assert within(dev.max(), rho, PLAN_RTOL)
    assert dev.max() == pytest.approx(rho, rel=1e-6)  # 2001 points: (pi/2000)^2/8 relative
    assert g.max_deviation == pytest.approx(rho, rel=1e-12)
    # arc ends: start at D heading to B, end at E heading to C
    np.testing.assert_allclose(x[0], g.D, atol=1e-12)
    np.testing.assert_allclose(x[-1], g.E, atol=1e-12)
    np.testing.assert_allclose(tangent[0], unit(b - a), atol=1e-12)
    np.testing.assert_allclose(tangent[-1], unit(c - b), atol=1e-12)
    np.testing.assert_allclose(
        np.linalg.norm(x + normal * g.radius - g.centre, axis=1), 0, atol=1e-12
    )


@pytest.mark.parametrize("a, b, c, rho", CORNERS, ids=IDS)
def test_reduced_tangent_arc(a, b, c, rho):
    a, b, c = map(np.array, (a, b, c))
    full = tangent_corner(a, b, c, rho)
    g = tangent_corner(a, b, c, rho, max_tangent_length=0.5 * full.tangent_length)
    assert g.tangent_length == pytest.approx(0.5 * full.tangent_length, rel=1e-12)
    assert g.radius == pytest.approx(0.5 * full.radius, rel=1e-12)
    # deviation scales with r: r (1 - sin(beta/2)) = rho / 2
    assert g.max_deviation == pytest.approx(0.5 * rho, rel=1e-10)


@pytest.mark.parametrize("a, b, c, rho", CORNERS, ids=IDS)
def test_arc_points_match_the_chapters_tangent_construction(a, b, c, rho):
    # section 3.2: M' on the tangent at D with DM' = r tan(n delta'), M on GM' at distance r
    g = tangent_corner(np.array(a), np.array(b), np.array(c), rho)
    samp = corner_sampling(g.radius, g.beta, 0.02, 1e-3)
    n = np.arange(0, samp.n_half + 1)
    phi = n * samp.delta_prime
    ok = phi < math.pi / 2 - 1e-3
    m_prime = g.D + np.outer(g.radius * np.tan(phi[ok]), unit(g.B - g.D))
    m = (
        g.centre
        + g.radius * (m_prime - g.centre) / np.linalg.norm(m_prime - g.centre, axis=1)[:, None]
    )
    x, _, _ = arc_points(g, phi[ok])
    np.testing.assert_allclose(x, m, atol=1e-12)
    # N samples reach the midpoint R (half the arc, docs/chapter.md#reading)
    np.testing.assert_allclose(
        arc_points(g, [samp.n_half * samp.delta_prime])[0][0], g.R, atol=1e-12
    )


@pytest.mark.parametrize(
    "radius, beta, speed, ts",
    [
        (1.87e-3, 0.96, 0.02, 1e-3),
        (0.01, 2.5, 0.05, 5e-4),
        (1e-3, 0.2, 0.02, 2e-3),
        (0.05, 1.0, 1.0, 1e-3),
    ],
)
def test_corner_sampling_eq9(radius, beta, speed, ts):
    s = corner_sampling(radius, beta, speed, ts)
    half = (math.pi - beta) / 2
    assert s.delta == pytest.approx(speed * ts / radius, rel=1e-15)
    assert isinstance(s.n_half, int) and s.n_half >= 1
    # N = ceil(half / delta): the smallest integer with N delta >= half
    assert s.n_half * s.delta >= half * (1 - 1e-15)
    assert s.n_half == 1 or (s.n_half - 1) * s.delta < half
    assert s.delta_prime == pytest.approx(half / s.n_half, rel=1e-15)
    assert within(s.delta_prime, s.delta, PLAN_RTOL)
    assert within(s.speed, speed, PLAN_RTOL)
    assert s.duration == pytest.approx(2 * s.n_half * ts, rel=1e-15)


@pytest.mark.parametrize(
    "args, match",
    [
        (((0, 0, 0), (1, 0, 0), (2, 0, 0), 1e-3), "beta"),
        (((0, 0, 0), (1, 0, 0), (0, 0, 0), 1e-3), "beta"),
        (((0, 0, 0), (1, 0, 0), (1, 1, 0), 0.0), "rho"),
        (((0, 0, 0), (0, 0, 0), (1, 1, 0), 1e-3), "must differ"),
        (((0, 0), (1, 0, 0), (1, 1, 0), 1e-3), "A"),
    ],
)
def test_invalid_corners(args, match):
    with pytest.raises(ParameterError, match=match):
        chapter_corner(*args)
    with pytest.raises(ParameterError, match=match):
        tangent_corner(*args)


def test_invalid_sampling_and_arc_arguments():
    with pytest.raises(ParameterError, match="beta"):
        corner_sampling(1e-3, math.pi, 0.02, 1e-3)
    with pytest.raises(ParameterError, match="sample_time"):
        corner_sampling(1e-3, 1.0, 0.02, 0.0)
    with pytest.raises(ParameterError, match="corner"):
        arc_points("corner", [0.0])
