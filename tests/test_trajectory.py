import os

import numpy as np
import pytest

from mk3s_control import ParameterError
from mk3s_control.trajectory import Trajectory, read_taught_data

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


# The trajectory.csv of `mk3s-control plan` / `simulate`, spelled out independently of the code
HEADER = ["t"] + [f"{p}{j}" for p in ("q", "qd", "qdd") for j in (1, 2, 3)]
HEADER += ["x", "y", "z", "speed", "segment"]
HEADER_U = HEADER[:10] + ["u1", "u2", "u3"] + HEADER[10:]


def _assert_same(back, tr):
    # 17 significant digits single out every IEEE 754 double (IEEE 754-2008, 5.12.2), so
    # the printed precision is the full precision: the values come back bit for bit
    for name in ("t", "q", "qd", "qdd", "x", "speed"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name), err_msg=name)
    assert list(back.labels) == list(tr.labels)


@pytest.mark.parametrize("with_taught", [False, True])
def test_csv_round_trip_is_exact(tmp_path, with_taught):
    tr = make(n=11)
    u = RNG.normal(size=(11, 3)) if with_taught else None
    out = tr.to_csv(tmp_path / "traj.csv", taught=u)
    header = out.read_text().splitlines()[0].split(",")
    assert header == (HEADER_U if with_taught else HEADER)
    _assert_same(Trajectory.from_csv(out), tr)
    if with_taught:
        np.testing.assert_array_equal(read_taught_data(out), u)
    else:
        with pytest.raises(ParameterError, match="no taught data"):
            read_taught_data(out)
    # atomic write leaves no temporary file behind
    assert os.listdir(tmp_path) == ["traj.csv"]


def test_extreme_values_round_trip(tmp_path):
    # subnormal, huge, negative zero and values that need all 17 digits
    vals = np.array([5e-324, -1.7976931348623157e308, -0.0, 0.1 + 0.2, 1 / 3, np.pi])
    q = np.resize(vals, (6, 3))
    tr = make(n=6, q=q, labels=["p"] * 6)
    back = Trajectory.from_csv(tr.to_csv(tmp_path / "t.csv"))
    np.testing.assert_array_equal(back.q, q)
    assert np.signbit(back.q[2, 0]) == np.signbit(q[2, 0])


def test_reads_what_the_cli_writes(tmp_path, monkeypatch):
    # plan -> CSV (the CLI) -> from_csv gives back the trajectory and taught data the CLI
    # wrote, bit for bit.  The originals are caught as the CLI hands them to to_csv, so the
    # check does not rest on two runs of the planner agreeing bitwise.
    from mk3s_control.cli.app import main

    written = []
    to_csv = Trajectory.to_csv

    def spy(self, path, **kwargs):
        written.append((self, kwargs.get("taught")))
        return to_csv(self, path, **kwargs)

    monkeypatch.setattr(Trajectory, "to_csv", spy)
    for argv in (["plan"], ["simulate", "--no-compare"]):
        out = tmp_path / argv[0]
        written.clear()
        assert main([*argv, "-o", str(out)]) == 0
        assert len(written) == 1  # the CLI writes trajectory.csv through Trajectory.to_csv
        tr, u = written[0]
        path = out / "trajectory.csv"
        assert path.read_text().splitlines()[0].split(",") == HEADER_U
        back = Trajectory.from_csv(path)
        _assert_same(back, tr)
        assert u.shape == (len(tr), 3)
        np.testing.assert_array_equal(read_taught_data(path), u)
        assert back.sample_time == pytest.approx(1e-3, rel=1e-9)
        assert back.labels[0] == "line1/forward"


def test_csv_overwrite_and_bad_files(tmp_path):
    p = tmp_path / "t.csv"
    make(n=5).to_csv(p)
    make(n=6).to_csv(p)
    assert len(Trajectory.from_csv(p)) == 6
    with pytest.raises(ParameterError, match="not a file"):
        Trajectory.from_csv(tmp_path / "missing.csv")
    bad = tmp_path / "bad.csv"
    for text, match in [
        ("a,b\n1,2\n", "header"),
        ("", "header"),
        # the units-in-names header of earlier versions is not this format
        ("t_s,q1_rad\n0,0\n", "header"),
        (",".join(HEADER) + "\n" + ",".join(["0"] * 14) + "\n", "line 2 has 14 columns"),
        (",".join(HEADER) + "\n" + ",".join(["x"] * 14 + ["a"]) + "\n", "non-numeric"),
        (",".join(HEADER) + "\n" + (",".join(["nan"] * 14 + ["a"]) + "\n") * 2, "finite"),
    ]:
        bad.write_text(text)
        with pytest.raises(ParameterError, match=match):
            Trajectory.from_csv(bad)
    with pytest.raises(ParameterError, match="directory"):
        make().to_csv(tmp_path / "nope" / "t.csv")
    with pytest.raises(ParameterError, match=r"taught must have shape \(7, 3\)"):
        make().to_csv(p, taught=np.zeros((6, 3)))
    with pytest.raises(ParameterError, match="taught must be finite"):
        make().to_csv(p, taught=np.full((7, 3), np.inf))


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
