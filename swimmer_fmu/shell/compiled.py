"""Compiled (numba) forms of the shell element forces and tangent (private).

The kernels in :mod:`._kernels` compute, one element at a time in compiled loops,
what the array forms compute over batches of elements: the corotational element
forces (:func:`swimmer_fmu.shell.element.corotational_forces`), their tangent and
the assembly into the force vector, the force magnitudes and a dense tangent. On
the small meshes of the swimmer the array forms spend their time on numpy calls
over tiny arrays, not on arithmetic. The array form differentiates the element
force by the complex step (``ShellModel._element_tangent_array``: 18 complex
evaluations per element); the compiled tangent differentiates the same force in
forward mode (each step carries its derivatives along the 18 element DOFs). Both
are exact to round-off and agree to it (``tests/test_shell_compiled.py``).

:class:`~swimmer_fmu.shell.ShellModel` uses the compiled forms when
:func:`swimmer_fmu._jit.enabled`: numba is installed and the environment variable
``SWIMMER_FMU_COMPILED`` is not ``0`` (the one switch of all compiled kernels, read at
every call). numba is imported, and the kernels compiled or loaded from their on-disk
cache (:func:`swimmer_fmu._jit.njit`), on first use, not with the package: ``import
swimmer_fmu`` stays fast for the processes that never assemble a shell.
"""

from __future__ import annotations

import functools

from .._jit import AVAILABLE, ENV, enabled

__all__ = ["AVAILABLE", "ENV", "enabled", "kernels"]


@functools.cache
def kernels():
    """The compiled kernels' module (imports numba on the first call; after it, the
    cached module: an import statement costs about 1 us a call)."""
    from . import _kernels
    return _kernels
