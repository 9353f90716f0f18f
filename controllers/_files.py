"""Result files of the controllers: atomic writes and the writability check.

A result that is being rewritten must never be seen half written (a host or a plot
script may read it while the demo runs, and a crash must leave the previous file), so
every file goes to a temporary name in the same directory (same file system: the
rename is atomic) and is renamed onto its path when complete. These helpers are
separate from :mod:`swimmer_fmu`'s own because this package talks to the FMU only and
never imports :mod:`swimmer_fmu`.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
import tempfile

__all__ = ["atomic_path", "atomic_write_text", "write_problem"]


@contextlib.contextmanager
def atomic_path(path):
    """A temporary path beside ``path`` to write to; renamed onto ``path`` when the
    ``with`` block ends without an error, removed in any case.

    Examples
    --------
    >>> with atomic_path("out.csv") as tmp:          # doctest: +SKIP
    ...     tmp.write_text("a,b\\n")
    """
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_text(path, text):
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_problem(out_dir):
    """Why results cannot be written into ``out_dir`` ("" if they can), found before the
    work and without creating anything: the directory, or the nearest existing folder
    above it (where it would be created), must be a directory in which a file can be
    created. It is tried for real (a temporary file, then removed): a permission bit or a
    read-only mount alone does not tell, and root passes ``os.access`` checks everywhere."""
    out = pathlib.Path(out_dir).absolute()
    if out.exists() and not out.is_dir():
        return "exists and is not a directory"
    base = out
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        return f"{base} is not a directory"
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=base)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return f"cannot write into {base} ({exc.strerror or exc})"
    return ""
