"""Cost of every stage of the pipeline but the lines' and arcs' speed planning (issue 20, item 4).

A dense synthetic toolpath (an Archimedean spiral like a pocket's, a rose, and
letter-like strokes with corners of 1-90 degrees and a few reversals; segments
of 0.1-2 mm; about 0.12 m across at 20,000 points, the area growing with the
points so that the path's density stays the same) goes through:

* reading: a G-code file of it (G1 lines, some G3 arcs and Z-only moves) and
  a CSV file (:func:`~mk3s_control.io.toolpath.load_toolpath`), and a
  collinear run of as many points (preprocessing's worst case);
* the configuration: ``Config(points=...)``, its digest, its TOML and
  loading that back;
* the objective path (``ObjectivePath``: the workspace check) and the
  proposed planner's geometry: collinear points, corners, the walk;
* a trajectory without the speed planning: every line and arc of the walk
  as a Cartesian piece at one speed (lines from and to rest at the ends and
  the stop points), about 50 samples a point (a million at 20,000 points),
  merged (``merge_pieces``);
* the plan's constraint check, the closed-loop simulation and its contour
  error (``evaluate``), the metrics, the closed-loop check of the headroom
  loop, the promises, and the outputs (``trajectory.csv``, ``.npz``,
  ``response.csv``, ``response.npz``).  The servos are given 1e4 times
  the acceleration limit: the stand-in trajectory ignores (5), and a plan
  that passes its check runs linear servos (the vectorised engine; a
  saturating run goes through the scalar one, about 2 us a sample and joint).

Each row prints the stage, the points, the items it handled (samples,
pieces, lines), the CPU time, the CPU time per 1000 points, and its ratio to
the previous size's (linear: about 1).  The last line gives the peak
resident memory of the process.

    python benchmarks/bench_pipeline.py             # 2,000 and 20,000 points
    python benchmarks/bench_pipeline.py 1000 10000
"""

from __future__ import annotations

import math
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _args import parse_counts

import mk3s_control as mk
from mk3s_control.closedloop.experiment import ExperimentResult, PlanResult
from mk3s_control.closedloop.headroom import check_closed_loop
from mk3s_control.closedloop.loop import evaluate
from mk3s_control.closedloop.metrics import compute_metrics
from mk3s_control.closedloop.promises import promise_violations, vertex_warnings
from mk3s_control.config import config_digest, config_to_toml, load_config
from mk3s_control.io.toolpath import load_toolpath, preprocess
from mk3s_control.models.compensator import CompensatorPoles
from mk3s_control.outputs.export import write_npz
from mk3s_control.outputs.metadata import response_csv, response_npz
from mk3s_control.planner import ObjectivePath, check_constraints
from mk3s_control.planner.corners import walk
from mk3s_control.planner.geometry import StraightPiece
from mk3s_control.planner.merge import CartesianPiece, merge_pieces
from mk3s_control.planner.problem import PlanningProblem

# the proposed planner's geometry steps, timed one by one (the planner's own helpers)
from mk3s_control.planner.proposed import _corners, _drop_collinear

#: Samples per path point of the trajectory (a million at 20,000 points).
SAMPLES_PER_POINT = 50
#: Sample time [s].
TS = 1e-3


