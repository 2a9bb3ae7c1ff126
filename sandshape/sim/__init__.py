"""Height-map granular simulator (sand + tool). Knows nothing of goals, rewards or RL."""

from sandshape.sim.config import SandConfig
from sandshape.sim.relax import relax
from sandshape.sim.sim import SandSim
from sandshape.sim.state import SimState

__all__ = ["SandConfig", "SandSim", "SimState", "relax"]
