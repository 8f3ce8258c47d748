"""Large paths (issue 20, items 4-6): the planning progress hook, its bar, npz outputs.

The paths are generated here (a densely sampled circle arc, the chapter's
path), never the benchmark's files under ``tests/data/toolpaths``.
"""

import io

import numpy as np
import pytest

from mk3s_control.cli.app import main
from mk3s_control.cli.console import ProgressBar, progress_bar
from mk3s_control.closedloop.limits import DEFAULT_MAX_PATH_POINTS
from mk3s_control.exceptions import ParameterError
from mk3s_control.planner import ObjectivePath, PlannerParams, build_proposed_plan
from mk3s_control.planner.geometry import angle_at

CHAPTER = [(0.35, 0, 0.1), (0.41, 0.1, 0.15), (0.28, -0.1, 0.3), (0.35, 0, 0.35)]


def dense_arc(n: int, radius: float = 0.05, sweep_deg: float = 120.0) -> np.ndarray:
    """``n`` points of a circle arc in the plane z = 0.2 m around (0.35, 0): a sampled curve."""
    phi = np.deg2rad(np.linspace(0.0, sweep_deg, n))
    return np.c_[0.35 + radius * np.cos(phi), radius * np.sin(phi), np.full(n, 0.2)]


def test_dense_arc_has_small_corners():
    # the generator's own property: every corner of a 16-point 120 degree arc turns by
    # 120 / 15 degrees (beta = pi - turn)
    pts = dense_arc(16)
    turns = [np.pi - angle_at(*pts[i - 1 : i + 2]) for i in range(1, 15)]
    np.testing.assert_allclose(np.rad2deg(turns), 120 / 15, rtol=1e-9)


def test_progress_hook_counts_every_line_and_does_not_change_the_plan():
    path = ObjectivePath(dense_arc(16))
    calls = []
    plain = build_proposed_plan(path)
    hooked = build_proposed_plan(path, progress=lambda done, total: calls.append((done, total)))
    n_lines = len(hooked.lines)
    assert {total for _, total in calls} == {n_lines}
    # the last pass joins every line once, in order, and ends at the total
    assert calls[-1] == (n_lines, n_lines)
    tail = [done for done, _ in calls[-n_lines:]]
    assert tail == list(range(1, n_lines + 1))
    # a slowdown re-joins from the line before it: done never jumps forward by more than 1
    assert all(b - a <= 1 for (a, _), (b, _) in zip(calls, calls[1:], strict=False))
    assert len(plain.pieces) == len(hooked.pieces)
    for a, b in zip(plain.pieces, hooked.pieces, strict=True):
        assert a.label == b.label and a.duration == b.duration


def test_progress_must_be_callable():
    with pytest.raises(ParameterError, match="progress must be callable"):
        build_proposed_plan(ObjectivePath(CHAPTER), progress=3)


def test_progress_bar_draws_eta_and_passes_and_erases_itself():
    out = io.StringIO()
    bar = ProgressBar("planning proposed", out)
    for done in (1, 2, 3, 4):
        bar(done, 4)
    bar(1, 4)  # a re-plan starts a new pass
    bar(4, 4)
    text = out.getvalue()
    assert "pass 1" in text and "pass 2" in text
    assert "4/4 lines" in text and "ETA" in text
    bar.close()
    assert out.getvalue().endswith("\r")
    assert "\n" not in out.getvalue()  # one line, redrawn in place


def test_no_bar_when_quiet_or_not_a_terminal(monkeypatch):
    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr("sys.stderr", io.StringIO())
    assert progress_bar("x") is None
    monkeypatch.setattr("sys.stderr", Tty())
    assert progress_bar("x", quiet=True) is None
    assert isinstance(progress_bar("x"), ProgressBar)


def test_simulate_npz_holds_the_csv_columns_exactly(tmp_path, capsys):
    a, b = tmp_path / "csv", tmp_path / "npz"
    assert main(["simulate", "--no-compare", "-q", "-o", str(a)]) == 0
    assert main(["simulate", "--no-compare", "-q", "--format", "npz", "-o", str(b)]) == 0
    assert sorted(p.name for p in b.iterdir() if not p.name.startswith(".")) == [
        "metrics.json",
        "response.npz",
        "trajectory.json",
        "trajectory.npz",
    ]
    header = (a / "response.csv").read_text().splitlines()[0].split(",")
    rows = np.loadtxt(a / "response.csv", delimiter=",", skiprows=1)
    with np.load(b / "response.npz", allow_pickle=False) as r:
        assert list(r.files) == header
        for i, name in enumerate(header):
            # the CSV prints 17 significant digits: float64 read back exactly
            np.testing.assert_array_equal(r[name], rows[:, i])
    from mk3s_control.outputs.export import read_npz

    traj = read_npz(b / "trajectory.npz")
    lines = (a / "trajectory.csv").read_text().splitlines()
    cols = lines[0].split(",")
    q1 = np.array([float(r.split(",")[cols.index("q1")]) for r in lines[1:]])
    np.testing.assert_array_equal(np.asarray(traj.q)[:, 0], q1)


