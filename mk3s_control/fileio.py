"""File output helpers shared by the CLI, the report and the sweeps: atomic files and folders.

Nothing is ever half-written, and nothing a run did not write is touched:

* a file is written to a temporary sibling (``.NAME.PID.XXXX.tmp``), fsync'd
  and moved into place with :func:`os.replace`; a symlink is written through
  to its target;
* an output folder (:func:`prepare_output_folder`) is checked before any
  computation (a non-empty path, writable, no file of the same name that
  mk3s-control did not write), then its files are staged in a hidden
  folder inside it (``.mk3s-stage.PID.XXXX``), fsync'd, marked complete and
  moved into place one by one.  Every other file and subfolder in it stays.
  The folder's manifest (:data:`MARKER`, JSON) lists the files mk3s-control
  wrote there and which command wrote them.

A run killed at any moment leaves either the old or the new files; its
temporaries are cleaned by the next run into the same place (a completed
stage is moved into place, an incomplete one removed), once the process
that made them is gone.  Errors name the path as the user gave it.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mk3s_control.exceptions import ParameterError

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "MARKER",
    "OutputFolder",
    "atomic_write_bytes",
    "atomic_write_chunks",
    "atomic_write_text",
    "check_writable",
    "clean_stale_temporaries",
    "csv_blocks",
    "csv_text",
    "folder_lock",
    "json_value",
    "pid_alive",
    "prepare_output_folder",
    "read_manifest",
    "record_output",
]

#: Fault injection for the tests: ``MK3S_CONTROL_KILL_AT=<point>`` kills this process with
#: SIGKILL at that point of a write (``file-written``, ``file-replaced``, ``stage-written``,
#: ``stage-marked``, ``first-moved``, ``committed``), as a crash or kill -9 there would;
#: ``<point>:TERM`` or ``<point>:INT`` sends it that signal instead (and goes on).
_KILL_AT = "MK3S_CONTROL_KILL_AT"


def _fault_point(name: str) -> None:
    where = os.environ.get(_KILL_AT)
    if where is None or where.split(":")[0] != name:
        return
    import signal  # pragma: no cover - the fault injection of the tests

    how = where.partition(":")[2]
    os.kill(
        os.getpid(), getattr(signal, f"SIG{how}") if how in ("TERM", "INT") else signal.SIGKILL
    )


#: Manifest of an output folder: which files mk3s-control wrote there (JSON).
MARKER = ".mk3s-control-output"
_STAGE = ".mk3s-stage."
_COMMIT = "COMMIT"


def pid_alive(pid: int) -> bool:
    """Return whether a process with this id exists (on this machine).

    Parameters
    ----------
    pid : int
        Process id.

    Returns
    -------
    bool
    """
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, owned by someone else
        return True
    except OSError:  # pragma: no cover - e.g. not supported
        return True
    return True


@contextmanager
def folder_lock(
    folder: str | os.PathLike[str], *, name: str = ".mk3s-lock", what: str = "output directory"
) -> Iterator[Path]:
    """Hold an exclusive lock on ``folder`` (a lock file with the holder's pid) while inside.

    Parameters
    ----------
    folder : str or os.PathLike
        An existing folder.
    name : str, keyword-only
        The lock file's name in it.  It stays after the run; a lock whose
        holder is gone (kill -9, a crash) is stale and taken over.
    what : str, keyword-only
        What the folder is, for the message.

    Yields
    ------
    pathlib.Path
        The lock file.

    Raises
    ------
    ParameterError
        At once, if a running process holds the lock (its pid named).
    """
    path = Path(folder) / name
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666 & ~_umask())
    try:
        if not _try_lock(fd):
            try:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            except OSError:  # pragma: no cover
                holder = "?"
            raise ParameterError(
                f"{what} {str(folder)!r} is in use by process {holder} (lock file {name}); "
                "wait for it to finish or use another -o DIR"
            )
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        os.fsync(fd)
        yield path
    finally:
        os.close(fd)  # releases the lock


def _try_lock(fd: int) -> bool:
    """Take an exclusive lock on ``fd`` without waiting (flock; elsewhere a pid check)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not on POSIX: the pid in the file decides
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        return not (text.isdigit() and int(text) != os.getpid() and pid_alive(int(text)))
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    return True


def _real(path: Path) -> Path:
    """Resolve symlinks (a missing path stays as it is, made absolute)."""
    return Path(os.path.realpath(path))


def _owner_pid(name: str, prefix: str) -> int | None:
    """Return the pid embedded as ``PREFIX<pid>.`` in a temporary's name, else None."""
    if not name.startswith(prefix):
        return None
    head = name[len(prefix) :].split(".", 1)[0]
    return int(head) if head.isdigit() else None


def clean_stale_temporaries(folder: str | os.PathLike[str], name: str) -> int:
    """Remove the temporaries of ``folder/name`` left by processes that are gone.

    Parameters
    ----------
    folder : str or os.PathLike
        The folder of the file.
    name : str
        The file's name; its temporaries are ``.NAME.PID.XXXX.tmp``, and
        the folders ``.NAME.XXXX.tmp`` / ``.NAME.XXXX.old`` of earlier
        versions (removed only when they hold :data:`MARKER`).

    Returns
    -------
    int
        Temporaries removed.
    """
    folder = Path(folder)
    removed = 0
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    prefix = f".{name}."
    for e in entries:
        if not e.name.startswith(prefix):
            continue
        pid = _owner_pid(e.name, prefix)
        try:
            if pid is not None and e.name.endswith(".tmp") and e.is_file(follow_symlinks=False):
                if not pid_alive(pid):
                    os.unlink(e.path)
                    removed += 1
            elif (
                e.name.endswith((".tmp", ".old"))
                and e.is_dir(follow_symlinks=False)
                and (
                    os.path.exists(os.path.join(e.path, MARKER))
                    or os.path.exists(os.path.join(e.path, "prev", MARKER))
                )
            ):  # the whole-folder swap of earlier versions
                shutil.rmtree(e.path, ignore_errors=True)
                removed += 1
        except OSError:
            continue
    return removed


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; see :func:`atomic_write_bytes`.

    Parameters
    ----------
    path : str or os.PathLike
        The file; a symlink is written through to its target.
    text : str
        The contents.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_chunks(path: str | os.PathLike[str], chunks: Iterable[str]) -> Path:
    """Write text given in chunks (UTF-8) to ``path`` atomically (:func:`atomic_write_bytes`).

    Parameters
    ----------
    path : str or os.PathLike
        The file; a symlink is written through to its target.
    chunks : iterable of str
        The contents, in order (e.g. :func:`csv_blocks`): never held whole.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return atomic_write_bytes(path, (c.encode("utf-8") for c in chunks))


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes | Iterable[bytes]) -> Path:
    """Write ``data`` to ``path`` atomically (temporary sibling, fsync, rename).

    Parameters
    ----------
    path : str or os.PathLike
        The file.  A symlink is written through: its target is replaced and
        the link stays.  Stale temporaries of this file from killed runs are
        removed first.
    data : bytes or iterable of bytes
        The contents (or its chunks, in order).

    Returns
    -------
    pathlib.Path
        ``path`` as given.

    Raises
    ------
    ParameterError
        If the folder does not exist or the path is a directory.
    """
    given = Path(path)
    if str(path) == "":
        raise ParameterError("output file must be a non-empty path, got ''")
    target = _real(given)
    folder = target.parent
    if not folder.is_dir():
        raise ParameterError(f"directory does not exist: {str(given.parent)!r}")
    if target.is_dir():
        raise ParameterError(f"output path is a directory, not a file: {str(given)!r}")
    clean_stale_temporaries(folder, target.name)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            for chunk in (data,) if isinstance(data, bytes | bytearray) else data:
                fh.write(chunk)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp makes the file private (0600); give it the mode a plain open() would
        os.chmod(tmp, 0o666 & ~_umask())
        _fault_point("file-written")
        os.replace(tmp, target)
        _fsync_dir(folder)
        _fault_point("file-replaced")
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return given


def _fsync_dir(folder) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. not supported
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def csv_text(
    header: Sequence[str],
    columns: Sequence[Sequence[float] | np.ndarray],
    *,
    text_columns: Sequence[Sequence[str] | np.ndarray] = (),
) -> str:
    """Render numeric columns (and trailing text columns) as CSV, 17 significant digits.

    Parameters
    ----------
    header : sequence of str
        Column names (numeric columns first).
    columns : sequence of (ndarray or sequence of float)
        The numeric columns, each of length n.
    text_columns : sequence of (ndarray or sequence of str), keyword-only
        Text columns written after the numeric ones.

    Returns
    -------
    str
        The CSV text, one line per row, ending in a newline: the blocks of
        :func:`csv_blocks` joined.
    """
    return "".join(csv_blocks(header, columns, text_columns=text_columns))


def csv_blocks(
    header: Sequence[str],
    columns: Sequence[Sequence[float] | np.ndarray],
    *,
    text_columns: Sequence[Sequence[str] | np.ndarray] = (),
) -> Iterator[str]:
    """Yield the text of :func:`csv_text` a block of rows at a time (to write a long table).

    Parameters
    ----------
    header : sequence of str
        Column names (numeric columns first).
    columns : sequence of (ndarray or sequence of float)
        The numeric columns, each of length n.
    text_columns : sequence of (ndarray or sequence of str), keyword-only
        Text columns written after the numeric ones.

    Yields
    ------
    str
        The header line, then lines of up to 32768 rows, each ending in a
        newline; numbers with 17 significant digits (``f"{x:.17g}"``), text
        as ``str``.
    """
    import numpy as np

    n = len(columns[0]) if columns else len(text_columns[0])
    if any(len(c) < n for c in (*columns, *text_columns)):
        raise IndexError("a column is shorter than the first")
    numbers = [np.asarray(c, dtype=float) for c in columns]
    # "%.17g" % x is f"{x:.17g}"; rows are formatted a block at a time from Python floats
    fmt = ",".join(["%.17g"] * len(numbers) + ["%s"] * len(text_columns))
    yield ",".join(header) + "\n"
    for lo in range(0, n, _CSV_BLOCK):
        hi = min(n, lo + _CSV_BLOCK)
        block = [c[lo:hi].tolist() for c in numbers]
        block += [[str(x) for x in c[lo:hi]] for c in text_columns]
        yield "\n".join([fmt % row for row in zip(*block, strict=True)]) + "\n"


#: Rows :func:`csv_blocks` formats at once.
_CSV_BLOCK = 1 << 15


def check_writable(path: str | os.PathLike[str], *, what: str = "output directory") -> Path:
    """Check, before any computation, that a directory can be created or written at ``path``.

    Parameters
    ----------
    path : str or os.PathLike
        The directory as the user gave it (may be missing, or a symlink).
    what : str
        What it is, for messages.

    Returns
    -------
    pathlib.Path
        The directory with symlinks resolved.

    Raises
    ------
    ParameterError
        For an empty path, a path that is a file, or a destination that
        cannot be written (read-only, no permission); the message names
        ``path`` as given.
    """
    if str(path).strip() == "":
        raise ParameterError(f"{what} must be a non-empty path, got {str(path)!r}")
    given = Path(path)
    target = _real(given)
    if target.exists() and not target.is_dir():
        raise ParameterError(f"{what} exists and is not a directory: {str(given)!r}")
    probe = target
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ParameterError(f"cannot create {what} {str(given)!r}: {str(probe)!r} is a file")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f"{_STAGE}probe.{os.getpid()}.", dir=probe)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise ParameterError(
            f"cannot write {what} {str(given)!r}: {exc.strerror or exc}"
        ) from None
    return target


def read_manifest(folder: str | os.PathLike[str]) -> dict | None:
    """Return which command wrote each file of a folder, from its manifest (:data:`MARKER`).

    Parameters
    ----------
    folder : str or os.PathLike
        The folder.

    Returns
    -------
    dict or None
        ``{file name: command}``; None without a manifest; ``{}`` for the
        plain-text marker of earlier versions (the whole folder was written
        by mk3s-control).
    """
    f = Path(folder) / MARKER
    if not f.is_file():
        return None
    try:
        data = json.loads(f.read_text(encoding="utf-8"))
        files = data["files"]
        return {str(k): str(v) for k, v in files.items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}  # the plain-text marker of earlier versions: the whole folder was ours


@contextmanager
def _manifest_lock(folder: Path) -> Iterator[None]:
    """Hold an exclusive flock on the folder itself while its manifest is read and rewritten."""
    try:
        import fcntl

        fd = os.open(folder, os.O_RDONLY)
    except (ImportError, OSError):  # pragma: no cover - not POSIX: unlocked, as before
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)  # short: a read and an atomic rewrite
        yield
    finally:
        os.close(fd)


def record_output(folder: str | os.PathLike[str], name: str, command: str) -> None:
    """Record in a folder's manifest that ``command`` wrote its file ``name``.

    Parameters
    ----------
    folder : str or os.PathLike
        The folder of the file (existing).
    name : str
        The file's name in it.
    command : str
        The command that wrote it, e.g. ``"export"``.
    """
    folder = Path(folder)
    with _manifest_lock(folder):
        manifest = read_manifest(folder)
        if manifest == {}:  # an old-style marker: the whole folder is ours already
            return
        files = dict(manifest or {})
        files[name] = command
        _write_manifest(folder, files)


def _write_manifest(folder: Path, files: dict) -> None:
    body = {"written_by": "mk3s-control", "files": dict(sorted(files.items()))}
    atomic_write_text(folder / MARKER, json.dumps(body, indent=2) + "\n")


def _recover_stages(folder: Path) -> None:
    """Finish (complete) or remove (incomplete) the stages of runs that are gone."""
    try:
        entries = [e for e in os.scandir(folder) if e.name.startswith(_STAGE)]
    except OSError:
        return
    for e in entries:
        pid = _owner_pid(e.name, _STAGE)
        if pid is not None and pid_alive(pid):
            continue  # a run in progress
        stage = Path(e.path)
        if e.is_dir(follow_symlinks=False) and (stage / _COMMIT).is_file():
            try:
                _commit(folder, stage)
            except (OSError, ValueError):
                pass
        if e.is_dir(follow_symlinks=False):
            shutil.rmtree(stage, ignore_errors=True)
        else:
            try:
                os.unlink(stage)
            except OSError:
                pass


def _commit(folder: Path, stage: Path) -> None:
    """Move a completed stage's files into ``folder`` and update the manifest."""
    plan = json.loads((stage / _COMMIT).read_text(encoding="utf-8"))
    with _manifest_lock(folder):
        manifest = read_manifest(folder) or {}
        for name in plan["remove"]:
            manifest.pop(name, None)
        manifest.update(plan["files"])
        _write_manifest(folder, manifest)  # before the moves: a file in place is always listed
    for name in plan["files"]:
        src = stage / name
        if not src.exists():
            continue  # moved already (a commit interrupted and finished by a later run)
        dst = folder / name
        if dst.is_symlink():
            atomic_write_bytes(dst, src.read_bytes())  # written through to the link's target
            src.unlink()
        else:
            os.replace(src, dst)
        _fault_point("first-moved")
    for name in plan["remove"]:
        dst = folder / name
        if dst.is_file() or dst.is_symlink():
            dst.unlink()
    _fsync_dir(folder)
    shutil.rmtree(stage, ignore_errors=True)
    _fault_point("committed")


def _named(exc: OSError, path: Path) -> OSError:
    """Return the same error, naming the user's output folder, not an internal temporary."""
    return OSError(exc.errno, f"{exc.strerror or exc} (writing into {str(path)!r})")


@dataclass(frozen=True)
class OutputFolder:
    """An output folder checked by :func:`prepare_output_folder`, ready to be written.

    Attributes
    ----------
    path : pathlib.Path
        The folder as the user gave it (for messages).
    target : pathlib.Path
        The folder written, symlinks resolved.
    files : tuple of str
        Names of the files this run writes.
    remove : tuple of str
        Earlier outputs of mk3s-control this run removes (with ``force``).
    command : str
        The command that writes (recorded in the manifest).
    """

    path: Path
    target: Path
    files: tuple
    remove: tuple
    command: str

    @contextmanager
    def write(self) -> Iterator[Path]:
        """Yield a staging folder; write the run's files into it by name.

        On success the staged files replace their namesakes in the output
        folder (nothing else there changes); on an exception nothing in
        the output folder changes and the stage is removed.

        Yields
        ------
        pathlib.Path
            The staging folder.
        """
        try:
            self.target.mkdir(parents=True, exist_ok=True)
            stage = Path(tempfile.mkdtemp(prefix=f"{_STAGE}{os.getpid()}.", dir=self.target))
        except OSError as exc:
            raise _named(exc, self.path) from None
        try:
            yield stage
            missing = [f for f in self.files if not (stage / f).is_file()]
            if missing:
                raise ParameterError(f"internal: the run did not write {', '.join(missing)}")
            for f in self.files:
                p = stage / f
                os.chmod(p, 0o666 & ~_umask())
                with open(p, "rb") as fh:
                    os.fsync(fh.fileno())
            plan = {"files": dict.fromkeys(self.files, self.command), "remove": list(self.remove)}
            _fault_point("stage-written")
            (stage / _COMMIT).write_text(json.dumps(plan), encoding="utf-8")
            _fsync_dir(stage)
            _fault_point("stage-marked")
            _commit(self.target, stage)
        except OSError as exc:  # e.g. a full disk: name the user's folder, not the stage
            raise _named(exc, self.path) from None
        finally:
            if stage.exists():
                shutil.rmtree(stage, ignore_errors=True)


def prepare_output_folder(
    path: str | os.PathLike[str],
    files: Sequence[str],
    *,
    command: str,
    force: bool = False,
    invalidates: Sequence[str] = (),
) -> OutputFolder:
    """Check an output folder before any computation and clean what killed runs left there.

    Parameters
    ----------
    path : str or os.PathLike
        The folder (may be missing, ``"."``, or a symlink to a folder).
    files : sequence of str
        The files this run will write into it.
    command : str
        The command writing them, e.g. ``"plan"`` (recorded in the manifest).
    force : bool, keyword-only
        Replace files of those names that mk3s-control did not write, and
        remove the earlier outputs in ``invalidates``.
    invalidates : sequence of str, keyword-only
        Earlier outputs of mk3s-control that this run's files make
        inconsistent (``plan`` after ``simulate``: the old response and
        metrics): refused unless ``force``, which removes them.

    Returns
    -------
    OutputFolder
        Write with ``with folder.write() as stage: ...``.

    Raises
    ------
    ParameterError
        For an empty path, a path that is a file, an unwritable
        destination, a file of the same name not written by mk3s-control,
        or earlier outputs this run would leave inconsistent (without
        ``force``); the message names ``path`` as given.
    """
    given = Path(path)
    target = check_writable(path)
    files = tuple(files)
    remove: tuple = ()
    if target.is_dir():
        _recover_stages(target)
        for f in (*files, MARKER):
            clean_stale_temporaries(target, f)
        clean_stale_temporaries(target.parent, target.name)
        dirs = [f for f in files if (target / f).is_dir()]
        if dirs:
            raise ParameterError(
                f"output directory {str(given)!r} holds a folder named {dirs[0]}, where this "
                f"{command} writes a file; rename it or use another -o DIR"
            )
        manifest = read_manifest(target)
        ours = set(files) | set(invalidates) if manifest == {} else set(manifest or ())
        foreign = [
            f
            for f in files
            if ((target / f).exists() or (target / f).is_symlink()) and f not in ours
        ]
        if foreign and not force:
            raise ParameterError(
                f"output directory {str(given)!r} holds {', '.join(foreign)} not written by "
                "mk3s-control; use --force to replace it (other files are never touched)"
            )
        stale = tuple(f for f in invalidates if f in ours and (target / f).exists())
        if stale and not force:
            raise ParameterError(
                f"output directory {str(given)!r} holds {', '.join(stale)} of an earlier run "
                f"that a new {command} would leave inconsistent with its "
                f"{', '.join(files)}; use another -o DIR, or --force to remove them"
            )
        remove = stale
    return OutputFolder(given, target, files, remove, command)


def json_value(value: Any) -> Any:
    """Convert a value to JSON-ready Python types.

    Parameters
    ----------
    value : object
        Numbers (numpy or Python), strings, tuples, lists, dicts of them.

    Returns
    -------
    object
        Lists for tuples, Python scalars for numpy ones, ``None`` for a
        non-finite float, ``{"real": ..., "imag": ...}`` for a complex number.
    """
    import numpy as np

    if isinstance(value, complex):
        return {"real": value.real, "imag": value.imag}
    if isinstance(value, (tuple, list)):
        return [json_value(v) for v in value]
    if isinstance(value, dict):
        return {k: json_value(v) for k, v in value.items()}
    if isinstance(value, (float, np.floating)) and not np.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return value.item()
    return value
