"""Mesh convergence of the flat film's rigid-body resistance (decides the default mesh).

Film L = 100 um, W = 20 um, mu = 1e-3 Pa s, torques about the centroid. For each
mesh the script prints the rotational drag about the long axis x, ``R[3,3]``
(N m s), the translational drags ``R[0,0], R[1,1], R[2,2]`` (N s/m), and the
error of ``R[3,3]`` against the limit estimated by Aitken extrapolation of the
three uniform and of the three cosine meshes (their mean is the reference; their
difference is printed as the uncertainty of the limit).

Run ``python benchmarks/film_convergence.py --help``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from swimmer_fmu.mesh import film_mesh  # noqa: E402
from swimmer_fmu.stokes import resistance_matrix  # noqa: E402

MESHES = [("uniform", 20, 4), ("cosine", 20, 4), ("uniform", 40, 8), ("cosine", 40, 8),
          ("uniform", 80, 16), ("cosine", 80, 16)]


def aitken(x):
    """Limit of a geometrically converging sequence from its last three terms."""
    x1, x2, x3 = x[-3:]
    d1, d2 = x2 - x1, x3 - x2
    return x3 - d2 * d2 / (d2 - d1), np.log(d1 / d2) / np.log(2.0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--length", type=float, default=100e-6, help="film length L, m")
    ap.add_argument("--width", type=float, default=20e-6, help="film width W, m")
    ap.add_argument("--viscosity", type=float, default=1e-3, help="mu, Pa s")
    args = ap.parse_args(argv)
    L, W, mu = args.length, args.width, args.viscosity

    rows = []
    for grading, nx, ny in MESHES:
        m = film_mesh(L, W, nx, ny, grading=grading)
        t0 = time.perf_counter()
        R = resistance_matrix(m.nodes, m.triangles, mu, center=(L / 2, 0.0, 0.0))
        rows.append((grading, nx, ny, m.n_nodes, R, time.perf_counter() - t0))

    series = {g: [r[4][3, 3] for r in rows if r[0] == g] for g in ("uniform", "cosine")}
    lim_u, p_u = aitken(series["uniform"])
    lim_c, p_c = aitken(series["cosine"])
    ref = 0.5 * (lim_u + lim_c)

    print(f"film {L * 1e6:g} x {W * 1e6:g} um, mu = {mu:g} Pa s, center = centroid")
    head = (f"{'grading':>8} {'mesh':>6} {'nodes':>6} {'R[3,3] N m s':>13} {'err':>8} "
            f"{'R[0,0]':>10} {'R[1,1]':>10} {'R[2,2]':>10} {'time s':>7}")
    print(head)
    print("-" * len(head))
    for grading, nx, ny, n, R, dt in rows:
        print(f"{grading:>8} {nx:>3}x{ny:<2} {n:>6} {R[3, 3]:>13.4e} "
              f"{R[3, 3] / ref - 1:>+8.2%} {R[0, 0]:>10.4e} {R[1, 1]:>10.4e} "
              f"{R[2, 2]:>10.4e} {dt:>7.1f}")
    print(f"limit of R[3,3]: uniform series {lim_u:.4e} (observed order {p_u:.2f}), "
          f"cosine series {lim_c:.4e} (order {p_c:.2f}); reference {ref:.4e} "
          f"+- {abs(lim_u - lim_c) / (2 * ref):.2%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
