"""The output rule of every command: nothing overwritten, special files written into, ``-``.

Every command that writes checks its outputs here, before any work:

* an output that is one of the command's inputs (the same file, through
  links and ``..``) is refused;
* an existing file that another command wrote (the folder's manifest,
  :data:`~mk3s_control.fileio.MARKER`; a PDF whose creator is
  mk3s_control is ``report``'s) is refused, and so is an existing file that
  mk3s-control did not write (the user's);
* ``-`` is standard output wherever a single file is written (the
  command's status line then goes to stderr);
* a FIFO or a character device (``/dev/null``, a terminal) is written into,
  never replaced; a socket, a block device or another special file is
  refused;
* the folder must exist and be writable.

``--force`` lifts the first two (a file that is not a regular file is never
replaced, whatever the flag).  A refusal is one
:class:`~mk3s_control.exceptions.ParameterError` line naming the file and
the command that wrote it (the CLI: exit status 2).  A file written here is
recorded in its folder's manifest as the command's, so the next command
knows who wrote it; the manifest is updated under an exclusive ``flock`` of
the folder (the standard library's :mod:`fcntl`: no lock file and no
dependency).  Output folders (``plan``, ``simulate``, ``learn``) go through
:func:`prepare_folder`, which adds the same rule to
:func:`~mk3s_control.fileio.prepare_output_folder`.
"""

from __future__ import annotations

import os
import stat
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from mk3s_control.exceptions import ParameterError
from mk3s_control.fileio import (
    OutputFolder,
    atomic_write_bytes,
    check_writable,
    prepare_output_folder,
    read_manifest,
    record_output,
)

__all__ = [
    "STDOUT",
    "OutputFile",
    "check_folder_inputs",
    "prepare_file",
    "prepare_folder",
    "written_by",
]

#: The output name that means standard output.
STDOUT = "-"

#: Commands whose outputs of the same names are one another's (a simulate replaces a plan).
_FAMILIES = (frozenset({"plan", "simulate"}),)

_PathList = Sequence["str | os.PathLike[str] | None"]


def _compatible(writer: str, command: str) -> bool:
    return writer == command or any({writer, command} <= f for f in _FAMILIES)


def _same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def written_by(path: str | os.PathLike[str]) -> str | None:
    """Return the command that wrote a file, or None for a file mk3s-control did not write.

    Parameters
    ----------
    path : str or os.PathLike
        An existing file (a symlink is followed).

    Returns
    -------
    str or None
        The command its folder's manifest names; ``"report"`` for a PDF
        whose creator is mk3s_control (written before the manifest
        recorded single files); ``"mk3s-control"`` in a folder of the
        marker of earlier versions; None otherwise.
    """
    real = Path(os.path.realpath(path))
    manifest = read_manifest(real.parent)
    if manifest == {}:
        return "mk3s-control"
    if manifest and real.name in manifest:
        return manifest[real.name]
    try:
        with open(real, "rb") as fh:
            head = fh.read(5)
            if head == b"%PDF-":
                fh.seek(max(0, real.stat().st_size - 65536))
                if b"/Creator (mk3s_control)" in fh.read():
                    return "report"
    except OSError:
        pass
    return None


@dataclass(frozen=True)
class OutputFile:
    """A single output file checked by :func:`prepare_file`, ready to be written.

    Attributes
    ----------
    path : pathlib.Path
        The path as the user gave it (``-`` for standard output).
    kind : str
        ``"stdout"``, ``"stream"`` (a FIFO or character device, written
        into) or ``"file"`` (written atomically, recorded in the manifest).
    command : str
        The command that writes it.
    """

    path: Path
    kind: str
    command: str

    @property
    def streams(self) -> bool:
        """bool: Whether the output is standard output (status lines go to stderr)."""
        return self.kind == "stdout"

    @property
    def status(self) -> TextIO:
        """file: Where the command's status line goes (stderr when the output is stdout)."""
        return sys.stderr if self.streams else sys.stdout

    def name(self) -> str:
        """Return the output's name for messages.

        Returns
        -------
        str
            ``"standard output"`` or the path as given.
        """
        return "standard output" if self.streams else str(self.path)

    def write_bytes(self, data: bytes) -> str:
        """Write the output: stream it, or replace the file atomically and record it.

        Parameters
        ----------
        data : bytes
            The contents.

        Returns
        -------
        str
            :meth:`name`.
        """
        if self.kind == "stdout":
            sys.stdout.flush()
            sys.stdout.buffer.write(data)
            sys.stdout.flush()
        elif self.kind == "stream":
            fd = os.open(self.path, os.O_WRONLY)  # no O_CREAT, no O_TRUNC: into the node
            try:
                view = memoryview(data)
                while view:
                    view = view[os.write(fd, view) :]
            finally:
                os.close(fd)
        else:
            real = Path(os.path.realpath(self.path))
            real.parent.mkdir(parents=True, exist_ok=True)
            # listed before it is in place, as a folder's files are: a file there is listed
            record_output(real.parent, real.name, self.command)
            atomic_write_bytes(self.path, data)
        return self.name()

    def write_text(self, text: str) -> str:
        """Write text (UTF-8); see :meth:`write_bytes`.

        Parameters
        ----------
        text : str
            The contents.

        Returns
        -------
        str
            :meth:`name`.
        """
        return self.write_bytes(text.encode("utf-8"))


def _refuse_input(given: str, inputs: _PathList, command: str, force: bool) -> None:
    for src in inputs:
        if src is not None and not force and _same_file(given, src):
            raise ParameterError(
                f"{command}: output {given!r} is its input {str(src)!r}; choose another "
                "output, or --force to replace it"
            )


