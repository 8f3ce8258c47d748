"""The vectorised stages of the pipeline against the per-item computations they replaced.

Each vectorised function is held against an independent loop (the scalar
form it replaced, written out here) on random inputs: same result, or the
same error with the same message.
"""

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from mk3s_control.exceptions import ParameterError, SingularityError, UnreachableError
from mk3s_control.fileio import atomic_write_chunks, csv_text
from mk3s_control.io.toolpath import preprocess
from mk3s_control.models.kinematics import Arm
from mk3s_control.planner import ObjectivePath
from mk3s_control.planner.corners import CornerGeometry
from mk3s_control.planner.geometry import angles_at
from mk3s_control.planner.merge import CartesianPiece, JointCorrection, merge_pieces
from mk3s_control.planner.nearest import segment_distance
from mk3s_control.planner.proposed import _drop_collinear

# ----------------------------------------------------------------------- workspace check


def _reach(x, l1):
    x = np.atleast_2d(x)
    return np.hypot(np.hypot(x[:, 0], x[:, 1]) - l1, x[:, 2])


def _loop_workspace_check(points, link_lengths, elbow):
    """The per-segment check: 0.5 mm samples, bounded searches of both extremes, then IK."""
    l1, l2, l3 = link_lengths
    lo, hi = abs(l2 - l3), l2 + l3
    d = _reach(points, l1)
    for k in np.flatnonzero((d > hi) | (d < lo)).tolist():
        raise UnreachableError(
            f"points[{k}] = {points[k].tolist()} is outside the reachable workspace: "
            f"distance {d[k]:.6g} m from the shoulder, outside [{lo:.6g}, {hi:.6g}] m"
        )
    arm = Arm.of(link_lengths)
    for k in range(len(points) - 1):
        a, b = points[k], points[k + 1]
        n = max(33, int(np.ceil(np.linalg.norm(b - a) / 5e-4)) + 1)
        lam = np.linspace(0.0, 1.0, n)
        xs = a + lam[:, None] * (b - a)
        ds = _reach(xs, l1)
        worst = []
        for sign, bound_ok in ((1.0, lambda val: val <= hi), (-1.0, lambda val: val >= lo)):
            i = int(np.argmax(sign * ds))
            res = minimize_scalar(
                lambda t, sg=sign, a=a, b=b: -sg * _reach(a + t * (b - a), l1)[0],
                bounds=(lam[max(i - 1, 0)], lam[min(i + 1, n - 1)]),
                method="bounded",
                options={"xatol": 1e-12},
            )
            for t_ext in (res.x, lam[i]):
                val = _reach(a + t_ext * (b - a), l1)[0]
                if not bound_ok(val):
                    worst.append((t_ext, val))
        if worst:
            t_ext, val = worst[0]
            raise UnreachableError(
                f"segment {k} (points[{k}] -> points[{k + 1}]) leaves the reachable "
                f"workspace at {(a + t_ext * (b - a)).tolist()}: distance {val:.6g} m from "
                f"the shoulder, outside [{lo:.6g}, {hi:.6g}] m"
            )
        meas = arm.singularity_measure(arm.inverse(xs, elbow))
        near = np.flatnonzero((meas < 1e-3) | (np.hypot(xs[:, 0], xs[:, 1]) < 1e-9))
        if near.size:
            i = int(near[0])
            raise SingularityError(
                f"segment {k} (points[{k}] -> points[{k + 1}]) passes near a singularity at "
                f"{xs[i].tolist()}: normalised |det J| = {meas[i]:.3g} < 0.001"
            )


def _outcome(fn):
    try:
        fn()
    except (UnreachableError, SingularityError) as exc:
        return type(exc).__name__, str(exc)
    return None


#: Link lengths per kind of random path: unequal L2, L3 give an inner reach bound.
LINKS = {"edge": (0.1, 0.25, 0.25), "inner": (0.1, 0.3, 0.2), "axis": (0.1, 0.25, 0.25)}


