"""The tables quoted in the README and the documentation, written from what they describe.

Each table lives in a Markdown file between ``<!-- table:NAME -->`` and ``<!-- /table:NAME -->``
and is generated here, so a number is written once (in a committed result file) and a help
text once (in the command line)::

    python -m sandshape.docs_tables          # rewrite every table in README.md and docs/*.md
    python -m sandshape.docs_tables --check  # exit 1 naming each table that differs

The test suite runs the check, so a table edited by hand, or a result file or command changed
without regenerating, fails it.

The tables: ``main`` (the paper's metrics and the failures), ``arm`` (what a real arm pays) and
``intervals`` (IQM and probability of improvement), each from the main evaluation's result
file ``benchmarks/results/evaluation_test.json`` (the ``--json`` of ``sandshape evaluate
--method bcpp,rand,mpc,rl --seeds 0,1,2 --workers 2 --details``); ``training_seeds`` (the
shipped recipe's training seeds, from ``benchmarks/results/training_seeds.json``, written by
``benchmarks/training_seeds.py``); and ``cli_grammar``,
command x kind of output, read from the command line itself.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: The checkout: README.md, docs/ and benchmarks/results/ sit here.
ROOT = Path(__file__).resolve().parents[1]

#: The main evaluation's result file, relative to the checkout: the ``--json`` of
#: ``sandshape evaluate --method bcpp,rand,mpc,rl --seeds 0,1,2 --workers 2 --details``.
MAIN_RESULTS = Path("benchmarks/results/evaluation_test.json")

#: How the tables name a method label (others print as the label itself).
METHOD_NAMES = {
    "bcpp": "B-CPP",
    "rand": "RAND",
    "mpc": "MPC",
    "rl": "DAgger (imitates oracle MPC), the shipped policy",
}

#: Metrics of the main table and of the arm-cost table, by key in the result file.
MAIN_METRICS = ("height_diff_mm", "changed_pct", "execution_steps", "failed_pct")
ARM_METRICS = ("path_sand_cm", "path_total_cm", "execution_time_s", "outside_dh_mm",
               "outside_changed_pct")  # fmt: skip

#: Goal families in the order the tables show them, with their column headings.
FAMILIES = {
    "rectangle": "rectangle (held-out sizes)",
    "l": "l",
    "polygon": "polygon",
    "fresco": "fresco",
}

#: Kinds of output and the one option that names each, in the grammar table's column order.
OUTPUT_KINDS = (
    ("main output", ("--out",)),
    ("figure (PNG)", ("--plot",)),
    ("animation (GIF)", ("--animation",)),
    ("data (JSON, CSV)", ("--json", "--csv")),
    ("robot trajectory", ("--trajectory",)),
    ("log", ("--log",)),
)


def _marks(p: float | None) -> str:
    if p is None:
        return ""
    return " ***" if p < 0.001 else " **" if p < 0.01 else ""


def _name(method: str) -> str:
    return METHOD_NAMES.get(method, method)


def _cell(text: str) -> str:
    """``text`` safe inside a Markdown table cell."""
    return text.replace("|", "\\|")


def _results(root: Path) -> dict:
    return json.loads((root / MAIN_RESULTS).read_text())


def seeds_table(root: Path, metrics: tuple[str, ...]) -> str:
    """``metrics`` per method: mean over seeds [lowest–highest per-seed mean] and the Wilcoxon
    marks against the first method, from :data:`MAIN_RESULTS`."""
    from sandshape.episodes.metrics import METRICS

    rows = _results(root)["over_seeds"]
    lines = [
        "| Method | " + " | ".join(_cell(METRICS[m].heading) for m in metrics) + " |",
        "|---|" + "---:|" * len(metrics),
    ]
    for row in rows:
        cells = [
            f"{row[m]['mean']:.2f} [{row[m]['min']:.2f}–{row[m]['max']:.2f}]"
            + _marks(row[m].get("p_wilcoxon_vs_first"))
            for m in metrics
        ]
        lines.append(f"| {_name(row['method'])} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main_table(root: Path = ROOT) -> str:
    """The main table: the paper's metrics and the failures."""
    return seeds_table(root, MAIN_METRICS)


