"""Output files: atomic writes and the checks made before any work (no physics).

Every result file is written to a temporary file in its own directory and renamed
over the target, so that a reader (or a resumed sweep) sees either the previous
file or the whole new one, never half a file, whatever interrupts the writer.
The checks say, before a long run starts, why its output could not be written.
"""

from __future__ import annotations

import os
import tempfile

__all__ = ["write_problem", "output_file_problem", "output_dir_problem",
           "atomic_write_text", "atomic_write_bytes", "atomic_save"]


def _read_umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


# read once: os.umask can only be read by setting it, which is not thread-safe
_UMASK = _read_umask()


def write_problem(directory):
    """Why a file cannot be created in ``directory`` ("" if it can), found without
    creating anything that stays: the directory, or the nearest existing folder above
    it (where it would be created), must be a directory that takes a new file (tried
    for real with a temporary file, then removed). A permission bit or a read-only
    mount alone does not tell, and root passes ``os.access`` checks everywhere."""
    base = os.path.abspath(directory)
    while not os.path.exists(base):
        base = os.path.dirname(base)
    if not os.path.isdir(base):
        return f"{base!r} is a file, not a directory"
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=base)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return f"cannot write into {base!r} ({exc.strerror or exc})"
    return ""


def output_file_problem(path):
    """Why the file ``path`` cannot be written ("" if it can).

    Its directory may be missing (the caller creates it, as for an output
    directory), but then the nearest existing folder above must be a directory that
    takes a new file (:func:`write_problem`); ``path`` must not be a directory. The
    message names the path.
    """
    parent = os.path.dirname(os.path.abspath(path)) or "."
    if os.path.isdir(path):
        return f"{path!r} is a directory, expected a file name"
    problem = write_problem(parent)
    return f"{path!r}: {problem}" if problem else ""


def output_dir_problem(path):
    """Why ``path`` cannot be used as an output directory ("" if it can).

    It may be missing (it is then created, so the nearest existing folder above
    must take a new file) but must not be a file. The message names the path.
    """
    if os.path.exists(path) and not os.path.isdir(path):
        return f"{path!r} is a file, not a directory"
    problem = write_problem(path)
    return f"{path!r}: {problem}" if problem else ""


def _replace_atomically(path, fill):
    """Create a temporary file beside ``path``, ``fill(fd, tmp)`` it, rename it over ``path``.

    ``fill`` owns ``fd`` (it must close it) and leaves the data on disk. The
    temporary file is removed whatever fails, and the target keeps its old content.
    """
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=d)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)    # mkstemp makes 0600; give the usual mode
        fill(fd, tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _write_fd(fd, mode, data):
    with os.fdopen(fd, mode, **({"newline": ""} if "b" not in mode else {})) as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def atomic_write_text(path, text):
    """Write the string ``text`` to ``path`` atomically (no newline translation); returns path."""
    return _replace_atomically(path, lambda fd, tmp: _write_fd(fd, "w", text))


def atomic_write_bytes(path, data):
    """Write ``data`` (bytes) to ``path`` atomically; returns the path."""
    return _replace_atomically(path, lambda fd, tmp: _write_fd(fd, "wb", data))


def atomic_save(path, save):
    """Have ``save(tmp_path)`` write a file, then rename it over ``path``; returns the path.

    For writers that want a file name rather than data, such as
    ``Figure.savefig``: pass the format explicitly, since the temporary file's
    suffix is ``.tmp``.
    """
    def fill(fd, tmp):
        os.close(fd)
        save(tmp)
        fd2 = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd2)
        finally:
            os.close(fd2)

    return _replace_atomically(path, fill)
