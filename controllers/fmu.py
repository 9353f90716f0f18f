"""Finding and (re)building the ChiralSwimmer FMU that the demo runs.

This package never imports :mod:`swimmer_fmu` (it talks to the FMU as any host
would), so the FMU is built in a subprocess, by the command a user would run:

* in a checkout (``build_fmu.py`` beside ``swimmer_fmu/``): ``dist/ChiralSwimmer.fmu``,
  built with ``python build_fmu.py --out PATH`` from the checkout's root, so that the
  FMU holds the checkout's sources;
* in an installed package: ``$XDG_CACHE_HOME/chiral-swimmer/<version>/ChiralSwimmer.fmu``
  (``~/.cache`` when ``XDG_CACHE_HOME`` is unset), built with
  ``python -m swimmer_fmu.fmu build --out PATH``. The installed package's directory may
  not be writable, and the version in the path keeps apart the FMUs of two installed
  versions.

Either is (re)built when it is missing or older than a file it is built from: the
package's ``*.py`` files, and ``build_fmu.py`` in a checkout.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import pathlib
import subprocess
import sys

__all__ = ["REPO_ROOT", "DEFAULT_FMU", "FMU_NAME", "in_checkout", "package_version",
           "cache_dir", "default_fmu", "fmu_sources", "needs_build", "builder_command",
           "ensure_fmu", "FMUBuildError"]

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
FMU_NAME = "ChiralSwimmer.fmu"
_DISTRIBUTION = "chiral-swimmer"


class FMUBuildError(RuntimeError):
    """The FMU cannot be built: no builder, or the builder failed (its output is in the
    message)."""


def in_checkout(root=REPO_ROOT):
    """True when ``root`` is a source checkout: ``build_fmu.py`` beside ``swimmer_fmu/``."""
    root = pathlib.Path(root)
    return (root / "build_fmu.py").is_file() and (root / "swimmer_fmu").is_dir()


def package_version():
    """The installed distribution's version ("unknown" when it has no metadata)."""
    try:
        return importlib.metadata.version(_DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def cache_dir():
    """The user cache directory of this version's FMU."""
    base = os.environ.get("XDG_CACHE_HOME", "")
    # the XDG specification says to ignore a relative path
    base = pathlib.Path(base) if os.path.isabs(base) else pathlib.Path.home() / ".cache"
    return base / "chiral-swimmer" / package_version()


def default_fmu(root=REPO_ROOT):
    """Where the demo's FMU is: ``dist/`` of a checkout, else the user cache."""
    if in_checkout(root):
        return pathlib.Path(root) / "dist" / FMU_NAME
    return cache_dir() / FMU_NAME


#: The FMU the demo uses by default (:func:`default_fmu` when this module was imported).
DEFAULT_FMU = default_fmu()


def _installed_package():
    """The directory of the ``swimmer_fmu`` that ``python -m`` would run (found without
    importing it), or None."""
    spec = importlib.util.find_spec("swimmer_fmu")
    if spec is None or not spec.submodule_search_locations:
        return None
    return pathlib.Path(list(spec.submodule_search_locations)[0])


def fmu_sources(root=REPO_ROOT):
    """Files the FMU is built from: ``swimmer_fmu/**/*.py`` and, in a checkout,
    ``build_fmu.py``."""
    root = pathlib.Path(root)
    if in_checkout(root):
        return sorted((root / "swimmer_fmu").rglob("*.py")) + [root / "build_fmu.py"]
    package = _installed_package()
    return sorted(package.rglob("*.py")) if package is not None else []


def needs_build(fmu, root=REPO_ROOT):
    """True when ``fmu`` is missing or older than one of its sources."""
    fmu = pathlib.Path(fmu)
    if not fmu.exists():
        return True
    newest = max((p.stat().st_mtime for p in fmu_sources(root)), default=0.0)
    return fmu.stat().st_mtime < newest


def builder_command(fmu, root=REPO_ROOT):
    """``(argv, cwd, label)`` of the command that writes the FMU to ``fmu``.

    Outside a checkout the command runs in the FMU's directory, so that a
    ``swimmer_fmu`` folder in the caller's working directory cannot shadow the
    installed package. Raises :class:`FMUBuildError` when there is no builder.
    """
    root, fmu = pathlib.Path(root), pathlib.Path(fmu)
    if in_checkout(root):
        return [sys.executable, str(root / "build_fmu.py"), "--out", str(fmu)], root, \
            "build_fmu.py"
    if _installed_package() is None:
        raise FMUBuildError(f"{fmu} is missing or stale and there is no swimmer_fmu package "
                            f"to build it with (install chiral-swimmer, or give an FMU)")
    return [sys.executable, "-m", "swimmer_fmu.fmu", "build", "--out", str(fmu)], \
        fmu.parent, "python -m swimmer_fmu.fmu build"


def ensure_fmu(fmu=None, root=REPO_ROOT, log=None):
    """Build ``fmu`` if it is missing or stale; return its path.

    Parameters
    ----------
    fmu : path-like, optional
        Where the FMU is (or is to be written); default :func:`default_fmu`.
    root : path-like
        The checkout holding ``build_fmu.py`` and ``swimmer_fmu/``, or the directory
        of this installed package (then the FMU is built with the installed
        ``swimmer_fmu``).
    log : callable, optional
        ``log(text)`` for a one-line notice before building.

    Raises
    ------
    FMUBuildError
        No builder, or it exited non-zero.
    """
    root = pathlib.Path(root)
    fmu = pathlib.Path(fmu) if fmu is not None else default_fmu(root)
    if not needs_build(fmu, root):
        return fmu
    argv, cwd, label = builder_command(fmu, root)
    if log is not None:
        log(f"building {fmu} ({'missing' if not fmu.exists() else 'older than its sources'}) "
            f"with {label} ...")
    fmu.parent.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(argv, cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0 or not fmu.exists():
        raise FMUBuildError(f"{label} --out {fmu} failed with exit code "
                            f"{proc.returncode}:\n{proc.stdout}{proc.stderr}")
    return fmu
