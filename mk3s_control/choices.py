"""The enumerations of the toolbox, defined once.

Every module that accepts one of these choices (the planners, the
compensators, the simulation engines, the configuration, the sweeps and the
command line) takes its options from here, so they cannot disagree.
"""

from __future__ import annotations

__all__ = [
    "BUDGET_MODES",
    "COMPENSATOR_KINDS",
    "CORNER_CRITERIA",
    "ELBOWS",
    "ENGINES",
    "HEADROOM_MODES",
    "LINE_METHODS",
    "METHODS",
    "UNCERTAINTY_MODES",
]

#: Planners: the proposed method of section 3 and the conventional uniform-speed one.
METHODS = ("proposed", "conventional")
#: Feedforward compensators: Goto's eq. (16), none, the exact servo inverse, Tomizuka's ZPETC.
COMPENSATOR_KINDS = ("goto", "none", "inverse", "zpetc")
#: Simulation engines: the fast exact-step engine and the python-control reference.
ENGINES = ("fast", "control")
#: Inverse-kinematics branches.
ELBOWS = ("up", "down")
#: Named modes of ``[planner] accel_headroom`` and ``speed_headroom`` (besides numbers).
HEADROOM_MODES = ("auto", "none")
#: Named modes of ``[planner] error_budget`` (besides a share of the tolerance).
BUDGET_MODES = ("none", "auto")
#: Named modes of ``[planner] gain_uncertainty`` (besides a relative gain error).
UNCERTAINTY_MODES = ("none",)
#: Corner criteria of the proposed planner: the chapter's tube (7) alone, or also every vertex.
CORNER_CRITERIA = ("path", "vertex")
#: How the proposed planner plans its lines: "auto", section 3.3's via points, or the whole
#: path's speed in one time-optimal pass.
LINE_METHODS = ("auto", "via", "topp")
