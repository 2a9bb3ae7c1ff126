"""MPC: a receding-horizon planner that rolls candidate actions out on the simulator itself."""

from sandshape.planners.mpc.config import PRESETS, MpcConfig
from sandshape.planners.mpc.strategy import MpcStrategy

__all__ = ["PRESETS", "MpcConfig", "MpcStrategy"]
