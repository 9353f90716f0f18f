"""chiral-swimmer: magnetically actuated chiral swimming of a flexible film.

A partially magnetic polymer film in Stokes flow, twisted into a chiral shape by
a rotating magnetic field (after Proc. R. Soc. A 2014, doi 10.1098/rspa.2013.0547):
nonlinear shell finite elements (:mod:`swimmer_fmu.shell`), a Stokeslet
single-layer boundary-element fluid (:mod:`swimmer_fmu.stokes`), magnetic body
couples (:mod:`swimmer_fmu.magnetics`) and their implicit coupling
(:mod:`swimmer_fmu.solver`).

Conventions used everywhere in the package
------------------------------------------
Units
    SI at every public boundary: m, s, Pa, Pa s, N, N m, A/m, T, rad.
Nodes and elements
    ``nodes`` is (N, 3) float, ``triangles`` is (E, 3) int (counter-clockwise
    about the element normal). Per-node vectors are (N, 3); per-node rotation
    matrices are (N, 3, 3).
Flattened vectors
    Node-major. A fluid vector (velocity, traction, force) is (3N,) ordered
    ``[x0, y0, z0, x1, y1, z1, ...]``, i.e. ``v.reshape(N, 3)``. A structural
    vector has 6 DOF per node, (6N,), ordered
    ``[ux, uy, uz, rx, ry, rz]`` per node, i.e. ``d.reshape(N, 6)``: three
    translations (m) / forces (N) then three rotations (rad) / moments (N m)
    about the global axes.
Rotations
    Nodal rotations are rotation matrices updated multiplicatively by spatial
    spins: ``R_new = expm(skew(dtheta)) @ R_old``, never accumulated as vectors.
Batched kernels
    Arrays over elements or quadrature points put that axis first:
    (E, ...), (E, n_qp, ...).
"""

__version__ = "0.1.0"

__all__ = ["SwimmerParameters", "Swimmer", "__version__"]


def __getattr__(name):  # lazy: importing the package stays cheap
    if name == "SwimmerParameters":
        from .params import SwimmerParameters
        return SwimmerParameters
    if name == "Swimmer":
        from .solver import Swimmer
        return Swimmer
    raise AttributeError(f"module 'swimmer_fmu' has no attribute {name!r}")
