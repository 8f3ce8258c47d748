"""Printed numbers held at their printed precision (issue 17).

A number printed in the README (or any text a test keeps) matches a computed value when
they differ by at most one unit in the last digit the README prints: ``17.734`` matches
``17.735`` and ``17.7345``, not ``17.736``.  A fitted or simulated value's last digits
depend on the CPU's SIMD loops; its printed digits beyond the first few are not the
method's.  Text around the numbers must be equal.  Numbers are compared exactly as
decimals (no binary rounding of the unit).
"""

import re
from decimal import Decimal

__all__ = ["NUMBER", "assert_same_printout", "matches_printed", "numbers", "unit"]

#: A printed number: optional sign, digits with an optional point, optional exponent; not
#: the digits of a name (``j1``, ``line2``, ``mk3s``) and not a range's dash (``13-17``),
#: except after a lone ``x`` (the ratios ``x2.38``).
NUMBER = re.compile(
    r"(?:(?<![\w.])|(?<=\bx))(?:(?<![\d.])[-+])?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?"
)


def unit(printed: str) -> Decimal:
    """One unit in the last printed digit of ``printed`` (``"17.734"`` -> 0.001)."""
    exponent = Decimal(printed.strip()).as_tuple().exponent
    assert isinstance(exponent, int), printed  # not inf or nan
    return Decimal(1).scaleb(exponent)


def matches_printed(value, printed: str) -> bool:
    """Whether ``value`` (a number, or its printed text) is within one unit of ``printed``.

    The unit is that of ``printed``'s last digit; ``value`` may be printed to more or
    fewer digits (``%g`` drops trailing zeros: ``13`` for ``13.000``).
    """
    got = Decimal(value.strip()) if isinstance(value, str) else Decimal(repr(float(value)))
    return abs(got - Decimal(printed.strip())) <= unit(printed)


def numbers(text: str) -> tuple[list[str], list[str]]:
    """Split ``text`` into the text between its numbers and the numbers, both as printed."""
    return NUMBER.split(text), NUMBER.findall(text)


def assert_same_printout(actual: str, expected: str) -> None:
    """Assert that ``actual`` is ``expected`` with each number within a unit of its last digit.

    The text between the numbers must be equal, character for character.
    """
    got_text, got = numbers(actual)
    want_text, want = numbers(expected)
    assert got_text == want_text and len(got) == len(want), (
        f"the text differs, not only its numbers:\n{actual}\n!=\n{expected}"
    )
    off = [(g, w) for g, w in zip(got, want, strict=True) if not matches_printed(g, w)]
    assert not off, f"numbers off by more than one unit in the last digit (got, printed): {off}"
