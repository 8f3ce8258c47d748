"""File output helpers shared by the CLI, the report and the sweeps: atomic files and folders.

Nothing is ever half-written: a file is written to a temporary name in its
destination folder and moved into place with :func:`os.replace`; an output
directory is filled in a temporary sibling folder and swapped in whole, so
old and new files never mix.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .exceptions import ParameterError

__all__: list[str] = []

#: File that marks a directory as written by mk3s-control.
MARKER = ".mk3s-control-output"


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (temp file in the same folder + rename)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder + rename)."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ParameterError(f"directory does not exist: {str(folder)!r}")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp makes the file private (0600); give it the mode a plain open() would
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def csv_text(header, columns, *, text_columns=()) -> str:
    """Render numeric columns (and trailing text columns) as CSV, 17 significant digits."""
    rows = [",".join(header)]
    n = len(columns[0]) if columns else len(text_columns[0])
    for i in range(n):
        cells = [f"{float(c[i]):.17g}" for c in columns] + [str(c[i]) for c in text_columns]
        rows.append(",".join(cells))
    return "\n".join(rows) + "\n"


@contextmanager
def output_directory(path, *, overwrite: bool = False):
    """Yield a fresh temporary folder; on success it replaces ``path`` as a whole.

    ``path`` may be missing, empty, or a previous output of mk3s-control
    (it holds :data:`MARKER`); any other non-empty directory is refused
    unless ``overwrite``.  On an exception nothing at ``path`` changes.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ParameterError(f"output path exists and is not a directory: {str(path)!r}")
    if path.is_dir() and any(path.iterdir()) and not (path / MARKER).exists() and not overwrite:
        raise ParameterError(
            f"output directory {str(path)!r} is not empty and was not written by mk3s-control "
            "(use --overwrite to replace it)"
        )
    parent = path.resolve().parent
    if not parent.is_dir():
        raise ParameterError(f"parent directory does not exist: {str(parent)!r}")
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent))
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it private; the output is not
    try:
        (tmp / MARKER).write_text("written by mk3s-control\n", encoding="utf-8")
        yield tmp
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=parent))
            os.replace(path, old / "prev")
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
