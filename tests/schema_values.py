"""Test values for every configuration key, generated from the schema's metadata.

Used by test_config.py and test_sweep.py so that a new key is tested by adding
its field, without touching the tests.  The expected canonical forms are
computed here by hand (floats, tuples), not by the code under test.
"""

import math
from pathlib import Path

from mk3s_control.config import default_config

OTHER_PATH = ((0.35, 0.0, 0.1), (0.30, 0.05, 0.2))
#: A small G-code file (a 20 mm square) for the file key, by absolute name.
TOOLPATH = str(Path(__file__).resolve().parent / "data" / "strokes_square.nc")


def _numbers(k, default):
    """Valid numbers for a key: the default (if numeric), another inside, a closed end."""
    b = k.bound
    out = []
    if isinstance(default, float):
        out.append(default)
        other = default * 1.25 if default != 0 else 1.0
        if other in b:
            out.append(other)
    elif math.isinf(b.high):
        out.append(b.low + 0.5)
    else:
        out.append((b.low + b.high) / 2)
    if b.closed_low and b.low not in out:
        out.append(b.low)
    return out


def valid_values(k):
    """(raw value as in a TOML file, expected canonical value) pairs that the key accepts."""
    default = default_config().get_key(k.path)
    if k.kind == "choice":
        return [(c, c) for c in k.choices]
    if k.integer:  # whole numbers only, returned as int; a whole float is accepted too
        x = int(default if k.kind == "number" else default[0])
        if k.kind == "number":
            return [(x, x), (x + 3, x + 3), (float(x + 2), x + 2)]
        return [(x, (x,) * 3), ([x, x + 1, x + 2], (x, x + 1, x + 2)), (2.0, (2, 2, 2))]
    if k.kind == "number":
        return [(m, m) for m in k.choices] + [(x, float(x)) for x in _numbers(k, default)]
    if k.kind == "per_joint":
        x = default[0]
        y = x or 0.01  # a default of 0 (an effect that is off) needs another value beside it
        vec = [x, 1.25 * y, 1.5 * y]
        n = int(2 * x) or 1  # an integer, as a TOML file may give it
        return [(x, (x, x, x)), (vec, tuple(vec)), (n, (float(n),) * 3)]
    if k.kind == "pair":
        a, b = default
        return [([a, b], (a, b)), ([1.25 * a, 1.5 * b], (1.25 * a, 1.5 * b))]
    if k.kind == "file":
        return [(TOOLPATH, TOOLPATH)]
    if k.kind == "flag":
        return [(True, True), (False, False)]
    if k.kind == "vector":  # small placements that keep the chapter's path in the workspace
        return [([0, 0, 0], (0.0, 0.0, 0.0)), ([0.001, -0.002, 0.5], (0.001, -0.002, 0.5))]
    assert k.kind == "points", k.kind
    return [([list(p) for p in default], default), ([list(p) for p in OTHER_PATH], OTHER_PATH)]


def invalid_values(k):
    """Values of a wrong type or out of range for the key (raw, as in a TOML file)."""
    if k.kind == "choice":
        return [1, True, "nonsense", [k.choices[0]]]
    if k.kind == "points":
        return ["x", 1.0, [[0.35, 0.0, 0.1]], [[0.35, 0.0], [0.4, 0.1]], [[0.3, 0, 0.1], "p"]]
    if k.kind == "file":
        return [1, True, "", "  ", ["part.nc"]]
    if k.kind == "flag":
        return [1, 0, "true", [True]]
    if k.kind == "vector":
        return ["x", True, 1.0, [], [1.0, 2.0], [1.0, 2.0, 3.0, 4.0], [1.0, "a", 3.0]]
    bad = ["x", True, [], [[1.0]]]
    b = k.bound
    outside = [b.low if not b.closed_low else b.low - 0.5] if math.isfinite(b.low) else []
    outside += [b.high if not b.closed_high else b.high + 0.5] if math.isfinite(b.high) else []
    if k.integer:
        outside.append(1.5)  # not whole
    if k.kind == "number":
        return bad + outside + [[outside[0]]]
    if k.kind == "per_joint":
        ok = default_config().get_key(k.path)[0]
        return bad + outside + [[ok, ok], [ok, outside[0], ok], [ok, ok, ok, ok]]
    ok = default_config().get_key(k.path)[0]  # pair
    return bad + [ok, [ok], [ok, ok, ok], [ok, outside[0]]]
