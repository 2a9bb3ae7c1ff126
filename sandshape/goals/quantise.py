"""Rounding generated goals to a fixed resolution, so that their bytes are the same everywhere.

NumPy's transcendental functions (``exp``, ``sin``, ...) may differ in the last bit between
CPUs and builds (SIMD code paths), which moved some generated heights by ~1e-17 m. Generators
therefore round every depth below the flat bed to the nearest whole multiple of
``HEIGHT_QUANTUM`` (2**-30 m, about 0.93 nm) and every float parameter to ``PARAM_DIGITS``
significant digits.
Division and multiplication by a power of two are exact and one IEEE subtraction is correctly
rounded, so the stored heights are a platform-independent function of the drawn values; only a
value within 1e-17 m of a rounding boundary (odds about 1e-8 per cell) could still differ.

The quantum is finer than the 1e-9 m tolerance of the viability test, so rounding a viable
map keeps it viable (it moves a neighbour step by at most one quantum).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Resolution of generated goal depths below h0 [m] (a power of two: exact arithmetic).
HEIGHT_QUANTUM = 2.0**-30

#: Significant digits kept of the float parameters recorded with a generated goal.
PARAM_DIGITS = 12


def quantise_heights(heights: np.ndarray, h0: float, quantum: float = HEIGHT_QUANTUM) -> np.ndarray:
    """Heights [m] whose depth below ``h0`` is the nearest whole multiple of ``quantum`` [m].

    Rounding to the nearest (not down) makes it idempotent under noise below ``quantum / 2``;
    a goal may end up deeper than drawn by at most ``quantum / 2``. Heights above ``h0``
    (goals only dig) become ``h0``.
    """
    depth = np.maximum(h0 - np.asarray(heights, dtype=np.float64), 0.0)
    depth = np.round(depth / quantum) * quantum
    return h0 - depth


def quantise_params(value: Any, digits: int = PARAM_DIGITS) -> Any:
    """``value`` (JSON-like: dicts, lists, numbers) with floats rounded to ``digits`` digits."""
    if isinstance(value, dict):
        return {key: quantise_params(item, digits) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [quantise_params(item, digits) for item in value]
    if isinstance(value, float):
        return float(f"{value:.{digits}g}")
    return value
