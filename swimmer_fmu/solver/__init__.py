"""The coupled swimmer (the time stepper); see :mod:`.swimmer`."""

from .swimmer import (INTEGRATORS, Recorder, SimulationResult, Swimmer,
                      SwimmerConvergenceError, SwimmerState, available_memory,
                      memory_estimate)

__all__ = ["Swimmer", "SwimmerState", "SimulationResult", "SwimmerConvergenceError",
           "Recorder", "INTEGRATORS", "memory_estimate", "available_memory"]