def arm_table(root: Path = ROOT) -> str:
    """What a real arm pays on the same episodes: path, arm time, sand disturbed outside."""
    return seeds_table(root, ARM_METRICS)


def _interval(entry: dict) -> str:
    return f"{entry['value']:.2f} [{entry['low']:.2f}, {entry['high']:.2f}]"


def intervals_table(root: Path = ROOT) -> str:
    """Height Diff's IQM with its bootstrap interval, overall and per family, and the
    probability of improvement over the first method, from :data:`MAIN_RESULTS`."""
    summary = _results(root)["intervals"]
    methods = list(summary["methods"])
    families = [f for f in FAMILIES if f in summary["families"]]
    heads = ["IQM Height Diff [mm]", f"P(better than {_name(methods[0])})",
             *(FAMILIES[f] for f in families)]  # fmt: skip
    lines = ["| Method | " + " | ".join(heads) + " |", "|---|" + "---:|" * len(heads)]
    for method in methods:
        entry = summary["methods"][method]["height_diff_mm"]
        overall = entry["overall"]
        better = _interval(overall["p_improvement"]) if "p_improvement" in overall else "–"
        cells = [_interval(overall["iqm"]), better, *(_interval(entry[f]["iqm"]) for f in families)]
        lines.append(f"| {_name(method)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: The training-seed study's result file: ``python benchmarks/training_seeds.py ... --out``.
SEED_RESULTS = Path("benchmarks/results/training_seeds.json")


def _run_name(header: dict) -> str:
    seed = header.get("seed", "?")
    rounds = header.get("rounds", "?")
    minutes = header.get("wall_time_s", float("nan")) / 60
    return f"seed {seed} ({rounds} rounds, {minutes:.0f} min)"


def training_seeds_table(root: Path = ROOT) -> str:
    """Each training seed of the shipped recipe against the strongest B-CPP, the across-seed
    figures with their intervals, and the leave-one-family-out row, from
    :data:`SEED_RESULTS`."""
    data = json.loads((root / SEED_RESULTS).read_text())
    study, headers = data["study"], data["run_headers"]
    base = study["baseline"]
    heads = ["Height Diff [mm]", "IQM [mm]", "× B-CPP", "Wilcoxon p vs B-CPP"]
    lines = ["| Run | " + " | ".join(heads) + " |", "|---|" + "---:|" * len(heads)]
    lines.append(f"| B-CPP | {base['mean']:.2f} | {_interval(base['iqm'])} | 1 | – |")
    for k, run in enumerate(study["runs"]):
        ships = " **(ships)**" if k == data.get("ships", {}).get("run") else ""
        lines.append(
            f"| {_cell(_run_name(headers.get(run['method'], {})))}{ships} "
            f"| {run['mean']:.2f} | {_interval(run['iqm'])} | {run['ratio']:.2f} "
            f"| {run['p_wilcoxon']:.1g} |"
        )
    across = study["across_runs"]
    lines.append(
        f"| across the {len(study['runs'])} seeds | {across['mean']:.2f} ± {across['std']:.2f} "
        f"[{across['min']:.2f}–{across['max']:.2f}] | {_interval(across['iqm'])} "
        f"| {_interval(across['ratio_iqm'])} (IQM), {_interval(across['ratio_mean'])} (mean) "
        "| – |"
    )
    held = data.get("held_out")
    if held:
        lines.append(
            f"| trained without {held['family']}, on the {held['episodes']} {held['family']} "
            f"episodes | {held['held_out_mm']:.2f} (with it: {held['paired_mm']:.2f}; B-CPP "
            f"{held['bcpp_mm']:.2f}) | – | {held['held_out_vs_bcpp']:.2f} (with it: "
            f"{held['paired_vs_bcpp']:.2f}) | {held['p_held_out_vs_bcpp']:.1g} (vs with it: "
            f"{held['p_held_out_vs_paired']:.1g}) |"
        )
    if "ships" in data:
        lines.append(f"\n**Ships:** {data['ships']['why']}")
    return "\n".join(lines)


def _command_rows(root_command: Any) -> list[tuple[str, Any]]:
    """``(path, click command)`` of every leaf command below ``root_command``."""
    rows: list[tuple[str, Any]] = []

    def walk(group, prefix: str) -> None:
        for name, command in sorted(group.commands.items()):
            path = f"{prefix} {name}".strip()
            if hasattr(command, "commands"):  # a group (Typer's click or click's own)
                walk(command, path)
            else:
                rows.append((path, command))

    walk(root_command, "")
    return rows


def cli_grammar_table(root: Path = ROOT) -> str:
    """Command x kind of output (Markdown), read from the ``sandshape`` command line."""
    import typer

    from sandshape.cli import app

    heads = [kind for kind, _ in OUTPUT_KINDS] + ["simulation", "old names (hidden, warn once)"]
    lines = ["| command | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    for path, command in _command_rows(typer.main.get_command(app)):
        shown = {o for p in command.params if not getattr(p, "hidden", False) for o in p.opts}
        cells = [", ".join(f"`{o}`" for o in names if o in shown) for _, names in OUTPUT_KINDS]
        cells.append(", ".join(f"`{o}`" for o in ("--sand", "--robot", "--obs") if o in shown))
        old = [f"`{o}` → `{p.help.removeprefix('Deprecated: use ').rstrip('.')}`"
               for p in command.params if getattr(p, "hidden", False) for o in p.opts]  # fmt: skip
        cells.append(", ".join(old))
        lines.append(f"| `{path}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: Table name -> its generator (``root -> Markdown``).
TABLES: dict[str, Callable[[Path], str]] = {
    "main": main_table,
    "arm": arm_table,
    "intervals": intervals_table,
    "training_seeds": training_seeds_table,
    "cli_grammar": cli_grammar_table,
}

_BLOCK = re.compile(r"(<!-- table:([\w-]+) -->\n)(.*?)(<!-- /table:\2 -->)", re.DOTALL)


def documents(root: Path = ROOT) -> list[Path]:
    """The Markdown files that may quote tables: ``README.md`` and ``docs/*.md``."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def render(text: str, root: Path = ROOT) -> tuple[str, list[str]]:
    """``text`` with every table block regenerated, and the names of the blocks it holds."""
    from sandshape.errors import ConfigError

    names: list[str] = []
    cache: dict[str, str] = {}

    def fill(match: re.Match) -> str:
        name = match.group(2)
        if name not in TABLES:
            raise ConfigError(f"unknown table {name!r}; the tables are " + ", ".join(TABLES))
        names.append(name)
        if name not in cache:
            cache[name] = TABLES[name](root)
        return f"{match.group(1)}{cache[name]}\n{match.group(4)}"

    return _BLOCK.sub(fill, text), names


def drifted(root: Path = ROOT, write: bool = False) -> list[str]:
    """``"file: table"`` for each block whose text differs from its generated table (after
    rewriting them all when ``write``)."""
    found = []
    for path in documents(root):
        if not path.is_file():
            continue
        text = path.read_text()
        new, names = render(text, root)
        if new != text:
            found += [f"{path.relative_to(root)}: {name}" for name in dict.fromkeys(names)
                      if render(_only(text, name), root)[0] != _only(text, name)]  # fmt: skip
            if write:
                from sandshape.atomic import write_text_atomic

                write_text_atomic(path, new)
    return found


def _only(text: str, name: str) -> str:
    """The blocks of table ``name`` in ``text``, joined (to tell which table drifted)."""
    return "\n".join(m.group(0) for m in _BLOCK.finditer(text) if m.group(2) == name)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sandshape.docs_tables",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--check", action="store_true", help="only report tables that differ")
    parser.add_argument("--root", type=Path, default=ROOT, help="the checkout (default: this one)")
    args = parser.parse_args(argv)
    found = drifted(args.root, write=not args.check)
    for entry in found:
        print(f"{'drifted' if args.check else 'rewrote'}: {entry}")
    return 1 if args.check and found else 0


if __name__ == "__main__":
    sys.exit(main())