def _random_workspace_path(rng, kind):
    """A short random path near the workspace's edges (where the check has work to do)."""
    m = int(rng.integers(2, 7))
    if kind == "edge":  # close to the outer reach 0.5 m: the elbow straightens, or out
        d = rng.uniform(0.4999995, 0.5000001, m)
    elif kind == "inner":  # close to the inner reach 0.1 m of LINKS["inner"]: segments dip in
        d = rng.uniform(0.1, 0.13, m)
    else:  # anywhere, with long segments
        d = rng.uniform(0.05, 0.5, m)
    phi = rng.uniform(-0.6, 0.6, m)  # direction in the arm's vertical plane
    th1 = rng.uniform(-0.8, 0.8, m) if kind != "axis" else rng.uniform(-3.0, 3.0, m)
    rad = 0.1 + d * np.sin(phi + 0.9)
    if kind == "dimple":  # across the outer reach's dimple above the shoulder: a chord leaves
        rad = rng.uniform(0.005, 0.08, m) * np.where(np.arange(m) % 2, 1.0, -1.0)
        z = np.sqrt(0.25 - (np.abs(rad) - 0.1) ** 2) - rng.uniform(0.0, 2e-3, m)
        return np.column_stack([rad, rng.uniform(-0.01, 0.01, m), z])
    if kind == "axis":  # near joint 1's axis
        rad = rng.uniform(-0.02, 0.02, m) + 0.0
        pts = np.column_stack([rad * np.cos(th1), rad * np.sin(th1), rng.uniform(0.25, 0.4, m)])
        return pts
    return np.column_stack([rad * np.cos(th1), rad * np.sin(th1), d * np.cos(phi + 0.9)])


KINDS = ["edge", "inner", "dimple", "axis", "any"]
#: The outcomes each kind of random path reaches (None: the path is accepted).
EXPECTED = {
    "edge": {None, "UnreachableError", "SingularityError"},
    "inner": {None, "UnreachableError"},
    "dimple": {None, "UnreachableError"},
    "axis": {None, "SingularityError"},
    "any": {None},
}


@pytest.mark.parametrize("kind", KINDS)
def test_workspace_check_raises_what_the_per_segment_check_raises(kind):
    rng = np.random.default_rng(KINDS.index(kind))
    outcomes = set()
    for _ in range(60):
        pts = _random_workspace_path(rng, kind)
        if np.any(np.linalg.norm(np.diff(pts, axis=0), axis=1) <= 1e-9):
            continue
        links = LINKS.get(kind, (0.1, 0.25, 0.25))
        want = _outcome(lambda pts=pts, links=links: _loop_workspace_check(pts, links, "up"))
        got = _outcome(lambda pts=pts, links=links: ObjectivePath(pts, links))
        assert got == want
        outcomes.add(None if want is None else want[0])
    # the paths reach what the check distinguishes (else this test could not fail)
    assert outcomes == EXPECTED[kind]


def test_workspace_check_of_a_long_dense_path_passes_like_the_loop():
    rng = np.random.default_rng(7)
    steps = rng.normal(size=(400, 3)) * 2e-3
    pts = np.array([0.35, 0.0, 0.2]) + np.cumsum(steps, axis=0)
    assert _outcome(lambda: _loop_workspace_check(pts, (0.1, 0.25, 0.25), "down")) is None
    assert ObjectivePath(pts, elbow="down").n_points == 400


# ----------------------------------------------------------------------- corners


def _loop_angle(a, b, c):
    """``beta`` at ``B`` of one triangle: atan2(|u1 x u2|, u1 . u2) of the unit vectors."""
    u, w = (a - b) / np.linalg.norm(a - b), (c - b) / np.linalg.norm(c - b)
    return math.atan2(float(np.linalg.norm(np.cross(u, w))), float(u @ w))


def _loop_drop_collinear(points, rho):
    """The point-by-point rule: drop a point within 1e-3 rho of the chord from the last kept."""
    kept = [points[0]]
    for k in range(1, len(points) - 1):
        a, b, c = kept[-1], points[k], points[k + 1]
        ac = c - a
        if ac @ ac == 0.0:
            kept.append(b)
            continue
        lam = np.clip((b - a) @ ac / (ac @ ac), 0.0, 1.0)
        if np.linalg.norm(b - a - lam * ac) > 1e-3 * rho:
            kept.append(b)
    kept.append(points[-1])
    return np.array(kept)


def _loop_tangent(a, b, c, rho, max_tl):
    """One tangent corner, scalar: ``(beta, F, R, D, E, centre, r)``."""
    beta = _loop_angle(a, b, c)
    u1, u2 = (a - b) / np.linalg.norm(a - b), (c - b) / np.linalg.norm(c - b)
    bis = (u1 + u2) / np.linalg.norm(u1 + u2)
    c_hat = _loop_angle(b, c, a)
    cf = np.linalg.norm(c - b) * math.sin(beta / 2) / math.sin(c_hat + beta / 2)
    f = c + (a - c) / np.linalg.norm(a - c) * cf
    s, t = math.sin(beta / 2), math.tan(beta / 2)
    r = min(rho / (1.0 - s), max_tl * t)
    centre = b + bis * (r / s)
    return beta, f, centre - bis * r, b + u1 * (r / t), b + u2 * (r / t), centre, r


