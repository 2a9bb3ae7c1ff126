"""The like-for-like verdicts of ``benchmarks/sand_validation.py`` on hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest
import sand_validation


def test_block_mean_is_the_mean_of_each_block():
    fine = np.arange(16.0).reshape(4, 4)
    coarse = sand_validation.block_mean(fine, 2)
    np.testing.assert_array_equal(coarse, [[2.5, 4.5], [10.5, 12.5]])
    # a 2.5 mm grid on 1 cm cells keeps the volume
    rng = np.random.default_rng(0)
    heights = rng.uniform(0.0, 0.1, (8, 12))
    assert sand_validation.block_mean(heights, 4).sum() * 16 == pytest.approx(heights.sum())


def rows_of(coarse, fine, seen, limit=0.10):
    table = sand_validation.Table()
    sand_validation.offset_rows(
        table, "case", "volume", "cm^3", np.array(coarse), np.array(fine), np.array(seen), limit
    )
    return {row[0]: (row[4], row[6]) for row in table.rows}


def test_a_spread_the_fine_grid_shows_on_coarse_cells_passes_like_for_like():
    # 1 cm cells spread 6 % (fails the 5 % criterion); the 2.5 mm result read on 1 cm cells
    # spreads 5.5 % itself, so the model adds less than a point: like for like it passes
    rows = rows_of([0.94, 1.06], [1.0, 1.0], [0.945, 1.055])
    assert rows["case: volume spread"] == ("**FAIL**", "PASS")
    # 2.5 points more than the fine grid's own: fails both
    rows = rows_of([0.92, 1.08], [1.0, 1.0], [0.945, 1.055])
    assert rows["case: volume spread"] == ("**FAIL**", "**FAIL**")


def test_agreement_is_judged_against_the_fine_result_on_the_same_cells():
    # 1 cm mean 0.8 against 2.5 mm cells' 1.0 (-20 %), but 0.84 when read on 1 cm cells (-4.8 %)
    rows = rows_of([0.8, 0.8], [1.0, 1.0], [0.84, 0.84])
    assert rows["case: volume, 1 cm vs 2.5 mm"] == ("**FAIL**", "PASS")
    rows = rows_of([0.8, 0.8], [1.0, 1.0], [0.95, 0.95])
    assert rows["case: volume, 1 cm vs 2.5 mm"] == ("**FAIL**", "**FAIL**")


def test_counts_both_verdicts(capsys):
    table = sand_validation.Table()
    table.add("a", "c", "x", "y", False, "z", True)
    table.add("b", "c", "x", "y", True)
    table.add("info", "c", "x", "y", None)
    table.print()
    out = capsys.readouterr().out.splitlines()
    assert out[-2:] == ["like_for_like_passed=2/2", "checks_passed=1/2"]