def dense_path(n: int, seed: int = 0) -> np.ndarray:
    """A dense toolpath of about ``n`` points in the plane z = 0.2 m around (0.35, 0).

    60 % an Archimedean spiral (0.1-2 mm steps), 5 % a three-petal rose, 35 %
    letter-like strokes: a walk of 0.1-2 mm steps turning 1-10 degrees, now
    and then 30-90 degrees, rarely back on itself.  The radius is 0.06 m at
    20,000 points and grows as ``sqrt(n)``, so the path's density (about
    1.5 lines per mm) does not depend on ``n``.
    """
    rng = np.random.default_rng(seed)
    radius = 0.06 * math.sqrt(n / 20000)
    n_spiral, n_rose = int(0.6 * n), int(0.05 * n)
    steps = rng.uniform(1e-4, 2e-3, n_spiral)
    # r = pitch * phi / (2 pi) out to the radius; arc length ~ pitch phi^2 / (4 pi)
    pitch = math.pi * radius**2 / steps.sum()
    phi = np.sqrt(4 * math.pi * np.cumsum(steps) / pitch) + 1.0
    r = pitch * phi / (2 * math.pi)
    xy = [np.column_stack([r * np.cos(phi), r * np.sin(phi)])]
    t = np.linspace(0.0, math.pi, 20 * n_rose)  # finely, then at 0.1-2 mm steps of arc length
    rose = 0.9 * radius * np.cos(3 * t)
    fine = np.column_stack([rose * np.cos(t), rose * np.sin(t)])
    arc = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(fine, axis=0), axis=1))))
    at = np.cumsum(rng.uniform(1e-4, 2e-3, n_rose))
    at = at[at < arc[-1]]
    xy.append(np.column_stack([np.interp(at, arc, fine[:, 0]), np.interp(at, arc, fine[:, 1])]))
    p, d, walk_pts = xy[-1][-1].copy(), np.array([1.0, 0.0]), []
    for u in rng.random(n - n_spiral - len(xy[-1])):
        if u < 0.003:
            turn = math.pi  # a reversal: an out-and-back stroke
        elif u < 0.15:
            turn = math.radians(rng.uniform(30, 90)) * rng.choice([-1, 1])
        else:
            turn = math.radians(rng.uniform(1, 10)) * rng.choice([-1, 1])
        c, s = math.cos(turn), math.sin(turn)
        d = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])
        if np.linalg.norm(p) > 0.95 * radius:  # steer back inside
            d = -p / np.linalg.norm(p)
        p = p + rng.uniform(1e-4, 2e-3) * d
        walk_pts.append(p.copy())
    xy.append(np.array(walk_pts))
    pts = np.vstack(xy)
    out = np.column_stack([0.35 + pts[:, 0], pts[:, 1], np.full(len(pts), 0.2)])
    out = np.round(out, 7)
    keep = np.concatenate(([True], np.linalg.norm(np.diff(out, axis=0), axis=1) > 5e-5))
    return out[keep]


def _line(piece, v0, v1, arm):
    """The line at constant acceleration from speed v0 to v1 (a stand-in for its planning)."""
    length, u = piece.length, piece.direction
    acc = (v1 * v1 - v0 * v0) / (2 * length)

    def motion(t):
        s, sd = v0 * t + 0.5 * acc * t * t, v0 + acc * t
        return piece.start + s[:, None] * u, sd[:, None] * u, np.tile(acc * u, (t.size, 1))

    return CartesianPiece(f"{piece.label}/middle", 2 * length / (v0 + v1), motion, arm, "up", 0.0)


def pieces(path_pieces, speed, arm):
    """Every piece of the walk at one speed; lines start and end at rest next to no arc."""
    out = []
    for j, g in enumerate(path_pieces):
        if isinstance(g, StraightPiece):
            if g.length > 0:
                before = j > 0 and not isinstance(path_pieces[j - 1], StraightPiece)
                after = j + 1 < len(path_pieces) and not isinstance(
                    path_pieces[j + 1], StraightPiece
                )
                out.append(_line(g, speed if before else 0.0, speed if after else 0.0, arm))
        else:
            omega = speed / g.arc.radius
            out.append(
                CartesianPiece(g.label, g.length / speed, g.arc.motion(omega), arm, "up", 0.0)
            )
    return out


def _gcode(pts: np.ndarray) -> str:
    """G-code in mm about the path's centre: G1 lines, a G3 half circle now and then, Z moves."""
    mm = (pts - [0.35, 0.0, 0.2]) * 1e3
    lines = ["G21 G90 G17", "G0 Z5", f"G0 X{mm[0, 0]:.4f} Y{mm[0, 1]:.4f}", "G1 Z0 F600"]
    for k in range(1, len(mm)):
        x, y = mm[k, 0], mm[k, 1]
        if k % 500 == 0:
            lines += ["G1 Z1", "G1 Z0"]  # Z-only moves: repeated points
        if k % 97 == 0:
            i, j = (mm[k, :2] - mm[k - 1, :2]) / 2
            lines.append(f"G3 X{x:.4f} Y{y:.4f} I{i:.4f} J{j:.4f}")
        else:
            lines.append(f"G1 X{x:.4f} Y{y:.4f} ; move {k}")
    return "\n".join(lines) + "\n"


