"""Run logs: the CSV format, its round trip and one clear line for each bad log."""

import numpy as np
import pytest

from mk3s_control.exceptions import ParameterError
from mk3s_control.io.runlog import (
    MIN_SAMPLES,
    REQUIRED_COLUMNS,
    RunLog,
    RunLogError,
    read_run_log,
    write_run_log,
)

N = 200
DT = 1e-3


def sample_log(n=N, start=0.0):
    rng = np.random.default_rng(0)
    u = np.cumsum(rng.normal(0, 1e-4, (n, 3)), axis=0) + [0.1, 0.2, 1.1]
    theta = u + rng.normal(0, 1e-6, (n, 3))
    return RunLog.from_samples(u, theta, DT, start=start)


def write_rows(path, header, rows):
    lines = [",".join(header)] + [",".join(str(c) for c in row) for row in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def table(log):
    return [
        [repr(float(log.t[k]))]
        + [repr(float(x)) for x in log.u[k]]
        + [repr(float(x)) for x in log.theta[k]]
        for k in range(len(log))
    ]


def one_line_error(path, match):
    with pytest.raises(RunLogError, match=match) as info:
        read_run_log(path)
    assert "\n" not in str(info.value)
    assert str(path) in str(info.value) or "run log" in str(info.value)
    return str(info.value)


def test_write_then_read_restores_the_log_exactly(tmp_path):
    log = sample_log(start=2.5)
    extra = {"thetad1": np.linspace(0, 1, N), "contour_error": np.zeros(N)}
    write_run_log(tmp_path / "run.csv", log, extra_columns=extra)
    back = read_run_log(tmp_path / "run.csv")
    # 17 significant digits round-trip a double exactly
    np.testing.assert_array_equal(back.t, log.t)
    np.testing.assert_array_equal(back.u, log.u)
    np.testing.assert_array_equal(back.theta, log.theta)
    assert back.sample_time == pytest.approx(DT, rel=1e-12)
    first = (tmp_path / "run.csv").read_text().splitlines()[0]
    assert first == ",".join(REQUIRED_COLUMNS) + ",thetad1,contour_error"
    with pytest.raises(ValueError):
        back.u[0, 0] = 1.0  # read-only


def test_column_order_is_free_and_extra_columns_are_ignored(tmp_path):
    log = sample_log()
    header = ["theta3", "label", "u2", "t", "theta1", "u1", "x", "theta2", "u3"]
    pos = {name: i for i, name in enumerate(REQUIRED_COLUMNS)}
    rows = []
    for row in table(log):
        cells = {name: row[pos[name]] for name in REQUIRED_COLUMNS}
        rows.append([cells.get(h, "corner1" if h == "label" else "0.5") for h in header])
    back = read_run_log(write_rows(tmp_path / "r.csv", header, rows))
    np.testing.assert_array_equal(back.u, log.u)
    np.testing.assert_array_equal(back.theta, log.theta)


def test_timestamps_rounded_to_a_microsecond_pass(tmp_path):
    log = sample_log(start=123.0)
    rows = table(log)
    for row in rows:
        row[0] = f"{float(row[0]):.6f}"
    back = read_run_log(write_rows(tmp_path / "r.csv", REQUIRED_COLUMNS, rows))
    assert back.sample_time == pytest.approx(DT, rel=1e-6)


@pytest.mark.parametrize(
    ("header", "match"),
    [
        (
            ["t", "u1", "u2", "u3", "Theta_1", "theta2", "theta3"],
            r"missing column 'theta1' \('Theta_1' looks like a mistyped 'theta1'\)",
        ),
        (
            ["t_s", "u1", "u2", "u3", "theta1", "theta2", "theta3"],
            r"missing column 't' \('t_s' looks like a mistyped 't'\)",
        ),
        (
            ["t", "u1", "u2", "u3", "theta1", "thta2", "theta3"],
            r"missing column 'theta2' \('thta2' looks like a mistyped 'theta2'\)",
        ),
        (
            ["t", "u1", "u2", "theta1", "theta2", "theta3", "x"],
            r"missing column 'u3'; a run log needs the columns t,u1,u2,u3,theta1,theta2,theta3$",
        ),
    ],
)
def test_a_missing_column_is_named_with_the_column_that_looks_mistyped(tmp_path, header, match):
    rows = [[f"{k * DT}"] + ["0.0"] * (len(header) - 1) for k in range(N)]
    one_line_error(write_rows(tmp_path / "r.csv", header, rows), match)


def test_a_duplicated_column_is_refused(tmp_path):
    header = ["t", "u1", "u2", "u3", "theta1", "theta2", "theta3", "u2"]
    rows = [[f"{k * DT}"] + ["0.0"] * 7 for k in range(N)]
    one_line_error(write_rows(tmp_path / "r.csv", header, rows), "column 'u2' appears 2 times")


@pytest.mark.parametrize(
    ("cell", "match"),
    [
        ("nan", r"line 12, column theta2: 'nan' is not a finite number"),
        ("inf", r"line 12, column theta2: 'inf' is not a finite number"),
        ("0.1.2", r"line 12, column theta2: '0.1.2' is not a number"),
        ("", r"line 12, column theta2: '' is not a number"),
    ],
)
def test_a_bad_cell_names_its_line_and_column(tmp_path, cell, match):
    rows = table(sample_log())
    rows[10][5] = cell  # body row 10 is file line 12 (the header is line 1)
    one_line_error(write_rows(tmp_path / "r.csv", REQUIRED_COLUMNS, rows), match)


def test_a_short_row_is_refused(tmp_path):
    rows = table(sample_log())
    rows[3] = rows[3][:-1]
    path = write_rows(tmp_path / "r.csv", REQUIRED_COLUMNS, rows)
    one_line_error(path, "line 5 has 6 cells, the header has 7")


def test_a_lost_sample_makes_the_time_base_non_uniform(tmp_path):
    rows = table(sample_log())
    del rows[50]
    path = write_rows(tmp_path / "r.csv", REQUIRED_COLUMNS, rows)
    one_line_error(path, r"time base t is not uniform: t\[50\]")


def test_time_running_backwards_is_refused_as_not_increasing(tmp_path):
    rows = table(sample_log())[::-1]
    one_line_error(write_rows(tmp_path / "r.csv", REQUIRED_COLUMNS, rows), "does not increase")


def test_a_too_short_log_states_the_minimum_and_why(tmp_path):
    rows = table(sample_log())[: MIN_SAMPLES - 1]
    msg = one_line_error(
        write_rows(tmp_path / "r.csv", REQUIRED_COLUMNS, rows),
        f"has {MIN_SAMPLES - 1} samples, at least {MIN_SAMPLES} are needed",
    )
    assert "delay" in msg


def test_a_run_at_rest_is_refused(tmp_path):
    log = sample_log()
    rows = table(RunLog.from_samples(log.u, log.theta, DT))
    for row in rows:
        row[1:4] = table(log)[0][1:4]
    one_line_error(write_rows(tmp_path / "r.csv", REQUIRED_COLUMNS, rows), "the run is at rest")


def test_an_arm_that_did_not_move_is_refused():
    log = sample_log()
    with pytest.raises(RunLogError, match="the arm did not move"):
        RunLog(log.t, log.u, np.repeat(log.theta[:1], N, axis=0))


def test_missing_and_empty_files(tmp_path):
    one_line_error(tmp_path / "nope.csv", "does not exist")
    (tmp_path / "empty.csv").write_text("")
    one_line_error(tmp_path / "empty.csv", "is empty")


def test_run_log_errors_are_parameter_errors():
    assert issubclass(RunLogError, ParameterError)
    with pytest.raises(ValueError, match="u must have shape"):
        RunLog(np.arange(N) * DT, np.zeros((N, 2)), np.zeros((N, 3)))
    with pytest.raises(RunLogError, match="sample_time must be finite and positive"):
        RunLog.from_samples(np.zeros((N, 3)), np.zeros((N, 3)), 0.0)
    with pytest.raises(RunLogError, match=r"u must be finite, got nan at index \(3, 1\)"):
        u = np.zeros((N, 3))
        u[3, 1] = np.nan
        RunLog(np.arange(N) * DT, u, u)


def test_write_refuses_bad_extra_columns_and_missing_folders(tmp_path):
    log = sample_log()
    with pytest.raises(RunLogError, match="'u1' is taken"):
        write_run_log(tmp_path / "r.csv", log, extra_columns={"u1": np.zeros(N)})
    with pytest.raises(RunLogError, match="must have shape"):
        write_run_log(tmp_path / "r.csv", log, extra_columns={"x": np.zeros(N - 1)})
    with pytest.raises(ParameterError, match="directory does not exist"):
        write_run_log(tmp_path / "missing" / "r.csv", log)
    assert not (tmp_path / "r.csv").exists()
