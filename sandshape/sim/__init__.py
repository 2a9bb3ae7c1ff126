"""Height-map granular simulator (sand + tool). Knows nothing of goals, rewards or RL."""

from sandshape.sim.config import SandConfig
from sandshape.sim.footprint import coverage, footprint_mask, footprint_shape, footprint_slices
from sandshape.sim.relax import ConvergenceWarning, relax
from sandshape.sim.sim import SandSim
from sandshape.sim.state import SimState

__all__ = [
    "ConvergenceWarning",
    "SandConfig",
    "SandSim",
    "SimState",
    "coverage",
    "footprint_mask",
    "footprint_shape",
    "footprint_slices",
    "relax",
]
