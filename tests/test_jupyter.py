"""Jupyter and python-control: short reprs, HTML tables, TimeResponseData, labelled plots."""

import control
import numpy as np
import pytest

from mk3s_control.closedloop.experiment import run_experiment
from mk3s_control.config import default_config

#: A repr that fits a few lines of a notebook (the issue measured 14,401 characters).
SHORT = 400


@pytest.fixture(scope="module")
def runs():
    cfg = default_config()
    return {m: run_experiment(cfg, method=m) for m in ("proposed", "conventional")}


def test_reprs_are_short_and_say_what_matters(runs):
    res = runs["conventional"]
    for obj in (
        res,
        res.plan,
        res.metrics,
        res.trajectory,
        res.closed_loop,
        res.closed_loop.response,
    ):
        text = repr(obj)
        assert len(text) < SHORT, (type(obj).__name__, len(text))
        assert "\n" not in text and text.startswith(type(obj).__name__ + "(")
    text = repr(res)
    assert "method='conventional'" in text and f"samples={len(res.trajectory)}" in text
    assert f"{res.metrics.motion_time_s:.4g}" in text
    n = len(res.metrics.saturation_intervals)
    assert n > 5 and f"<{n} intervals>" in repr(res.metrics)


def test_html_tables(runs):
    from mk3s_control.closedloop.metrics import SUMMARY_ROWS

    res = runs["proposed"]
    page = res._repr_html_()
    assert page.startswith("<table>") and page.endswith("</table>")
    for label, fn in SUMMARY_ROWS:
        assert f"<td>{fn(res.metrics)}</td>" in page, label
    assert "<td>motion time [s]</td>" in res.metrics._repr_html_()
    traj_html = res.trajectory._repr_html_()
    for label, a, b in res.trajectory.segments():
        assert f"<td>{label}</td>" in traj_html and f"<td>{b - a}</td>" in traj_html


def test_sweep_result_repr_and_html():
    from mk3s_control.sweep import run_sweep, sweep_spec

    spec = sweep_spec(
        {"parameter": [{"name": "planner.tolerance", "values": [0.001, 0.002]}]},
        base=default_config(),
    )
    res = run_sweep(spec, workers=1, progress=False)
    text = repr(res)
    assert text.startswith("SweepResult(settings=2, ok=2, failed=0") and len(text) < SHORT
    page = res._repr_html_()
    assert page.count("<tr>") == 3  # header and two settings
    assert "planner.tolerance_m" in page


def test_to_timeresponse_names_every_signal(runs):
    res = runs["proposed"]
    loop = res.closed_loop
    resp = res.to_timeresponse()
    assert isinstance(resp, control.TimeResponseData)
    joints = (1, 2, 3)
    assert list(resp.input_labels) == ["u1", "u2", "u3"]
    expected = [f"{s}{j}" for s in ("theta", "thetad", "thetadd", "demand") for j in joints]
    assert list(resp.output_labels) == expected + ["x", "y", "z", "speed", "contour_error"]
    assert list(resp.state_labels) == [f"{s}{j}" for j in joints for s in ("theta", "thetad")]
    np.testing.assert_array_equal(resp.time, loop.t)
    out = np.asarray(resp.outputs)
    k = list(resp.output_labels).index
    np.testing.assert_array_equal(out[k("theta2")], loop.response.theta[:, 1])
    np.testing.assert_array_equal(out[k("contour_error")], loop.contour_error)
    np.testing.assert_array_equal(np.asarray(resp.inputs)[2], loop.u[:, 2])
    states = np.asarray(resp.states)
    np.testing.assert_array_equal(
        states[list(resp.state_labels).index("thetad1")], loop.response.thetad[:, 0]
    )
    if hasattr(control, "NamedSignal") or type(resp.outputs).__name__ == "NamedSignal":
        # python-control >= 0.10.2 indexes signals by name
        np.testing.assert_array_equal(resp.outputs["theta3"], loop.response.theta[:, 2])
    servo = loop.response.to_timeresponse()
    assert servo.ninputs == 0 and list(servo.output_labels) == expected


