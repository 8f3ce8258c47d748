"""Command-line arguments the benchmarks share: a count (or counts) that argparse checks.

Each benchmark takes one positional count (``nargs="?"``) or several
(``many=True``, ``nargs="*"``) and perhaps a few on/off flags; ``--help``
shows the script's first docstring line, and a count out of its range is
one line on stderr and exit 2 (argparse's ``error``), not a traceback.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence


def parse_counts(
    doc: str,
    name: str,
    default: int | list[int],
    help: str,
    *,
    minimum: int,
    maximum: int | None = None,
    many: bool = False,
    flags: Sequence[tuple[str, str]] = (),
    argv: Sequence[str] | None = None,
) -> argparse.Namespace:
    """Parse ``argv`` (default ``sys.argv[1:]``): the count ``name`` and the ``flags``.

    Parameters
    ----------
    doc : str
        The script's docstring (its first line is the description).
    name : str
        The positional argument's name (also its attribute on the result).
    default : int or list of int
        Its value when it is not given.
    help : str
        Its help text.
    minimum, maximum : int
        The range every count must lie in (``maximum`` None: no upper bound).
    many : bool, default False
        Several counts (``nargs="*"``) rather than at most one.
    flags : sequence of (str, str)
        On/off options, ``(flag, help)`` each (``store_true``).
    argv : sequence of str, optional
        The arguments; default the command line's.

    Returns
    -------
    argparse.Namespace
    """
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument(name, nargs="*" if many else "?", type=int, default=default, help=help)
    for flag, text in flags:
        parser.add_argument(flag, action="store_true", help=text)
    args = parser.parse_args(argv)
    value = getattr(args, name)
    each = "each " if many else ""
    for n in value if many else [value]:
        if n < minimum:
            parser.error(f"{name}: {each}must be at least {minimum}, got {n}")
        if maximum is not None and n > maximum:
            parser.error(f"{name}: {each}must be at most {maximum}, got {n}")
    return args