def test_a_path_over_the_point_limit_is_refused_before_any_work(tmp_path, capsys):
    n = DEFAULT_MAX_PATH_POINTS + 1
    phi = np.linspace(0.0, 20 * np.pi, n)
    pts = np.c_[0.35 + 0.05 * np.cos(phi), 0.05 * np.sin(phi), np.full(n, 0.2)]
    cfg = tmp_path / "big.toml"
    rows = ", ".join(f"[{x!r}, {y!r}, {z!r}]" for x, y, z in pts.tolist())
    cfg.write_text(f"[path]\npoints = [{rows}]\n")
    assert main(["simulate", str(cfg), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "simulation.max_samples" in err
    assert not (tmp_path / "out" / "response.csv").exists()


def test_corner_speed_auto_runs_a_gentle_corner_faster_than_v_t():
    # an 8 degree corner of a discretised curve: with corner_speed = "auto" its arc runs
    # above v_t (the speed bound is v_r); with the chapter's v_t it stays at or below it
    path = ObjectivePath(dense_arc(16))
    auto = build_proposed_plan(path, planner=PlannerParams(corner_speed="auto"))
    fixed = build_proposed_plan(path)
    v_t = PlannerParams().corner_speed_limit
    assert max(float(p.speed.max()) for p in auto.arc_profiles) > v_t
    assert max(float(p.speed.max()) for p in fixed.arc_profiles) <= v_t * (1 + 1e-12)


@pytest.mark.parametrize("n, k", [(50_001, 1), (123_457, 3)])
def test_thin_keeps_every_bucket_extremum_and_the_ends(n, k):
    from mk3s_control.reporting.decimate import thin, thin_indices

    rng = np.random.default_rng(n)
    t = np.arange(n) * 1e-3
    y = np.cumsum(rng.normal(size=(n, k)), axis=0)
    y[n // 3] = 1e3  # a spike, as a saturated sample
    idx = thin_indices(y, 2000)
    assert idx[0] == 0 and idx[-1] == n - 1 and np.all(np.diff(idx) > 0)
    assert len(idx) <= 2000 + 2
    tt, yy = thin(t, y, max_points=2000)
    np.testing.assert_array_equal(tt, t[idx])
    # every column's global extrema (the spike among them) are drawn at their samples
    np.testing.assert_array_equal(yy.max(axis=0), y.max(axis=0))
    np.testing.assert_array_equal(yy.min(axis=0), y.min(axis=0))
    # and each bucket's: the thinned curve's envelope over a bucket is the full curve's
    width = -(-n // (2000 // (2 * k)))
    for b in (0, 7, len(range(0, n, width)) - 1):
        sl = slice(b * width, min((b + 1) * width, n))
        inside = (idx >= sl.start) & (idx < sl.stop)
        np.testing.assert_array_equal(y[idx[inside]].max(axis=0), y[sl].max(axis=0))


def test_thin_leaves_short_curves_alone():
    from mk3s_control.reporting.decimate import thin

    t = np.linspace(0, 1, 6249)
    y = np.sin(t)
    tt, yy = thin(t, y)
    assert tt is t and yy is y


def test_a_plan_longer_than_its_estimate_is_refused_before_it_is_sampled():
    """A plan longer than the estimate is refused by its planned time, before sampling.

    estimate_work bounds the motion time from below (it sees the stops of
    these 20 out-and-back strokes of 50 mm, each ending at rest, but a lower
    bound is below the plan: 21.31 s against 21.36 s), so a limit between
    the bound's samples and the plan's passes the estimate while the planned
    motion exceeds it; sample_plan must refuse it, naming the key, and a
    limit one sample above the plan's (its samples plus the settling) must
    let the same plan through.
    """
    from mk3s_control.closedloop.experiment import plan_experiment
    from mk3s_control.closedloop.limits import estimate_work
    from mk3s_control.config import config_from_dict
    from mk3s_control.exceptions import LimitError

    pts = [[0.3 + 0.05 * (i % 2), 0.0002 * i, 0.2] for i in range(21)]
    cfg = config_from_dict({"path": {"points": pts}})
    res = plan_experiment(cfg, method="proposed")
    settle = round(cfg.simulation.settle_time / cfg.planner.sample_time)
    needed = len(res.trajectory) + settle
    estimated = estimate_work(cfg, "proposed").samples
    limit = (estimated + needed) // 2
    assert estimated < limit < needed  # the estimate alone would let the run start
    small = config_from_dict({"path": {"points": pts}, "simulation": {"max_samples": limit}})
    with pytest.raises(LimitError, match=r"the plan's samples .* simulation\.max_samples"):
        plan_experiment(small, method="proposed")
    enough = config_from_dict({"path": {"points": pts}, "simulation": {"max_samples": needed + 1}})
    assert len(plan_experiment(enough, method="proposed").trajectory) == len(res.trajectory)
