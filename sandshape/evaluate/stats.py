"""Summary statistics and significance tests.

Mann-Whitney U compares two independent samples; it is what the paper's Table I uses, and is
kept for parity. The episodes of an evaluation are paired (episode k has the same goal,
placement and start for every method), which the Wilcoxon signed-rank test uses: it tests the
per-episode differences, so it is the sharper test here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class Summary:
    """Mean and sample standard deviation of one metric."""

    mean: float
    std: float
    n: int

    @classmethod
    def of(cls, values: np.ndarray) -> Summary:
        values = np.asarray(values, dtype=np.float64)
        std = float(values.std(ddof=1)) if values.size > 1 else 0.0
        return cls(float(values.mean()) if values.size else float("nan"), std, int(values.size))

    def __str__(self) -> str:
        return f"{self.mean:.2f} ± {self.std:.2f}"


def mann_whitney_p(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided Mann-Whitney U test p-value of samples ``a`` and ``b`` (1.0 if undefined)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.size == 0 or b.size == 0 or (np.ptp(np.concatenate([a, b])) == 0):
        return 1.0
    return float(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)


def wilcoxon_p(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided Wilcoxon signed-rank p-value of the paired samples ``a`` and ``b``.

    1.0 when undefined (no episodes, or every pair equal). Pairs with zero difference are
    dropped (Wilcoxon's original treatment).
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        raise ValueError(f"paired samples need equal shapes, got {a.shape} and {b.shape}")
    if a.size == 0 or not np.any(a != b):
        return 1.0
    return float(stats.wilcoxon(a, b, alternative="two-sided").pvalue)


def significance_stars(p: float) -> str:
    """``***`` for p < 0.001, ``**`` for p < 0.01, else empty (the paper's marks)."""
    if p < 0.001:
        return "***"
    if p < 0.01:
        return "**"
    return ""