def _dense_random_path(rng, n):
    """A walk of 0.1-2 mm steps turning 0-90 degrees, with collinear runs and reversals."""
    turn = np.deg2rad(rng.choice([0.0, 0.0, 1.0, 5.0, 30.0, 90.0, 180.0], n)) * rng.uniform(
        0.5, 1.0, n
    )
    turn[rng.random(n) < 0.3] = 0.0  # collinear runs (a laser's straight lines)
    heading = np.cumsum(turn * rng.choice([-1.0, 1.0], n))
    step = rng.uniform(1e-4, 2e-3, n)[:, None]
    xy = np.cumsum(step * np.column_stack([np.cos(heading), np.sin(heading)]), axis=0)
    pts = np.column_stack([0.35 + xy[:, 0], xy[:, 1], 0.2 + 1e-7 * rng.normal(size=n)])
    return pts[np.concatenate(([True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9))]


#: ULPs the vectorised sin, tan and atan2 may differ from the scalar libm ones by (numpy's
#: SIMD loops on AVX-512; on this machine's AVX2 the results are bit-identical)
MAXULP = 8


@pytest.mark.parametrize("seed", range(3))
def test_angles_collinear_points_and_tangent_corners_match_the_loops(seed):
    rng = np.random.default_rng(100 + seed)
    pts = _dense_random_path(rng, 1500)
    rho = 1e-3
    kept = _drop_collinear(pts, rho)
    np.testing.assert_array_equal(kept, _loop_drop_collinear(pts, rho))  # exact: no libm
    assert 50 < len(kept) < len(pts)  # the rule dropped points and kept points
    a, b, c = kept[:-2], kept[1:-1], kept[2:]
    beta = angles_at(a, b, c)
    want = np.array([_loop_angle(*abc) for abc in zip(a, b, c, strict=True)])
    np.testing.assert_array_max_ulp(beta, want, MAXULP)
    arc = np.flatnonzero((beta > 1e-3) & (beta < math.pi - np.deg2rad(0.25)))
    max_tl = rng.uniform(1e-4, 1e-3, arc.size)
    max_tl[::7] = math.inf
    made = CornerGeometry.tangents(a[arc], b[arc], c[arc], np.full(arc.size, rho), max_tl)
    for j, (k, corner) in enumerate(zip(arc.tolist(), made, strict=True)):
        want = _loop_tangent(a[k], b[k], c[k], rho, max_tl[j])
        got = [corner.beta, corner.F, corner.R, corner.D, corner.E, corner.centre, corner.radius]
        for g, w in zip(got, want, strict=True):
            # r = rho / (1 - sin(beta/2)) magnifies an ulp of sin by up to 1 / (1 - s), 4e5
            # at the smallest turns here (0.25 deg): 8 ulp become ~1e-9 relative (bit-identical
            # on this machine, where numpy's sin and tan are libm's)
            np.testing.assert_allclose(g, w, rtol=1e-8, atol=1e-15)
        assert corner.variant == "tangent"


def test_tangent_corners_refuse_the_first_bad_corner_as_one_corner_would():
    a = np.array([[0.3, 0.0, 0.2], [0.3, 0.0, 0.2], [0.3, 0.0, 0.2]])
    b = np.array([[0.31, 0.0, 0.2], [0.31, 0.0, 0.2], [0.31, 0.0, 0.2]])
    c = np.array([[0.31, 0.01, 0.2], [0.32, 0.0, 0.2], [0.3, 0.0, 0.2]])  # fine, pi, reversal
    with pytest.raises(ParameterError) as one:
        CornerGeometry.tangent(a[1], b[1], c[1], 1e-3)
    with pytest.raises(ParameterError) as many:
        CornerGeometry.tangents(a, b, c, np.full(3, 1e-3), np.full(3, math.inf))
    assert str(many.value) == str(one.value)
    assert "beta = 3.141592653589793 rad" in str(one.value)


# ----------------------------------------------------------------------- toolpath preprocessing


def _loop_preprocess(pts, tolerance):
    """Merging point by point, every run's points measured at every step."""

    def within(run, eps):
        a, d = run[0], run[-1] - run[0]
        dd = float(d @ d)
        if dd == 0.0:
            return bool(np.all(np.linalg.norm(run - a, axis=1) <= eps))
        lam = np.clip((run - a) @ d / dd, 0.0, 1.0)
        return bool(np.all(np.linalg.norm(run - a - lam[:, None] * d, axis=1) <= eps))

    keep = [0]
    for k in range(1, len(pts)):
        if np.linalg.norm(pts[k] - pts[keep[-1]]) > 1e-9:
            keep.append(k)
    duplicates = len(pts) - len(keep)
    pts = pts[keep]
    out, start, collinear, k = [pts[0]], 0, 0, 1
    while k < len(pts):
        j = k
        while (
            j + 1 < len(pts)
            and np.linalg.norm(pts[j] - pts[j - 1]) < tolerance
            and np.linalg.norm(pts[j + 1] - pts[j]) < tolerance
            and within(pts[start : j + 2], tolerance / 10.0)
        ):
            j += 1
        collinear += j - k
        if np.linalg.norm(pts[j] - out[-1]) > 1e-9:
            out.append(pts[j])
        else:
            collinear += 1
        start, k = j, j + 1
    return np.array(out), duplicates, collinear


def _toolpath_points(rng, n, noise):
    """Short steps along lines and gentle curves, with duplicates, spikes and out-and-backs."""
    heading = np.cumsum(rng.choice([0.0, 0.0, 0.0, 0.01, 0.2, 1.5, math.pi], n))
    step = rng.choice([1e-5, 5e-5, 2e-4, 9e-4, 1.2e-3, 0.0], n, p=[0.2, 0.3, 0.2, 0.1, 0.1, 0.1])
    xy = np.cumsum(step[:, None] * np.column_stack([np.cos(heading), np.sin(heading)]), axis=0)
    pts = np.column_stack([xy, np.zeros(n)]) + [0.35, 0.0, 0.2]
    pts[:, :2] += noise * rng.uniform(-1.0, 1.0, (n, 2))  # near the tube's tenth of rho
    dup = rng.random(n) < 0.05
    pts[1:][dup[1:]] = pts[:-1][dup[1:]] + 1e-10  # within 1e-9 m: duplicates
    return pts


@pytest.mark.parametrize("noise", [0.0, 2e-5, 4.9e-5, 1.2e-4])
def test_preprocessing_merges_exactly_as_the_point_by_point_loop(noise):
    rng = np.random.default_rng(int(noise * 1e7))
    for _ in range(6):
        pts = _toolpath_points(rng, 800, noise)
        got, dups, lines = preprocess(pts, 1e-3)
        want, w_dups, w_lines = _loop_preprocess(pts, 1e-3)
        np.testing.assert_array_equal(got, want)
        assert (dups, lines) == (w_dups, w_lines)
        assert dups > 0 and lines > 0


def test_a_long_straight_run_merges_to_its_ends():
    pts = np.linspace([0.33, 0.0, 0.2], [0.38, 0.02, 0.2], 2000)  # 27 um steps
    got, dups, lines = preprocess(pts, 1e-3)
    want = _loop_preprocess(pts, 1e-3)
    np.testing.assert_array_equal(got, want[0])
    assert (dups, lines) == want[1:] == (0, 1998)


# ----------------------------------------------------------------------- merge


def _line_piece(label, a, b, v0, v1, arm, elbow="up", corrections=()):
    """A Cartesian line from a to b, its speed going from v0 to v1 at constant acceleration."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    length = float(np.linalg.norm(b - a))
    u, acc = (b - a) / length, (v1 * v1 - v0 * v0) / (2 * length)

    def motion(t):
        s, sd = v0 * t + 0.5 * acc * t * t, v0 + acc * t
        return a + s[:, None] * u, sd[:, None] * u, np.broadcast_to(acc * u, (t.size, 3)).copy()

    dur = 2 * length / (v0 + v1)
    return CartesianPiece(label, dur, motion, arm, elbow, 0.0, corrections)


def _loop_merge(pieces, ts):
    """Every sample evaluated by its own piece, one sample at a time."""
    starts = np.concatenate(([0.0], np.cumsum([p.duration for p in pieces])))
    t = np.arange(max(1, math.ceil(starts[-1] / ts - 1e-9)) + 1) * ts
    rows = []
    for tk in t:
        i = min(int(np.searchsorted(starts, tk, side="right")) - 1, len(pieces) - 1)
        p = pieces[i]
        if tk > starts[-1]:
            rows.append((p.end()[0], np.zeros(3), np.zeros(3)))
            continue
        q, qd, qdd = p.evaluate(np.array([min(max(tk - starts[i], 0.0), p.duration)]))
        rows.append((q[0], qd[0], qdd[0]))
    return t, *(np.array([r[j] for r in rows]) for j in range(3))


def _random_pieces():
    """Lines of a random walk at random speeds, some blended, a branch change, a slow piece."""
    rng = np.random.default_rng(3)
    arm = Arm()
    pts = np.array([0.35, -0.05, 0.2]) + np.cumsum(rng.uniform(-0.004, 0.004, (60, 3)), axis=0)
    speeds = np.concatenate(([0.0], rng.uniform(0.01, 0.2, 58), [0.0]))
    pieces = []
    for k in range(59):
        corr = ()
        if k % 5 == 0:  # a joint-space blend on some pieces
            corr = (JointCorrection(rng.normal(size=3) * 1e-2, 0.004, at_end=bool(k % 2)),)
        elbow = "down" if 20 <= k < 24 else "up"  # a change of branch flushes the batch
        piece = _line_piece(
            f"p{k}", pts[k], pts[k + 1], speeds[k], speeds[k + 1], arm, elbow, corr
        )
        pieces.append(piece)
    # a slow piece of more than 256 samples (its 3x3 systems solved by the adjugate)
    pieces.append(_line_piece("slow", pts[-1], pts[-1] + [0.003, 0.0, 0.0], 0.0, 0.01, arm))
    pieces.append(
        _line_piece("stop", pts[-1] + [0.003, 0.0, 0.0], pts[-1] + [0.004, 0, 0], 0.01, 0.0, arm)
    )
    assert pieces[-2].duration > 0.256
    return pieces


def test_merging_many_pieces_at_once_matches_each_piece_evaluated_alone():
    pieces = _random_pieces()
    traj = merge_pieces(pieces, 1e-3, pieces[0].arm)
    t, q, qd, qdd = _loop_merge(pieces, 1e-3)
    np.testing.assert_array_equal(traj.t, t)
    # one sample alone is solved by LAPACK, a long piece's by the adjugate: ~1e-15 apart
    np.testing.assert_allclose(traj.q, q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.qd, qd, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(traj.qdd, qdd, rtol=1e-9, atol=1e-9)


@pytest.mark.bitwise  # the merge against each piece's own evaluate, bit for bit (see .ci/run)
def test_merged_samples_are_bit_for_bit_each_pieces_own():
    pieces = _random_pieces()
    traj = merge_pieces(pieces, 1e-3, pieces[0].arm)
    starts = np.concatenate(([0.0], np.cumsum([p.duration for p in pieces])))
    for i, p in enumerate(pieces):
        sel = (traj.t >= starts[i]) & (traj.t < starts[i + 1])
        if sel.any():
            for got, want in zip(
                (traj.q, traj.qd, traj.qdd), p.evaluate(traj.t[sel] - starts[i]), strict=True
            ):
                np.testing.assert_array_equal(got[sel], want)


@pytest.mark.bitwise  # the runs at once against each run alone, bit for bit (see .ci/run)
def test_joint_motions_of_runs_are_each_runs_joint_motion():
    rng = np.random.default_rng(4)
    arm = Arm((0.1, 0.3, 0.2))
    lengths = np.array([1, 3, 255, 256, 2, 300, 7])
    x = np.array([0.35, 0.0, 0.2]) + rng.uniform(-0.05, 0.05, (lengths.sum(), 3))
    xd, xdd = rng.normal(size=x.shape), rng.normal(size=x.shape)
    refs = rng.uniform(-7.0, 7.0, lengths.size)
    got = arm.joint_motions(x, xd, xdd, "down", refs, lengths)
    at = np.concatenate(([0], np.cumsum(lengths)))
    for k in range(lengths.size):
        run = slice(at[k], at[k + 1])
        want = arm.joint_motion(x[run], xd[run], xdd[run], "down", refs[k])
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g[run], w)
    assert np.all(np.abs(got[0][:, 0] - np.repeat(refs, lengths)) <= np.pi)


def test_an_unreachable_piece_is_named_as_its_own_evaluate_names_it():
    arm = Arm()
    pieces = [
        _line_piece("a", [0.35, 0, 0.2], [0.36, 0, 0.2], 0.0, 0.1, arm),
        _line_piece("b", [0.36, 0, 0.2], [0.9, 0, 0.2], 0.1, 0.01, arm),  # leaves the workspace
        _line_piece("c", [0.9, 0, 0.2], [0.95, 0, 0.2], 0.01, 0.0, arm),
    ]
    # the pieces' samples, each piece evaluated at its own (as the merge did piece by piece)
    starts = np.concatenate(([0.0], np.cumsum([p.duration for p in pieces])))
    t = np.arange(math.ceil(starts[-1] / 1e-3 - 1e-9) + 1) * 1e-3
    with pytest.raises(UnreachableError) as alone:
        for i, p in enumerate(pieces):
            sel = (t >= starts[i]) & (t < starts[i + 1])
            p.evaluate(t[sel] - starts[i])
    with pytest.raises(UnreachableError) as merged:
        merge_pieces(pieces, 1e-3, arm)
    assert str(merged.value) == str(alone.value)
    assert "unreachable points in all" in str(alone.value)


# ----------------------------------------------------------------------- CSV text


def _loop_csv_text(header, columns, text_columns=()):
    """Cell by cell: 17 significant digits, text as str."""
    rows = [",".join(header)]
    n = len(columns[0]) if columns else len(text_columns[0])
    for i in range(n):
        cells = [f"{float(c[i]):.17g}" for c in columns] + [str(c[i]) for c in text_columns]
        rows.append(",".join(cells))
    return "\n".join(rows) + "\n"


def test_csv_text_is_the_cell_by_cell_text():
    rng = np.random.default_rng(5)
    n = 70_000  # more than one block of rows
    wide = rng.normal(size=n) * 10.0 ** rng.integers(-300, 300, n)
    wide[:8] = [0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, 1.7976931348623157e308, 0.1]
    columns = [
        wide,
        rng.random(n) < 0.5,  # saturation flags
        rng.integers(-(2**60), 2**60, n),
        list(rng.uniform(-1, 1, n)),  # a list of Python floats
        rng.normal(size=n).astype(np.float32),
    ]
    labels = np.array([f"line{k}/forward" for k in rng.integers(0, 9999, n)])
    text = [labels, list(rng.normal(size=n).astype(np.float32))]  # numpy scalars as text
    header = ["a", "b", "c", "d", "e", "labels", "f"]
    assert csv_text(header, columns, text_columns=text) == _loop_csv_text(header, columns, text)
    assert csv_text(["t"], [np.zeros(0)]) == _loop_csv_text(["t"], [np.zeros(0)]) == "t\n"


# ----------------------------------------------------------------------- contour error


def test_distance_from_a_dense_pocket_path_is_the_brute_force_minimum(monkeypatch):
    from mk3s_control.planner import nearest

    # a spiral of 0.5 mm pitch (a pocket's step-over), points up to 1.5 mm off it: the first
    # eight pieces rarely prove the nearest, the ball search does
    rng = np.random.default_rng(6)
    phi = np.sqrt(np.linspace(4.0, 3000.0, 3000))
    r = 5e-4 * phi / (2 * np.pi)
    pts = np.column_stack([0.35 + r * np.cos(phi), r * np.sin(phi), np.full(phi.size, 0.2)])
    x = pts[rng.integers(0, len(pts), 4000)] + rng.uniform(-1.5e-3, 1.5e-3, (4000, 3))
    balls = []

    def counted(tree, parent, a, d, dd, xq, radius):
        balls.append(len(xq))
        return in_balls(tree, parent, a, d, dd, xq, radius)

    in_balls = nearest._in_balls
    monkeypatch.setattr(nearest, "_in_balls", counted)
    fast = segment_distance(pts, x, method="indexed")
    brute = segment_distance(pts, x, method="brute")
    np.testing.assert_allclose(fast**2, brute**2, rtol=0, atol=64 * np.finfo(float).eps * 0.5**2)
    assert sum(balls) > len(x) // 4  # the ball search ran for many points


def test_a_trajectory_written_in_blocks_is_the_csv_text(tmp_path):
    from mk3s_control.fileio import csv_blocks

    rng = np.random.default_rng(8)
    n = 40_000
    cols = [rng.normal(size=n) for _ in range(4)]
    labels = np.array(["line1/forward"] * n)
    blocks = list(csv_blocks(["a", "b", "c", "d", "labels"], cols, text_columns=[labels]))
    assert len(blocks) == 3  # the header, then two blocks of rows
    text = _loop_csv_text(["a", "b", "c", "d", "labels"], cols, [labels])
    assert "".join(blocks) == text
    atomic_write_chunks(tmp_path / "t.csv", iter(blocks))
    assert (tmp_path / "t.csv").read_text(encoding="utf-8") == text
