"""The coupled swimmer: shell film + Stokes fluid + magnetic couples, implicit in time.

Each time step ``t -> t + dt`` (docs/method.md):

1. the single-layer matrix ``Gf`` is formed on the configuration at the start of
   the step and factorized once; the drag matrix ``D = Mt Gf^-1`` (3N, 3N)
   maps nodal velocities to the nodal forces exerted on the fluid;
2. the field phase is integrated, ``phi <- phi + s omega dt`` (never reset), and
   the field at the end of the step is ``B (cos phi e1 + sin phi e2)`` in the
   field frame (e1, e2, n), by default ``B (0, cos phi, sin phi)`` about +x
   (:class:`~swimmer_fmu.magnetics.RotatingField`);
3. Newton iterations solve, for the translation increment ``u`` and the spatial
   nodal spins, the implicit balance at the end of the step

       f_int(x0 + u, R) + A^T D' v(u) - A^T f_mag(x0 + u, B(t + dt)) = 0

   (``A`` picks the translations; the magnetic couples act through the element
   frames as nodal forces, see :mod:`swimmer_fmu.magnetics`). Default
   integrator ``'corotating'``: backward Euler in the frame that turns with the
   field about its axis n by ``dphi`` over the step (rotation ``Rn``,
   ``Omega = dphi / dt n``): ``v = Omega x x + (x - Rn x0) / dt`` and
   ``D' = P D(x0) P^T``, the drag matrix of the start configuration turned by
   ``Rn`` (the Stokes operator is objective). It is first-order consistent like
   backward Euler, but a film that turns rigidly with the field and translates
   along n (the periodic state of both designs) is integrated exactly at any
   step size: the period-averaged speed does not depend on dt, only the
   transients do. ``'backward_euler'``: ``v = u / dt`` and ``D' = D(x0)``, the
   laboratory-frame scheme, whose chord error is O(dt^2) per period and so
   needs many more steps per period for the same periodic speed;
4. the tangent ``K_shell + A^T (D' (I / dt + [Omega x]) - K_mag) A`` (material,
   geometric and load-dependent magnetic stiffness) is factorized in units
   equilibrated by the film length; the predictor turns the film with the
   field; the factorized tangent is reused while the residual falls fivefold
   per iteration; rotations are updated multiplicatively;
5. a sub-step whose Newton iteration fails is halved, and after a success the
   next one doubles again; past ``max_step_cuts`` halvings
   :class:`SwimmerConvergenceError` is raised and the swimmer is left at its
   last converged state. BLAS runs on one thread while stepping (threadpoolctl)
   unless ``blas_threads`` says otherwise.

The convergence test is scale-free: residual forces are weighted by the film
length and compared with the bending-moment scale ``G h^3 W / L``, so two
parameter sets with equal dimensionless groups take identical Newton paths.

Modules: :mod:`.swimmer` (the :class:`Swimmer` facade), :mod:`.model` (the discrete
film built from the parameters), :mod:`.problem` (the step problem: residual,
tangent, round-off floor), :mod:`.newton` (the Newton family), :mod:`.coldstart`
(the twisted start), :mod:`.step` (one step: frame, drag, predictor, solve),
:mod:`.substeps` (the sub-step controller), :mod:`.options`
(thresholds and switches), :mod:`.state` and :mod:`.recording`.
"""

from ..params import INTEGRATORS
from .model import FilmModel, available_memory, build_film_model, memory_estimate
from .newton import NewtonResult
from .options import FarRetry, Globalize, SolverOptions
from .recording import Recorder, SimulationResult
from .state import SwimmerConvergenceError, SwimmerState
from .step import StepAttempt
from .swimmer import Swimmer, SwimmerOutputs

__all__ = ["Swimmer", "SwimmerOutputs", "SwimmerState", "SimulationResult",
           "SwimmerConvergenceError", "Recorder", "INTEGRATORS", "memory_estimate",
           "available_memory", "SolverOptions", "Globalize", "FarRetry", "StepAttempt",
           "NewtonResult", "FilmModel", "build_film_model"]
