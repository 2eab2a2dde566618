"""Outputs appear whole or not at all: written to a temporary file in the same folder, then renamed.

Only regular files are ever replaced: an existing output path that is a device, FIFO, socket or folder is refused
(:func:`check_target`), before any work and again just before the rename. Commands that write several files check
every target first and write them inside :func:`all_or_nothing`, which renames the temporaries into place together
at the end (or removes them all on an error or Ctrl-C). See docs/errors.md, "Outputs".
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path
from typing import Callable, Iterable, Iterator

from thetaplan.errors import InputError

MAX_NAME_BYTES = 255  # a file name, the usual limit of Linux, macOS and Windows file systems

WRITTEN: list[Path] = []  # every file this process has put in place, in order (the interrupt message names them)
_batch: list[list[tuple[Path, Path]]] = []  # open all_or_nothing blocks: (temporary, target) pairs


def _not_regular(path: Path) -> str | None:
    """Why an existing ``path`` must not be replaced by a file, or None (missing, or a regular file)."""
    try:
        mode = path.stat().st_mode
    except (FileNotFoundError, NotADirectoryError):  # a parent that is a file: the folder check names it
        return None
    except OSError as exc:
        return f"cannot be checked: {exc.strerror or exc}"
    if stat.S_ISDIR(mode):
        return "is a directory, expected a file name"
    if not stat.S_ISREG(mode):
        return "exists and is not a regular file (a device, FIFO or socket): refusing to replace it"
    return None


def write_atomic(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` on a temporary path beside ``path``, then rename it into place (inside
    :func:`all_or_nothing`: at the end of the block). :class:`InputError` if ``path`` is not a regular file."""
    path = Path(path)
    problem = _not_regular(path)
    if problem:
        raise InputError(path, None, problem)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:40]}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o644)
    try:
        write(Path(tmp))
        if _batch:
            _batch[-1].append((Path(tmp), path))
        else:
            _put_in_place(Path(tmp), path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _put_in_place(tmp: Path, path: Path) -> None:
    problem = _not_regular(path)  # again: something may have appeared there while we worked
    if problem:
        raise InputError(path, None, problem)
    os.replace(tmp, path)
    WRITTEN.append(path)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


@contextlib.contextmanager
def all_or_nothing() -> Iterator[None]:
    """Within the block every :func:`write_atomic` only writes its temporary; at the end all are renamed into place,
    and on any exception (Ctrl-C included) all are removed, so no output of the block appears. A Ctrl-C during the
    renames is held until the last is done (:func:`thetaplan.interrupts.deferred`): all of them appear."""
    from thetaplan.interrupts import deferred

    pending: list[tuple[Path, Path]] = []
    _batch.append(pending)
    try:
        yield
        _batch.pop()
        with deferred():
            while pending:
                tmp, path = pending[0]
                _put_in_place(tmp, path)
                pending.pop(0)
    finally:
        if _batch and _batch[-1] is pending:
            _batch.pop()
        for tmp, _ in pending:
            tmp.unlink(missing_ok=True)


def _existing_folder(path: Path) -> Path:
    """The nearest folder of ``path``'s parents that exists (where the first new entry would be made)."""
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return folder


def _probe(path: Path, option: str | None) -> None:
    """Refuse ``path`` unless a file can really be created where it would go (permissions, read-only or immutable
    folders, /proc, a full inode table): a probe file is made and removed at once."""
    folder = _existing_folder(path)
    if not folder.is_dir():
        raise InputError(path, option, f"cannot be created: {folder} is not a folder", argument=True)
    try:
        fd, probe = tempfile.mkstemp(prefix=".thetaplan-probe.", dir=folder)
    except OSError as exc:
        raise InputError(path, option, f"cannot be written: {exc.strerror or exc} (in {folder})", argument=True) from None
    os.close(fd)
    os.unlink(probe)


def safe_name(text: str) -> str:
    """``text`` as one file-name part: letters, digits, ``-``, ``_`` and ``.`` kept, anything else (``/``, control
    characters, spaces) as ``_``; never ``.`` or ``..``, so a name from a file cannot leave the output folder."""
    name = "".join(c if c.isalnum() or c in "-_." else "_" for c in text)
    return "_" * len(name) if set(name) <= {"."} else name


def check_target(path: str | Path, option: str | None = "out", inputs: Iterable[Path | None] = ()) -> None:
    """Refuse, before any work is done, an output file ``path`` that cannot be written, is not a regular file if it
    exists, has too long a name, or is one of the ``inputs``. :class:`InputError` naming ``path`` and ``option``."""
    path = Path(path)
    problem = _not_regular(path)
    if problem:
        raise InputError(path, option, problem, argument=True)
    size = len(os.fsencode(path.name))
    if size > MAX_NAME_BYTES:
        raise InputError(path, option, f"the file name is {size} bytes long, at most {MAX_NAME_BYTES}", argument=True)
    if any(p is not None and p.exists() and p.resolve() == path.resolve() for p in inputs):
        raise InputError(path, option, "is also an input file: refusing to overwrite it", argument=True)
    _probe(path, option)


def check_folder(folder: str | Path, option: str | None = "out") -> Path:
    """An output folder: refuse an existing non-folder, or a place where nothing can be created."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(folder, option, "is a file, expected a folder", argument=True)
    _probe(folder / "x", option)
    return folder


def check_targets(paths: Iterable[Path], option: str | None = "out", inputs: Iterable[Path | None] = ()) -> None:
    """:func:`check_target` for every path of a multi-file output, before any of them is written."""
    inputs = list(inputs)
    for path in paths:
        check_target(path, option, inputs)
