"""Whether the compiled (numba) kernels are used (private).

The fluid (:mod:`swimmer_fmu.stokes.compiled`), the shell
(:mod:`swimmer_fmu.shell.compiled`) and the magnetic loads
(:mod:`swimmer_fmu._magnetic_kernels`) have each two forms of their kernels that
compute the same quantities to round-off: a compiled one (numba, loops written
straight into the results) and an array one (numpy, whole-batch expressions).
The compiled form is used when numba is installed, unless the environment
variable ``SWIMMER_FMU_COMPILED`` is ``0``: it is read at every call, so a test
or a user can compare the two forms in one process. numba itself is imported on
first use only (``import swimmer_fmu`` stays fast); :func:`njit` compiles the
kernels with an on-disk cache that a moved package finds again.
"""

from __future__ import annotations

import importlib.util
import os

__all__ = ["AVAILABLE", "ENV", "enabled", "njit"]

#: True when numba is installed.
AVAILABLE = importlib.util.find_spec("numba") is not None
#: The switch: ``SWIMMER_FMU_COMPILED=0`` forces the array forms.
ENV = "SWIMMER_FMU_COMPILED"


# The switch's key in os.environ's own mapping (bytes or str, as the platform keeps
# them): a lookup there is what os.environ.get makes, without the KeyError that get
# raises and catches inside when the variable is unset (2 us, against 0.2 us; the
# solver reads the switch about 27 times a step).
try:
    _ENV_KEY = os.environ.encodekey(ENV)
except Exception:                # pragma: no cover - not CPython's os
    _ENV_KEY = None


def enabled():
    """True when the compiled kernels are to be used now (numba installed and
    ``SWIMMER_FMU_COMPILED`` not ``0``; read at every call)."""
    if not AVAILABLE:
        return False
    env = os.environ
    data = getattr(env, "_data", None) if _ENV_KEY is not None else None
    if data is None:             # another os, or os.environ replaced by a mapping
        value = env.get(ENV)
    else:
        value = data.get(_ENV_KEY)
        if value is not None:
            value = env.decodevalue(value)
    return value is None or value.strip() != "0"


def njit(fn=None, *, inline=False):
    """``numba.njit`` of a kernel (no GIL, numpy's error model) with an on-disk cache
    that survives a move of the package: in ``<numba's user cache>/swimmer_fmu-<hash
    of the kernel's module name and source file>`` (``NUMBA_CACHE_DIR`` replaces
    numba's user cache if set). The FMU runs the package from wherever its host
    extracts it, each time anew; numba's own cache, next to the source, would then
    be compiled again after every extraction. Where that directory cannot be
    written, numba's own cache locations are used, and where none can, the kernels
    are compiled in every process. ``inline=True`` (as ``@njit(inline=True)``): a
    helper inlined into the kernels that call it (numba's ``inline='always'``); it
    is compiled only as part of them, and cached with them. Imports numba: call it
    from the kernel modules only."""
    if fn is None:
        return lambda f: njit(f, inline=inline)
    import numba
    if inline:
        return numba.njit(nogil=True, error_model="numpy", inline="always")(fn)
    disp = numba.njit(nogil=True, error_model="numpy")(fn)
    try:
        disp._cache = _stable_cache_class()(disp.py_func)
    except Exception:           # another numba: its own cache, next to the source
        try:
            disp.enable_caching()
        except RuntimeError:    # nowhere writable: compiled in every process
            pass
    return disp


_CACHE_CLASS = []               # the cache class, made once (code, not results)


def _stable_cache_class():
    if _CACHE_CLASS:
        return _CACHE_CLASS[0]
    import hashlib

    from numba.core import caching, config
    from numba.misc.appdirs import AppDirs

    class StableLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            h = hashlib.sha256(py_func.__module__.encode())   # the FMU renames the package
            with open(py_file, "rb") as f:
                h.update(f.read())
            digest = h.hexdigest()[:20]
            base = config.CACHE_DIR or AppDirs(appname="numba", appauthor=False).user_cache_dir
            self._cache_path = os.path.join(base, f"swimmer_fmu-{digest}")

        def get_cache_path(self):
            return self._cache_path

    class StableImpl(caching.CompileResultCacheImpl):
        _locator_classes = [StableLocator] + list(caching.CompileResultCacheImpl._locator_classes)

    class StableCache(caching.FunctionCache):
        _impl_class = StableImpl

    _CACHE_CLASS.append(StableCache)
    return StableCache
