import pytest

from mk3s_control import ParameterError
from mk3s_control.planner import PlannerParams


def test_defaults_are_the_chapter_values():
    p = PlannerParams()
    # section 4.1 (units corrected to m/s, docs/chapter.md#lost); t_s and via spacing are
    # assumptions (docs/chapter.md#assumptions)
    assert (p.rated_speed, p.corner_speed, p.tolerance) == (0.15, 0.02, 0.001)
    assert (p.sample_time, p.conventional_speed, p.via_spacing) == (0.001, 0.05, 0.001)


@pytest.mark.parametrize(
    "field, value",
    [
        ("rated_speed", 0.0),
        ("corner_speed", -0.01),
        ("tolerance", float("nan")),
        ("sample_time", float("inf")),
        ("conventional_speed", "fast"),
        ("via_spacing", -1e-3),
    ],
)
def test_invalid_field_is_named(field, value):
    with pytest.raises(ParameterError, match=field):
        PlannerParams(**{field: value})


def test_corner_speed_above_rated_speed_is_rejected():
    with pytest.raises(ParameterError, match="corner_speed"):
        PlannerParams(rated_speed=0.1, corner_speed=0.2)


def test_replace_validates_and_is_frozen():
    p = PlannerParams().replace(tolerance=5e-4)
    assert p.tolerance == 5e-4
    with pytest.raises(ParameterError, match="no field"):
        p.replace(speed=1.0)
    with pytest.raises(AttributeError):
        p.tolerance = 1.0
    assert hash(p) == hash(PlannerParams(tolerance=5e-4))
