"""The paper's figures as commands: ``python -m swimmer_fmu.paper FIGURE [--quick]``.

See :mod:`swimmer_fmu.paper.figures`.
"""

from .figures import (BI_RUN, FIGURES, FILM, FULL_MESH, THIN_WIDTH_THICKNESS, UNI_MIN_STEPS,
                      _bi, _uni, figure_data, main, make_figure, strip_torsion_rate,
                      strip_twist)

__all__ = ["FIGURES", "figure_data", "make_figure", "main", "strip_twist", "strip_torsion_rate"]