class Stages:
    """Times the stages of one size; ``rows`` holds ``(stage, items, cpu seconds)``."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, int, float]] = []

    def run(self, stage, items, fn):
        t0 = time.process_time()
        out = fn()
        self.rows.append(
            (stage, items(out) if callable(items) else items, time.process_time() - t0)
        )
        return out


def measure(n: int, folder: Path) -> list[tuple[str, int, float]]:
    """Time every stage on an ``n``-point path; return its rows."""
    st = Stages()
    pts = dense_path(n)
    gcode, csv = folder / f"path{n}.nc", folder / f"path{n}.csv"
    gcode.write_text(_gcode(pts))
    np.savetxt(csv, pts, delimiter=",", header="x,y,z", comments="")
    offset = (0.35, 0.0, 0.2)
    st.run("read G-code", lambda tp: tp.preprocessing.points_read, lambda: load_toolpath(
        gcode, tolerance=1e-3, offset=offset))  # fmt: skip
    st.run("read CSV", len(pts), lambda: load_toolpath(csv, tolerance=1e-3))
    line = np.linspace([0.33, 0.0, 0.2], [0.38, 0.02, 0.2], len(pts))
    st.run("preprocess collinear run", len(line), lambda: preprocess(line, 1e-3))
    cfg = st.run("Config(points)", len(pts), lambda: mk.Config(points=[tuple(p) for p in pts]))
    st.run("config_digest", len(pts), lambda: config_digest(cfg))
    toml = folder / f"config{n}.toml"
    st.run("config_to_toml", len(pts), lambda: toml.write_text(config_to_toml(cfg)))
    st.run("load_config (points)", len(pts), lambda: load_config(toml))
    path = st.run("ObjectivePath", len(pts), lambda: ObjectivePath(pts))
    robot, planner = cfg.robot_params, cfg.planner_params
    problem = PlanningProblem(path, robot, planner)
    kept = st.run("drop collinear", len, lambda: _drop_collinear(np.asarray(path.points), 1e-3))
    corners, _ = st.run("corners", len(kept) - 2, lambda: _corners(problem, kept))
    geo = st.run("walk", len, lambda: walk(kept, corners))
    speed = sum(g.length for g in geo) / (SAMPLES_PER_POINT * n * TS)
    ps = pieces(geo, speed, problem.arm)
    traj = st.run("merge_pieces", len(ps), lambda: merge_pieces(ps, TS, problem.arm))
    ns = len(traj)
    st.run("check_constraints", ns, lambda: check_constraints(traj, path, robot, planner))
    # the stand-in trajectory ignores (5): servos of 1e4 times the limit stay linear, as
    # they do on a plan that passes its check (a saturating run takes the scalar engine)
    robot = robot.derive(max_joint_accel=tuple(1e4 * a for a in robot.max_joint_accel))
    loop = st.run("evaluate (simulate)", ns, lambda: evaluate(
        traj, path, robot, compensator="inverse"))  # fmt: skip
    metrics = st.run("compute_metrics", ns, lambda: compute_metrics(loop, path))
    st.run("check_closed_loop", ns, lambda: check_closed_loop(
        traj, path, robot, [robot], compensator="inverse", poles=CompensatorPoles(),
        rated_speed=planner.rated_speed, corner_speed=planner.corner_speed_limit,
        tolerance=planner.tolerance, settle_time=0.5))  # fmt: skip
    taught = loop.u[:ns]
    constraints = check_constraints(traj, path, robot, planner)
    plan = PlanResult(cfg, "proposed", path, robot, traj, constraints, taught)
    res = ExperimentResult(plan=plan, closed_loop=loop, metrics=metrics)
    st.run("promises", ns, lambda: (promise_violations(res), vertex_warnings(res)))
    st.run("trajectory.csv", ns, lambda: traj.to_csv(folder / "trajectory.csv", taught=taught))
    st.run("trajectory.npz", ns, lambda: write_npz(folder / "t.npz", traj, taught=taught))
    st.run("response.csv", ns, lambda: (folder / "response.csv").write_text(response_csv(res)))
    st.run("response.npz", ns, lambda: (folder / "response.npz").write_bytes(response_npz(res)))
    return st.rows


def main(argv):
    sizes = parse_counts(
        __doc__,
        "sizes",
        [2000, 20000],
        "points (default 2000 20000)",
        minimum=100,
        many=True,
        argv=argv,
    ).sizes
    mk.plan_experiment()  # warm up: sympy's Jacobian, scipy's k-d tree
    print(f"{'stage':26} {'points':>7} {'items':>9} {'CPU s':>8} {'s/1000 pt':>10} {'x':>6}")
    before: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            total = 0.0
            for stage, items, cpu in measure(n, Path(tmp)):
                per = 1e3 * cpu / n
                ratio = f"{per / before[stage]:6.2f}" if before.get(stage) else f"{'':6}"
                print(f"{stage:26} {n:7d} {items:9d} {cpu:8.3f} {per:10.4f} {ratio}", flush=True)
                before[stage] = per
                total += cpu
            print(f"{'all stages':26} {n:7d} {'':9} {total:8.3f} {1e3 * total / n:10.4f}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory {peak:.0f} MB (x: the s/1000 pt ratio to the size before)")


if __name__ == "__main__":
    main(sys.argv[1:])
