"""Output-file helpers shared by the command line and the sweep engine (no physics)."""

from __future__ import annotations

import os
import tempfile

__all__ = ["write_problem"]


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
        return f"{base!r} is not a directory"
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=base)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return f"cannot write into {base!r} ({exc.strerror or exc})"
    return ""
