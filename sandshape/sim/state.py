"""``SimState``: an exact, copied snapshot of a ``SandSim`` batch (for replay and rollouts)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sandshape.errors import ConfigError


@dataclass(frozen=True, eq=False)
class SimState:
    """Everything a ``SandSim`` needs to continue exactly, for ``B`` boxes (leading axis).

    Made by :meth:`SandSim.get_state` and restored by :meth:`SandSim.set_state`; the arrays are
    copies (the snapshot never changes when the simulator moves on) and are read-only.
    ``heights`` and ``tool_pos`` are the public part; the other fields are the kernels'
    bookkeeping, kept so that a restored box continues bit for bit as the original would.

    Attributes
    ----------
    heights : (B, H, W) float64
        Sand heights above the floor [m].
    sub_heights : (B, H n, W n) float64
        Heights of the ``n x n`` sub-cells of every cell [m] (``SandConfig.subdivision``);
        ``heights`` is their mean. A snapshot whose ``heights`` were replaced
        (``dataclasses.replace``) restores sub-cells refined from the new heights.
    sub_footprint : (B, 4) int64
        Sub-cell rectangle ``(i0, i1, j0, j1)`` the tool acted on last.
    tool_pos : (B, 3) float64
        Tool bottom centres [m]; NaN rows for boxes whose tool is not placed yet.
    obstacle : (B, H n, W n) bool
        Sub-cells held by the tool (they take part in no settling).
    footprint : (B, 4) int64
        Cell rectangle ``(i0, i1, j0, j1)`` of the tool mask (``SandSim.tool_mask``).
    placed : (B,) bool
        Whether the tool has been placed since the last reset.
    pending_relax : (B,) bool
        Whether the whole grid must settle at the next step (after a reset to given heights).
    touched : (B,) int64
        Footprint cells the tool touched at the end of the last step.
    unconverged : (B,) int64
        Settlings stopped by the iteration cap since the last reset.
    compacted : (B,) float64
        Volume removed by press compaction since the last reset [m^3].
    displaced : (B,) float64
        Volume the tool cut during the last step [m^3].
    cell_size : float
        Cell edge of the grid these arrays belong to [m].
    """

    heights: np.ndarray
    sub_heights: np.ndarray
    sub_footprint: np.ndarray
    tool_pos: np.ndarray
    obstacle: np.ndarray
    footprint: np.ndarray
    placed: np.ndarray
    pending_relax: np.ndarray
    touched: np.ndarray
    unconverged: np.ndarray
    compacted: np.ndarray
    displaced: np.ndarray
    cell_size: float

    def __post_init__(self) -> None:
        batch = self.heights.shape[0] if self.heights.ndim == 3 else -1
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, np.ndarray):
                if value.ndim == 0 or value.shape[0] != batch:
                    raise ConfigError(
                        f"SimState.{field.name} must have the batch size {batch} as its leading"
                        f" dimension, got shape {value.shape}"
                    )
                value.flags.writeable = False

    @property
    def batch_size(self) -> int:
        """Number ``B`` of boxes."""
        return int(self.heights.shape[0])

    @property
    def grid_shape(self) -> tuple[int, int]:
        """``(H, W)`` cells."""
        return int(self.heights.shape[1]), int(self.heights.shape[2])

    def box_index(self, index: np.ndarray, user: str) -> np.ndarray:
        """``index`` as indices of this state's boxes: 1-D integers in ``[-B, B)`` (negative
        ones count from the end), as ``intp``; else a ``ConfigError`` naming ``user``."""
        index = np.asarray(index)
        if index.ndim != 1 or not (np.issubdtype(index.dtype, np.integer) or index.size == 0):
            raise ConfigError(f"{user} needs a 1-D array of integer box indices")
        if index.size and (index.min() < -self.batch_size or index.max() >= self.batch_size):
            raise ConfigError(
                f"{user} indices must lie in [-{self.batch_size}, {self.batch_size}), got min"
                f" {index.min()}, max {index.max()}"
            )
        return index.astype(np.intp)

    def select(self, index: np.ndarray) -> SimState:
        """The boxes ``index`` (1-D integers, repeats allowed) as a new state.

        ``state.select(np.repeat(np.arange(B), K))`` replicates every box ``K`` times, for
        example to roll out ``K`` candidate actions per box in a simulator of batch ``B * K``.
        """
        index = self.box_index(index, "select")
        # (integer indexing copies already)
        picked = {
            field.name: (
                getattr(self, field.name)[index]
                if isinstance(getattr(self, field.name), np.ndarray)
                else getattr(self, field.name)
            )
            for field in dataclasses.fields(self)
        }
        return SimState(**picked)
