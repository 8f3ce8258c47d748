import os

import numpy as np
import pytest

from mk3s_control import ParameterError
from mk3s_control.trajectory import Trajectory

RNG = np.random.default_rng(3)


def make(n=7, dt=1e-3, t0=0.0, labels=None, **over):
    data = dict(
        t=t0 + dt * np.arange(n),
        q=RNG.normal(size=(n, 3)),
        qd=RNG.normal(size=(n, 3)),
        qdd=RNG.normal(size=(n, 3)),
        x=RNG.normal(size=(n, 3)),
        speed=np.abs(RNG.normal(size=n)),
        labels=labels if labels is not None else ["a"] * 3 + ["b/c"] * 2 + ["a"] * (n - 5),
    )
    data.update(over)
    return Trajectory(**data)


def test_properties_and_segments():
    tr = make(n=9, dt=2e-3, t0=1.0)
    assert tr.sample_time == pytest.approx(2e-3, rel=1e-12)
    assert tr.duration == pytest.approx(16e-3, rel=1e-12)
    assert len(tr) == 9
    assert tr.segments() == [("a", 0, 3), ("b/c", 3, 5), ("a", 5, 9)]


def test_arrays_are_read_only_copies():
    q = RNG.normal(size=(7, 3))
    tr = make(q=q)
    q[0, 0] = 99.0
    assert tr.q[0, 0] != 99.0
    with pytest.raises(ValueError):
        tr.q[0, 0] = 1.0
    with pytest.raises(AttributeError):
        tr.t = np.arange(7)


def test_csv_round_trip_is_exact(tmp_path):
    tr = make(n=11)
    out = tr.to_csv(tmp_path / "traj.csv")
    header = out.read_text().splitlines()[0].split(",")
    assert header[:2] == ["t_s", "q1_rad"]
    assert "qd3_rad_per_s" in header and "qdd1_rad_per_s2" in header
    assert header[-2:] == ["speed_m_per_s", "label"]
    back = Trajectory.from_csv(out)
    for name in ("t", "q", "qd", "qdd", "x", "speed"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))  # 17 digits: exact
    assert list(back.labels) == list(tr.labels)
    # atomic write leaves no temporary file behind
    assert os.listdir(tmp_path) == ["traj.csv"]


def test_csv_overwrite_and_bad_files(tmp_path):
    p = tmp_path / "t.csv"
    make(n=5).to_csv(p)
    make(n=6).to_csv(p)
    assert len(Trajectory.from_csv(p)) == 6
    with pytest.raises(ParameterError, match="not a file"):
        Trajectory.from_csv(tmp_path / "missing.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(ParameterError, match="header"):
        Trajectory.from_csv(bad)
    with pytest.raises(ParameterError, match="directory"):
        make().to_csv(tmp_path / "nope" / "t.csv")


@pytest.mark.parametrize(
    "over, match",
    [
        (dict(t=np.array([0.0, 1e-3, 2.5e-3, 3e-3, 4e-3, 5e-3, 6e-3])), "uniformly"),
        (dict(t=-1e-3 * np.arange(7)), "uniformly"),
        (dict(t=np.zeros(1), q=np.zeros((1, 3))), "n >= 2"),
        (dict(q=np.zeros((7, 2))), "q must have shape"),
        (dict(qd=np.full((7, 3), np.nan)), "qd must be finite"),
        (dict(speed=-np.ones(7)), "non-negative"),
        (dict(speed=np.ones(6)), "speed must have shape"),
        (dict(labels=["a"] * 6), "labels must have shape"),
        (dict(labels=["a,b"] * 7), "labels"),
        (dict(labels=[""] * 7), "labels"),
    ],
)
def test_validation(over, match):
    with pytest.raises(ParameterError, match=match):
        make(**over)
