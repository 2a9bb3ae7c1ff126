"""Height-map granular simulator (sand + tool). Knows nothing of goals, rewards or RL."""

from sandshape.sim.config import SandConfig

__all__ = ["SandConfig"]
