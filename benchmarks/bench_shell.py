"""Assembly cost of the corotational shell: internal force and consistent tangent.

Times :meth:`swimmer_fmu.shell.ShellModel.forces` on film meshes of about 200,
2000 and 20000 triangles in a deformed state (random rotations and displacements),
with and without the tangent, and prints the time per element and its ratio to the
smallest mesh, all measured in one run. Not a test.

    python benchmarks/bench_shell.py            # default sizes
    python benchmarks/bench_shell.py --sizes 200 2000 --repeat 5
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from swimmer_fmu.mesh import film_mesh  # noqa: E402
from swimmer_fmu.shell import ShellModel, rotation_update  # noqa: E402


def _best_time(fun, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fun()
        best = min(best, time.perf_counter() - t0)
    return best


def run(sizes, repeat, seed=0):
    """Return rows (n_elements, t_setup, t_force, t_tangent) in seconds."""
    rng = np.random.default_rng(seed)
    rows = []
    for target in sizes:
        ny = max(1, int(round(np.sqrt(target / 10.0))))      # cells ~ 5:1 film, 2 per cell
        nx = max(1, int(round(target / (2 * ny))))
        m = film_mesh(100e-6, 20e-6, nx, ny)
        t0 = time.perf_counter()
        model = ShellModel(m.nodes, m.triangles, 490.6e3, 0.3, 2e-6)
        t_setup = time.perf_counter() - t0
        N = model.n_nodes
        x = m.nodes + 1e-7 * rng.normal(size=(N, 3))
        R = rotation_update(np.broadcast_to(np.eye(3), (N, 3, 3)), rng.normal(size=(N, 3)))
        t_f = _best_time(lambda: model.forces(x, R, tangent=False), repeat)
        t_k = _best_time(lambda: model.forces(x, R, tangent=True), repeat)
        rows.append((model.n_elements, t_setup, t_f, t_k))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[200, 2000, 20000],
                        help="approximate numbers of triangles (default: 200 2000 20000)")
    parser.add_argument("--repeat", type=int, default=3,
                        help="timings per case, the best is kept (default: 3)")
    args = parser.parse_args(argv)
    rows = run(args.sizes, args.repeat)
    base_f = rows[0][2] / rows[0][0]
    base_k = rows[0][3] / rows[0][0]
    print(f"{'elements':>9} {'setup s':>9} {'f s':>9} {'f+K s':>9} {'f us/el':>9} "
          f"{'f+K us/el':>10} {'ratio f':>8} {'ratio f+K':>10}")
    for n, ts, tf, tk in rows:
        print(f"{n:9d} {ts:9.3f} {tf:9.4f} {tk:9.4f} {1e6 * tf / n:9.2f} {1e6 * tk / n:10.2f} "
              f"{tf / n / base_f:8.2f} {tk / n / base_k:10.2f}")


if __name__ == "__main__":
    main()
