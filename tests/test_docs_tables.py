"""Tables quoted in the README and docs are the ones their sources generate (a number once)."""

from __future__ import annotations

import shutil

import pytest

from sandshape import docs_tables
from sandshape.errors import ConfigError

ROOT = docs_tables.ROOT


def test_every_quoted_table_matches_its_source():
    assert docs_tables.drifted() == []
    quoted = {name for path in docs_tables.documents() if path.is_file()
              for name in docs_tables.render(path.read_text())[1]}  # fmt: skip
    assert quoted == set(docs_tables.TABLES)  # each table is quoted somewhere


@pytest.fixture()
def checkout(tmp_path):
    """README, docs pages and the result files, copied."""
    (tmp_path / "docs").mkdir()
    shutil.copy(ROOT / "README.md", tmp_path)
    for page in (ROOT / "docs").glob("*.md"):
        shutil.copy(page, tmp_path / "docs")
    (tmp_path / docs_tables.MAIN_RESULTS).parent.mkdir(parents=True)
    for results in (docs_tables.MAIN_RESULTS, docs_tables.SEED_RESULTS):
        shutil.copy(ROOT / results, tmp_path / results)
    return tmp_path


def test_a_hand_edit_or_a_new_result_is_caught_and_rewritten(checkout):
    readme = checkout / "README.md"
    text = readme.read_text()
    row = next(line for line in text.splitlines() if line.startswith("| RAND |"))
    readme.write_text(text.replace(row, row.replace("| RAND |", "| RAND (edited) |")))
    assert docs_tables.drifted(checkout) == ["README.md: main"]
    results = checkout / docs_tables.MAIN_RESULTS
    results.write_text(results.read_text().replace('"method": "rand"', '"method": "random"'))
    assert set(docs_tables.drifted(checkout)) == {
        "README.md: main", "README.md: arm", "docs/evaluation.md: main", "docs/evaluation.md: arm"
    }  # fmt: skip
    assert docs_tables.main(["--check", "--root", str(checkout)]) == 1
    assert docs_tables.main(["--root", str(checkout)]) == 0  # rewrites them
    assert docs_tables.drifted(checkout) == []
    assert "| random |" in readme.read_text()


def test_an_unknown_table_is_refused(checkout):
    page = checkout / "docs" / "index.md"
    page.write_text(page.read_text() + "\n<!-- table:nope -->\n<!-- /table:nope -->\n")
    with pytest.raises(ConfigError, match="unknown table 'nope'"):
        docs_tables.drifted(checkout)


def test_the_seed_table_names_the_run_that_ships_and_follows_its_file(checkout):
    table = docs_tables.training_seeds_table(checkout)
    assert table.count("**(ships)**") == 1
    assert "across the 3 seeds" in table and "trained without fresco" in table
    results = checkout / docs_tables.SEED_RESULTS
    results.write_text(results.read_text().replace('"run": 0', '"run": 2'))
    assert "seed 2 (4 rounds, 63 min) **(ships)**" in docs_tables.training_seeds_table(checkout)
    assert "README.md: training_seeds" in docs_tables.drifted(checkout)
