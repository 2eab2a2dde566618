"""Outputs appear whole or not at all: written to a temporary file in the same folder, then renamed."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable


def write_atomic(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` on a temporary path beside ``path``, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o644)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def check_writable(path: str | Path, option: str = "--out", inputs: tuple[Path | None, ...] = ()) -> None:
    """Refuse, before any work is done, an output ``path`` that cannot be written or would overwrite an input.

    Raises :class:`~thetaplan.errors.InputError` naming ``path`` and the ``option`` that gave it.
    """
    from thetaplan.errors import InputError

    path = Path(path)
    if path.is_dir():
        raise InputError(path, option, "is a directory, expected a file name")
    if any(p is not None and p.exists() and p.resolve() == path.resolve() for p in inputs):
        raise InputError(path, option, "is also an input file: refusing to overwrite it")
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(path, option, f"cannot be created: {folder} is not a folder")
    if not os.access(folder, os.W_OK):
        raise InputError(path, option, f"cannot be written: no permission to write into {folder}")
