"""Building the FMU: bundle the solver, build with pythonfmu, complete and validate.

The solver is bundled into the FMU's resources under a version-specific name
(``chiral_swimmer_v<version>``) so that the FMU runs its own copy, whatever the host's
Python has installed, and two FMUs of different versions can share one process.
Only what the FMU runs is bundled: :data:`BUNDLE_EXCLUDE` leaves out the parts of the
package that sit on top of the solver (``tests/test_fmu.py`` checks that the bundle
runs alone and that nothing in it goes unused). On Linux the binary is linked to this
interpreter's libpython and the environment is recorded beside the bundle, for C and
C++ hosts (:mod:`~swimmer_fmu.fmu.environment`).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from .. import __version__
from . import environment
from .description import complete_model_description, variable_tables

__all__ = ["PACKAGE", "BUNDLE_EXCLUDE", "ENTRY_MODULE", "bundle_name", "copy_bundle", "build"]

#: The package directory that is bundled.
PACKAGE = Path(__file__).resolve().parents[1]

#: Top-level modules (``name.py``) and subpackages (``name/``) of the package that the
#: FMU does not import: the command lines, the studies and their shared run protocol,
#: progress bar and plotting, the resistive-force and strip-torsion closed forms, and
#: this builder. Everything else is copied, subpackages included.
BUNDLE_EXCLUDE = frozenset({"__main__", "cli", "sweep", "paper", "fmu", "plotting",
                            "protocol", "_progress", "rft", "strip"})

# The FMU's entry module. pythonfmu 0.7.0's C wrapper (findClass) drops one reference
# to this module's namespace on every fmi2Instantiate that it never took (a Py_DECREF
# of the borrowed PyModule_GetDict): with nothing else holding the namespace, the
# second instantiation in a process crashes the host (segmentation fault). The list
# below holds 2^18 references, enough for that many instantiations per process (2 MiB).
#
# Before the solver is imported, {name}_environment (swimmer_fmu.fmu.environment) makes
# the build environment importable in a host that did not start Python in it.
ENTRY_MODULE = '''"""ChiralSwimmer FMU entry module (written by swimmer_fmu.fmu)."""
import os as _os

import {name}_environment

{name}_environment.enter(_os.path.dirname(_os.path.abspath(__file__)))

from {name}.slave import ChiralSwimmer  # noqa: E402,F401

# keeps this namespace alive across pythonfmu 0.7.0's extra release per instantiation
_NAMESPACE_REFERENCES = [globals()] * (1 << 18)
'''


def bundle_name():
    """The bundled package's name: ``chiral_swimmer_v`` and the version, as an identifier."""
    return "chiral_swimmer_v" + __version__.replace(".", "_").replace("-", "_")


def _ignore_for_bundle(top):
    def ignore(directory, names):
        skip = {n for n in names if n == "__pycache__" or n.endswith((".pyc", ".pyo"))}
        if Path(directory) == top:
            skip |= {n for n in names
                     if (n[:-3] if n.endswith(".py") else n) in BUNDLE_EXCLUDE}
        return skip
    return ignore


def copy_bundle(dest, package=PACKAGE):
    """Copy ``package`` to ``dest`` recursively, without :data:`BUNDLE_EXCLUDE` and
    without compiled files; returns ``dest``."""
    package = Path(package)
    shutil.copytree(package, dest, ignore=_ignore_for_bundle(package))
    return Path(dest)


def build(out):
    """Build and validate the FMU at ``out``; returns (path, problems).

    The FMU is written to a temporary file beside ``out`` and renamed onto it only when
    it validates, so that a refused build leaves nothing (and no previous FMU is lost).
    """
    from fmpy.validation import validate_fmu
    from pythonfmu import FmuBuilder

    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    name = bundle_name()
    units, starts, bounds = variable_tables()
    staged = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    with tempfile.TemporaryDirectory(prefix="chiral_swimmer_build_") as tmp:
        tmp = Path(tmp)
        bundle = copy_bundle(tmp / "src" / name)
        script = tmp / "src" / f"{name}_fmu.py"
        script.write_text(ENTRY_MODULE.format(name=name))
        finder = tmp / "src" / f"{name}_environment.py"
        shutil.copyfile(Path(environment.__file__), finder)
        record = tmp / "src" / environment.FILE
        env = environment.record()
        record.write_text(json.dumps(env, indent=1) + "\n")
        raw = FmuBuilder.build_FMU(script, dest=tmp / "raw.fmu",
                                   project_files=[bundle, finder, record],
                                   canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        # pythonfmu imported the bundled copy to read the slave: forget it, so that a
        # later build or an FMU run in this process loads its own copy
        for mod in [m for m in sys.modules if m == name or m.startswith(name + ".")
                    or m in (script.stem, finder.stem)]:
            del sys.modules[mod]
        linux = tmp / "linux64"
        problems = _complete(raw, staged, units, starts, bounds,
                             patch=lambda data: _link_libpython(data, env["libpython"], linux))
    problems += [str(p) for p in validate_fmu(str(staged))]
    if problems:
        staged.unlink()
        return out, problems
    os.replace(staged, out)
    return out, []


#: The Linux binary in the FMU; pythonfmu builds it unlinked from libpython.
LINUX_BINARY = "binaries/linux64/"


def patchelf():
    """The patchelf executable, or None: the ``patchelf`` wheel's (found through its
    metadata, so also when its environment's ``bin`` is not on PATH), else one on PATH."""
    from importlib import metadata

    try:
        files = metadata.distribution("patchelf").files or []
    except metadata.PackageNotFoundError:
        files = []
    for f in files:
        if f.name == "patchelf" and Path(f.locate()).is_file():
            return str(Path(f.locate()).resolve())
    return shutil.which("patchelf")


def _link_libpython(data, libpython, work):
    """The Linux binary ``data`` (bytes) with the build interpreter's ``libpython`` as a
    NEEDED library, found through an rpath: a C host's dlopen then loads Python itself
    instead of failing on ``undefined symbol: _Py_NoneStruct``. In a Python host the
    soname matches the libpython already loaded, so nothing more is loaded. Returns
    (data, problems); unchanged when the interpreter has no shared libpython or the
    build does not run on Linux (the binary's Python must be this one)."""
    if libpython is None or not sys.platform.startswith("linux"):
        return data, []
    tool = patchelf()
    if tool is None:
        return data, ["patchelf not found (pip install patchelf): the Linux binary could "
                      "not be linked to libpython, so C hosts could not load the FMU"]
    work.mkdir(exist_ok=True)
    so = work / "binary.so"
    so.write_bytes(data)
    soname = os.path.basename(libpython)
    r = subprocess.run([tool, "--add-needed", soname, "--set-rpath",
                        os.path.dirname(libpython), str(so)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        return data, [f"patchelf failed on the Linux binary: {r.stderr.strip()}"]
    return so.read_bytes(), []


def _complete(raw, staged, units, starts, bounds, patch=None):
    """Copy the FMU ``raw`` to ``staged`` with its model description completed and the
    Linux binary passed through ``patch`` (bytes -> (bytes, problems)); the problems."""
    problems = []
    with zipfile.ZipFile(raw) as zin, \
            zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text, more = complete_model_description(data.decode("utf-8"), units,
                                                        starts, bounds)
                problems += more
                data = text.encode("utf-8")
            elif (patch is not None and item.filename.startswith(LINUX_BINARY)
                  and item.filename.endswith(".so")):
                data, more = patch(data)
                problems += more
            zout.writestr(item.filename, data)
    return problems
