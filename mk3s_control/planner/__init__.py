"""Trajectory planners of the chapter (section 3) and the conventional baseline (section 4.1)."""

from ._errors import PlanningError
from .corners import CornerGeometry, CornerSampling, chapter_corner, tangent_corner
from .params import PlannerParams
from .path import ObjectivePath

__all__ = [
    "CornerGeometry",
    "CornerSampling",
    "ObjectivePath",
    "PlannerParams",
    "PlanningError",
    "chapter_corner",
    "tangent_corner",
]
