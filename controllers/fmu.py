"""Finding and (re)building the ChiralSwimmer FMU, as a user of ``build_fmu.py`` would.

The FMU is rebuilt with ``python build_fmu.py --out PATH`` (run from the
repository root, in a subprocess: this package never imports ``swimmer_fmu``)
when it is missing or older than any file it is built from
(``swimmer_fmu/**/*.py`` and ``build_fmu.py``).
"""

from __future__ import annotations

import pathlib
import subprocess
import sys

__all__ = ["REPO_ROOT", "DEFAULT_FMU", "fmu_sources", "needs_build", "ensure_fmu",
           "FMUBuildError"]

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
DEFAULT_FMU = REPO_ROOT / "dist" / "ChiralSwimmer.fmu"


class FMUBuildError(RuntimeError):
    """``build_fmu.py`` is missing or failed (its output is in the message)."""


def fmu_sources(root=REPO_ROOT):
    """Files the FMU is built from: ``build_fmu.py`` and ``swimmer_fmu/**/*.py``."""
    root = pathlib.Path(root)
    files = sorted((root / "swimmer_fmu").rglob("*.py"))
    builder = root / "build_fmu.py"
    if builder.exists():
        files.append(builder)
    return files


def needs_build(fmu, root=REPO_ROOT):
    """True when ``fmu`` is missing or older than one of its sources."""
    fmu = pathlib.Path(fmu)
    if not fmu.exists():
        return True
    newest = max((p.stat().st_mtime for p in fmu_sources(root)), default=0.0)
    return fmu.stat().st_mtime < newest


def ensure_fmu(fmu=DEFAULT_FMU, root=REPO_ROOT, log=None):
    """Build ``fmu`` with ``build_fmu.py`` if it is missing or stale; return its path.

    Parameters
    ----------
    fmu : path-like
        Where the FMU is (or is to be written).
    root : path-like
        Repository root holding ``build_fmu.py`` and ``swimmer_fmu/``.
    log : callable, optional
        ``log(text)`` for a one-line notice before building.

    Raises
    ------
    FMUBuildError
        No ``build_fmu.py``, or it exited non-zero.
    """
    fmu, root = pathlib.Path(fmu), pathlib.Path(root)
    if not needs_build(fmu, root):
        return fmu
    builder = root / "build_fmu.py"
    if not builder.exists():
        raise FMUBuildError(f"{fmu} is missing or stale and there is no {builder} to build it")
    if log is not None:
        log(f"building {fmu} ({'missing' if not fmu.exists() else 'older than its sources'}) "
            f"with {builder.name} ...")
    proc = subprocess.run([sys.executable, str(builder), "--out", str(fmu)], cwd=root,
                          capture_output=True, text=True)
    if proc.returncode != 0 or not fmu.exists():
        raise FMUBuildError(f"{builder.name} --out {fmu} failed with exit code "
                            f"{proc.returncode}:\n{proc.stdout}{proc.stderr}")
    return fmu