def prepare_file(
    path: str | os.PathLike[str],
    *,
    command: str,
    inputs: _PathList = (),
    force: bool = False,
    create_folder: bool = False,
) -> OutputFile:
    """Check a command's single output file before any work (the rules of the module).

    Parameters
    ----------
    path : str or os.PathLike
        The output as given; ``"-"`` is standard output.
    command : str, keyword-only
        The command writing it, e.g. ``"export"``.
    inputs : sequence of path, keyword-only
        The files the command reads (None entries are skipped).
    force : bool, keyword-only
        Replace an input or a file not written by this command.
    create_folder : bool, keyword-only
        Allow a missing folder (created when the file is written) if it
        can be created.

    Returns
    -------
    OutputFile
        Write it with :meth:`OutputFile.write_bytes`.

    Raises
    ------
    ParameterError
        For an empty path, a folder, a missing or unwritable folder, a
        special file that cannot be written into, an input or another's
        file without ``force``; one line naming the file.
    """
    given = str(path)
    if given == STDOUT:
        return OutputFile(Path(STDOUT), "stdout", command)
    if given.strip() == "":
        raise ParameterError(f"{command}: output file must be a non-empty path, got {given!r}")
    try:
        st = os.stat(given)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise ParameterError(f"{command}: cannot use output {given!r}: {exc.strerror}") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise ParameterError(f"{command}: output {given!r} is a directory, not a file")
        if stat.S_ISFIFO(st.st_mode) or stat.S_ISCHR(st.st_mode):
            _refuse_input(given, inputs, command, False)
            if not os.access(given, os.W_OK):
                raise ParameterError(f"{command}: cannot write into {given!r}: permission denied")
            return OutputFile(Path(given), "stream", command)
        if not stat.S_ISREG(st.st_mode):
            raise ParameterError(
                f"{command}: output {given!r} is a special file (socket or block device); it "
                "is never replaced: choose a regular file"
            )
        _refuse_input(given, inputs, command, force)
        by = written_by(given)
        if not force and by is None:
            raise ParameterError(
                f"{command}: output {given!r} exists and was not written by mk3s-control; "
                "choose another output, or --force to replace it"
            )
        if not force and by is not None and by != "mk3s-control" and not _compatible(by, command):
            raise ParameterError(
                f"{command}: output {given!r} was written by {by}; choose another output, "
                "or --force to replace it"
            )
    parent = Path(given).parent
    folder = parent if str(parent) else Path(".")
    if not create_folder and not folder.is_dir():
        raise ParameterError(f"{command}: output directory does not exist: {str(folder)!r}")
    check_writable(folder, what=f"{command} output folder")
    return OutputFile(Path(given), "file", command)


def check_folder_inputs(
    path: str | os.PathLike[str],
    files: Sequence[str],
    *,
    command: str,
    inputs: _PathList = (),
    force: bool = False,
) -> None:
    """Refuse a folder command's output that is one of its inputs, or ``-`` (before any work).

    For the commands with their own folder logic (``sweep``); the others use
    :func:`prepare_folder`, which does this too.

    Parameters
    ----------
    path : str or os.PathLike
        The output folder.
    files : sequence of str
        The files the command writes into it.
    command : str, keyword-only
        The command.
    inputs : sequence of path, keyword-only
        The files it reads (None entries are skipped).
    force : bool, keyword-only
        Allow an input to be replaced.

    Raises
    ------
    ParameterError
        For ``-`` or an input among the outputs (without ``force``).
    """
    if str(path) == STDOUT:
        raise ParameterError(f"{command} writes a folder of files; -o - (standard output) is one")
    if not force:
        for f in files:
            _refuse_input(str(Path(path) / f), inputs, command, False)


def prepare_folder(
    path: str | os.PathLike[str],
    files: Sequence[str],
    *,
    command: str,
    inputs: _PathList = (),
    force: bool = False,
    invalidates: Sequence[str] = (),
) -> OutputFolder:
    """Check an output folder before any work, with the rule of the module.

    :func:`~mk3s_control.fileio.prepare_output_folder`'s checks, and no
    input and no other command's file replaced without ``force``.

    Parameters
    ----------
    path : str or os.PathLike
        The folder (may be missing).
    files : sequence of str
        The files the command writes into it.
    command : str, keyword-only
        The command, e.g. ``"learn"``.
    inputs : sequence of path, keyword-only
        The files the command reads (None entries are skipped).
    force : bool, keyword-only
        Replace them anyway (and what ``prepare_output_folder`` replaces).
    invalidates : sequence of str, keyword-only
        See :func:`~mk3s_control.fileio.prepare_output_folder`.

    Returns
    -------
    OutputFolder
        Write with ``with folder.write() as stage: ...``.

    Raises
    ------
    ParameterError
        One line naming the file and, for another command's, that command.
    """
    check_folder_inputs(path, files, command=command, inputs=inputs, force=force)
    target = Path(os.path.realpath(path)) if str(path).strip() else None
    if target is not None and target.is_dir() and not force:
        manifest = read_manifest(target) or {}
        for f in files:
            by = manifest.get(f)
            if by is not None and not _compatible(by, command) and (target / f).exists():
                raise ParameterError(
                    f"{command}: output {str(Path(path) / f)!r} was written by {by}; use "
                    "another -o DIR, or --force to replace it"
                )
    return prepare_output_folder(
        path, files, command=command, force=force, invalidates=invalidates
    )
