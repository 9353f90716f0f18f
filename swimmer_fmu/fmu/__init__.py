"""The FMU builder: ``python -m swimmer_fmu.fmu build [--out PATH]``.

Builds ``ChiralSwimmer.fmu`` (FMI 2.0 co-simulation) from this package:

1. bundles the solver (the package without the parts the FMU does not run) into the
   FMU's resources under a version-specific name (:mod:`~swimmer_fmu.fmu.build`);
2. builds the FMU with pythonfmu (the slave class is
   :class:`swimmer_fmu.slave.ChiralSwimmer`);
3. completes ``modelDescription.xml``, which pythonfmu 0.7.0 leaves incomplete: unit
   definitions and a unit on every Real, bounds and exact starts, the ModelStructure
   (outputs with their dependencies, initial unknowns) (:mod:`~swimmer_fmu.fmu.description`);
4. on Linux, links the FMU's Linux binary to this interpreter's libpython (patchelf)
   and records this environment in its resources, so that C and C++ hosts load and run
   it with no environment variables (:mod:`~swimmer_fmu.fmu.environment`);
5. validates the FMU with fmpy and its own checks and refuses (problems listed,
   nothing left at the destination) if it would not validate.

The FMU needs, on the machine that runs it, the building Python's version with numpy
and scipy; C hosts use the building interpreter and environment themselves (docs/fmu.md,
"C and C++ hosts"). ``build_fmu.py`` at the top of a checkout is the same command.
"""

from .build import BUNDLE_EXCLUDE, PACKAGE, build, bundle_name, copy_bundle
from .description import (UNITS, complete_model_description, fmi_unit, variable_tables,
                          variables_markdown)

__all__ = ["build", "bundle_name", "copy_bundle", "BUNDLE_EXCLUDE", "PACKAGE", "UNITS",
           "fmi_unit", "variable_tables", "variables_markdown", "complete_model_description"]
