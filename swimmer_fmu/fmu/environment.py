"""The build environment, recorded in the FMU and found again by it in any host.

The builder writes :func:`record` to ``resources/python_environment.json`` and copies
this module into the FMU's resources, where the entry module calls :func:`enter` before
it imports the solver. In a Python host (fmpy, libcosimpy) that runs the build
interpreter, :func:`enter` finds everything importable and changes nothing. In a C or
C++ host, the FMU's binary loads the recorded libpython itself (the builder added it as
a NEEDED entry with an rpath), and that interpreter starts with no knowledge of the
environment the FMU was built in; :func:`enter` then

- makes libpython's symbols global: a host that opens the FMU with ``RTLD_LOCAL`` (as
  FMI hosts do) leaves them private to the FMU, and every extension module (math,
  numpy) would fail to load with "undefined symbol";
- replaces the search path of another installation: a ``python3`` on the host's PATH
  makes the embedded interpreter take that installation's standard library and
  site-packages;
- puts the recorded standard library and site-packages (``.pth`` files included) first
  when Python was started for the FMU outside the build environment (nothing imported
  yet), so that the solver runs with the packages it was built with; in a Python host
  that already has numpy, adds them at the end, and only if numpy is not importable.

It refuses, with the reason in the host's log, when the running Python is not the
recorded version. Only the standard library is used here: it runs before any
extension module can be loaded.
"""

from __future__ import annotations

import os
import site
import sys

__all__ = ["FILE", "record", "enter"]

#: The record's file name in the FMU's resources.
FILE = "python_environment.json"


def _libpython():
    """The build interpreter's shared libpython (absolute, resolved), or None when the
    interpreter is linked statically (a second copy of Python must never be loaded
    into a process that already runs one)."""
    import sysconfig

    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    name = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY")
    path = os.path.join(sysconfig.get_config_var("LIBDIR") or "", name or "")
    return os.path.realpath(path) if name and os.path.isfile(path) else None


def record():
    """What the FMU needs to find this interpreter's environment again (a JSON-able dict):
    the platform, the version, the prefixes, the shared libpython (or None), the search
    path (``path``: the standard library, lib-dynload, the site directories and what their
    ``.pth`` files add; not the current directory, the script's directory or PYTHONPATH,
    which belong to the shell that ran the build) and the site directories among it."""
    sites = [os.path.realpath(p) for p in site.getsitepackages()]
    user = site.getusersitepackages()
    if site.ENABLE_USER_SITE and user and os.path.isdir(user):
        sites.append(os.path.realpath(user))
    shell = {os.path.realpath(os.curdir)}
    shell |= {os.path.realpath(p) for p in os.environ.get("PYTHONPATH", "").split(os.pathsep)
              if p}
    if sys.path and sys.path[0] and not sys.flags.safe_path:
        shell.add(os.path.realpath(sys.path[0]))
    path = []
    for p in sys.path:
        real = os.path.realpath(p) if p else ""
        if real and os.path.exists(real) and real not in path and (
                real in sites or real not in shell):
            path.append(real)
    path += [s for s in sites if s not in path and os.path.isdir(s)]
    return {"platform": sys.platform, "version": list(sys.version_info[:2]),
            "implementation": sys.implementation.cache_tag,
            "executable": sys.executable, "prefix": os.path.realpath(sys.prefix),
            "base_prefix": os.path.realpath(sys.base_prefix), "libpython": _libpython(),
            "path": path, "site_packages": sites}


def enter(resources):
    """Make the recorded environment importable in this process (see the module
    docstring); ``resources`` is the FMU's resources directory. Raises ImportError,
    naming both versions, when this Python is not the recorded one."""
    before = set(sys.modules)
    import json

    try:
        with open(os.path.join(resources, FILE), encoding="utf-8") as f:
            env = json.load(f)
    except FileNotFoundError:
        return
    if env["platform"] != sys.platform:
        return
    if list(sys.version_info[:2]) != env["version"]:
        raise ImportError(
            f"ChiralSwimmer FMU: built for Python {'.'.join(map(str, env['version']))} "
            f"({env['executable']}), but this host runs Python "
            f"{sys.version_info[0]}.{sys.version_info[1]}; rebuild the FMU with this host's "
            f"Python (python -m swimmer_fmu.fmu build), see docs/fmu.md")
    if env["libpython"]:
        _make_global(env["libpython"])
    foreign = os.path.realpath(sys.base_prefix) != env["base_prefix"]
    if foreign:
        _drop_installation(os.path.realpath(sys.base_prefix), keep=resources)
    missing = [p for p in env["path"] if p not in sys.path and os.path.isdir(p)]
    if "numpy" not in sys.modules and os.path.realpath(sys.prefix) != env["prefix"]:
        # Python was started for the FMU, outside the build environment: that
        # environment comes first, so the solver runs with the packages it was built with
        recorded = [p for p in env["path"] if os.path.isdir(p)]
        head = [resources] if resources in sys.path else []
        sys.path[:] = head + recorded + [p for p in sys.path if p not in head + recorded]
        for p in missing:
            if p in env["site_packages"]:
                site.addsitedir(p)            # its .pth files (the entry is already there)
    elif missing and not _importable("numpy"):
        for p in missing:
            if p in env["site_packages"]:
                site.addsitedir(p)
            else:
                sys.path.append(p)
    import importlib
    importlib.invalidate_caches()
    if foreign:
        # what was imported here (json and its imports) came from the other
        # installation: imported again from the recorded one when needed
        for name in set(sys.modules) - before:
            file = getattr(sys.modules[name], "__file__", None) or ""
            if os.path.realpath(file).startswith(os.path.realpath(sys.base_prefix) + os.sep):
                del sys.modules[name]


def _loaded(path):
    """Whether the shared library ``path`` is mapped in this process (Linux)."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as f:
            return any(line.rstrip().endswith(path) for line in f)
    except OSError:
        return False


def _make_global(libpython):
    """Give the loaded ``libpython`` global scope, so that extension modules resolve
    their Python symbols: dlopen it again with RTLD_GLOBAL through the import system's
    own loader (ctypes is an extension module itself and could not load yet). A no-op
    when Python is already global (a Python host), and nothing is done unless this very
    file is what the process runs, so that no second libpython is ever loaded."""
    if not sys.platform.startswith("linux") or not _loaded(libpython):
        return
    import _imp
    from importlib.machinery import ModuleSpec

    flags = sys.getdlopenflags()
    sys.setdlopenflags(os.RTLD_NOW | os.RTLD_GLOBAL)
    try:
        _imp.create_dynamic(ModuleSpec("_chiral_swimmer_libpython", None, origin=libpython))
    except ImportError:
        pass            # libpython has no module init function: the dlopen is all we need
    finally:
        sys.setdlopenflags(flags)


def _drop_installation(base, keep):
    """Remove the search path entries of the installation at ``base`` (another Python
    than the recorded one), keeping ``keep`` and what lies outside it."""
    base = base.rstrip(os.sep)
    sys.path[:] = [p for p in sys.path
                   if p == keep or not os.path.realpath(p or os.curdir).startswith(base + os.sep)]


def _importable(name):
    import importlib.util
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False