def test_python_control_plots_and_tables_take_it(runs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    resp = runs["proposed"].closed_loop.response.to_timeresponse()
    cplt = resp.plot()
    labels = [ax.get_ylabel() for ax in np.ravel(cplt.axes)]
    assert "theta1" in labels and "demand3" in labels
    plt.close("all")
    pandas = pytest.importorskip("pandas")
    frame = resp.to_pandas()
    assert isinstance(frame, pandas.DataFrame) and "theta1" in frame.columns


def test_plot_helpers_draw_every_labelled_result(runs):
    # any labels, none dropped: three entries give three curves (and three Fig. 6 columns)
    import matplotlib

    matplotlib.use("Agg")
    from mk3s_control.reporting import joint_plots, plots

    other = run_experiment(default_config().replace(regulator_poles=(-120.0, -120.0)))
    results = {"mu=-60": runs["proposed"], "mu=-120": other, "conventional": runs["conventional"]}
    fig = plots.plot_contour_error(results)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    for name in results:
        assert any(lab.startswith(f"{name}:") for lab in labels), (name, labels)
    fig6 = plots.plot_fig6(results)
    titles = [ax.get_title() for ax in fig6.axes]
    assert all(any(t.startswith(name) for t in titles) for name in results)
    fig7 = plots.plot_fig7(results)
    assert set(results) <= set(fig7.axes[1].get_legend_handles_labels()[1])
    zoom = plots.plot_corner_zooms(results)
    assert all(name in zoom.axes[0].get_title() for name in results)
    for fig in (joint_plots.plot_joint_motion(results), joint_plots.plot_taught_data(results)):
        legend = fig.axes[0].get_legend_handles_labels()[1]
        assert all(any(lab.startswith(name) for lab in legend) for name in results), legend
    colors = [c for _, _, c in plots.labelled_results(results)]
    assert len(set(colors)) == 3


def test_plot_helpers_refuse_what_they_cannot_draw(runs):
    from mk3s_control.exceptions import ParameterError
    from mk3s_control.reporting import plots

    with pytest.raises(ParameterError, match="non-empty dict"):
        plots.plot_fig6({})
    with pytest.raises(ParameterError, match=r"results\['x'\] must be an ExperimentResult"):
        plots.plot_contour_error({"x": runs["proposed"].metrics})
    cfg = default_config().replace_key(
        "path.points", [[0.35, 0, 0.1], [0.41, 0.1, 0.15], [0.3, 0.0, 0.3]]
    )
    elsewhere = run_experiment(cfg)
    with pytest.raises(ParameterError, match="another objective path"):
        plots.plot_corner_zooms({"a": runs["proposed"], "b": elsewhere})


def test_corner_rows_are_measured_on_the_plan_and_the_run(runs):
    from mk3s_control.reporting.summaries import corner_rows

    res = runs["proposed"]
    rows = corner_rows(res)
    pts = res.path.points
    assert [r.corner for r in rows] == list(range(1, len(pts) - 1))
    arcs = {lab: (a, b) for lab, a, b in res.trajectory.segments() if lab.startswith("corner")}
    for r in rows:
        a_pt, b_pt, c_pt = pts[r.corner - 1], pts[r.corner], pts[r.corner + 1]
        u, w = a_pt - b_pt, c_pt - b_pt
        beta = np.arccos(u @ w / np.linalg.norm(u) / np.linalg.norm(w))
        assert r.angle_rad == pytest.approx(beta, rel=1e-12)
        # every arc sample lies on the circle of the measured radius (fitted through 3 of them)
        a, b = arcs[f"corner{r.corner}"]
        x = res.trajectory.x[a:b]
        centre_dist = _circle_centre_distances(x, r.radius_m)
        np.testing.assert_allclose(centre_dist, r.radius_m, rtol=1e-6)
        assert r.speed_m_per_s == pytest.approx(res.trajectory.speed[a:b].mean(), rel=1e-12)
        assert 0 < r.max_error_m <= res.metrics.max_contour_error_m
    conv = corner_rows(runs["conventional"])
    assert all(np.isnan(r.radius_m) for r in conv)  # sharp corners: no arc
    # the chapter's claim: the conventional planner cuts the corners, the proposed one does not
    assert all(c.max_error_m > 5 * p.max_error_m for c, p in zip(conv, rows, strict=True))


def _circle_centre_distances(x, radius):
    # centre of the circle through the first, middle and last sample (plane geometry)
    p0, p1, p2 = x[0], x[len(x) // 2], x[-1]
    u, w = p1 - p0, p2 - p0
    n = np.cross(u, w)
    centre = p0 + ((u @ u) * np.cross(w, n) + (w @ w) * np.cross(n, u)) / (2 * (n @ n))
    return np.linalg.norm(x - centre, axis=1)


def test_saturation_rows_peak_beyond_the_limit(runs):
    from mk3s_control.reporting.summaries import saturation_rows

    assert saturation_rows(runs["proposed"]) == []
    res = runs["conventional"]
    rows = saturation_rows(res)
    assert [r.name for r in rows] == [iv.name for iv in res.metrics.saturation_intervals]
    loop = res.closed_loop
    for r in rows:
        assert r.start_s <= r.end_s and r.joint in (1, 2, 3)
        assert r.peak_demand_over_limit > 1.0  # saturated: the demand exceeds the limit
        sel = (loop.t >= r.start_s) & (loop.t <= r.end_s)
        j = r.joint - 1
        both = np.concatenate([loop.response.demand[sel, j], loop.response.demand_end[sel, j]])
        assert r.peak_demand_over_limit * loop.accel_max[j] == pytest.approx(np.abs(both).max())
