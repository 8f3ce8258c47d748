"""The vectorised stages of the pipeline against the per-item computations they replaced.

Each vectorised function is held against an independent loop (the scalar
form it replaced, written out here) on random inputs: same result, or the
same error with the same message.
"""

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from mk3s_control.exceptions import SingularityError, UnreachableError
from mk3s_control.models.kinematics import Arm
from mk3s_control.planner import ObjectivePath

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
