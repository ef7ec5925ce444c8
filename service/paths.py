"""Paths that enter from the command line or the environment: made absolute once, where they
enter, and checked for writing before any work starts.

Nothing downstream re-joins them after a ``chdir`` (the solver child changes into its work
directory), so a relative ``--data``, ``--out``, ``--json`` or ``FRDE_DATA`` means the same
place everywhere.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def absolute(path: str | os.PathLike) -> Path:
    """``path`` made absolute against the current directory (``~`` expanded), not resolved
    through symlinks."""
    return Path(os.path.abspath(Path(path).expanduser()))


def writable_dir(path: str | os.PathLike, what: str, shown: str | None = None) -> Path:
    """Create the directory ``path`` (and its parents) and prove that a file can be written in
    it. Returns it absolute; raises ValueError naming ``what`` (e.g. ``--out``) and the path as
    the user gave it (``shown``, default ``path``) otherwise."""
    folder = absolute(path)
    shown = str(path) if shown is None else shown
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".frde-write-test.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(f"{what} {shown}: cannot write there ({exc.strerror or exc})") from None
    return folder


def writable_file(path: str | os.PathLike, what: str) -> Path:
    """An output file: absolute, its directory created and writable, not a directory itself."""
    target = absolute(path)
    if target.is_dir():
        raise ValueError(f"{what} {path}: is a directory, not a file name")
    writable_dir(target.parent, what, shown=str(path))
    if target.exists() and not os.access(target, os.W_OK):
        raise ValueError(f"{what} {path}: the file exists and cannot be overwritten")
    return target
