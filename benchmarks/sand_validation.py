"""Validation of the sand model against analytic references; writes ``docs/sand_validation.png``.

Four checks, each beside its reference:

- trench cross-sections of 16 cm strokes cut 5-30 mm deep with a 2 cm tool, against the
  collapse of a ``w x d`` rectangular cut whose displaced sand lies beside it as two levees of
  repose shape, settled to the angle of repose in the continuum limit (a 1-D sandpile on a
  0.25 mm grid);
- a 3 cm press: the rim volume (all pressed sand, the model being incompressible by default)
  and the pit left after lifting, against the pressed volume;
- the pile of a collapsed column along the axes and diagonals, against the repose cone (slope
  ``tan 30 deg``; height of a cone of the same volume);
- grid convergence of a 25 mm stroke at 10, 5 and 2.5 mm cells.

Usage: ``python benchmarks/sand_validation.py [--out docs/sand_validation.png]``. Prints a
markdown table; the last line is ``max_angle_error_deg=... grid_spread_depth=...``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sandshape.sim import SandConfig, SandSim, relax  # noqa: E402
from sandshape.sim.probes import box, stroke  # noqa: E402

CUTS_MM = (5, 10, 20, 30)
TOOL = 0.02  # m
THETA = 30.0  # deg


def reference_trench(depth: float, width: float = TOOL, dx: float = 2.5e-4, half: float = 0.1):
    """Half cross-section ``(x, z)`` [m] of a ``width x depth`` cut with its sand as two repose
    levees beside it, settled to the angle of repose (continuum limit: a 1-D sandpile)."""
    t = math.tan(math.radians(THETA))
    x = (np.arange(int(half / dx)) + 0.5) * dx
    z = np.where(x < width / 2, -depth, 0.0)
    crest = math.sqrt(width * depth / 2 * t)  # a 30 deg triangle holding half the cut
    z += np.clip(crest - np.abs(x - (width / 2 + crest / t)) * t, 0.0, None)
    full = np.concatenate([z[::-1], z])
    limit = dx * t
    for _ in range(1_000_000):
        d = np.diff(full)
        unstable = np.abs(d) > limit + 1e-12
        if not unstable.any():
            break
        # symmetric (Jacobi) flows; a third of the excess keeps a cell in two pairs stable
        flow = np.where(unstable, (np.abs(d) - limit) * np.sign(d) / 3.0, 0.0)
        full[:-1] += flow
        full[1:] -= flow
    return x, full[len(z) :]


def cross_section(heights: np.ndarray, config: SandConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(offset, height - h0)`` [m] across the middle of a stroke along x through the centre."""
    rows, cols = heights.shape
    y = (np.arange(rows) + 0.5) * config.cell_size - config.box_size[1] / 2
    return y, heights[:, cols // 2] - config.h0


def press(config: SandConfig, depth: float = 0.03) -> dict:
    """Press the tool ``depth`` into the bed at the centre, then lift it out."""
    sim = SandSim(config, 1)
    x, y = np.array(config.box_size) / 2
    sim.step(np.array([[x, y, config.h0 + 0.02]]))
    sim.step(np.array([[x, y, config.h0 - depth]]))
    pressed = sim.heights[0].copy()
    sim.step(np.array([[x, y, config.h0 + 0.05]]))
    lifted = sim.heights[0].copy()
    c2 = config.cell_size**2
    return {
        "pressed": pressed,
        "lifted": lifted,
        "volume_pressed": TOOL * TOOL * depth,
        "rim": float(np.clip(pressed - config.h0, 0, None).sum() * c2),
        "pit_depth": float(config.h0 - lifted.min()),
        "pit_volume": float(np.clip(config.h0 - lifted, 0, None).sum() * c2),
    }


def column_pile(cell: float) -> tuple[np.ndarray, SandConfig, float]:
    """A 5 x 5 cm column 15 cm tall collapsed on its own; the pile and its volume [m^3]."""
    n = int(round(0.5 / cell)) + 1
    config = SandConfig(grid_shape=(n, n), cell_size=cell, max_height=0.5)
    heights = np.zeros((n, n))
    m, r = n // 2, int(round(0.02 / cell))
    heights[m - r : m + r + 1, m - r : m + r + 1] = 0.15
    return relax(heights, None, config), config, float(heights.sum() * cell * cell)


def flank_angle(profile: np.ndarray, spacing: float) -> float:
    """Angle [deg] of a line fitted to the part of a falling profile between 15 and 85 %."""
    top = profile[0]
    flank = np.nonzero((profile < 0.85 * top) & (profile > 0.15 * top))[0]
    slope = -np.polyfit(flank * spacing, profile[flank], 1)[0]
    return float(np.degrees(np.arctan(slope)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/sand_validation.png"))
    args = parser.parse_args()
    rows = []
    fig, axes = plt.subplots(2, 2, figsize=(13, 9))

    # 1. trenches
    ax = axes[0, 0]
    fine, coarse = box(0.0025), box(0.01)
    colours = plt.cm.viridis(np.linspace(0, 0.85, len(CUTS_MM)))
    for cut, colour in zip(CUTS_MM, colours, strict=True):
        d = cut / 1000
        t_fine, t_coarse = stroke(fine, d), stroke(coarse, d)
        x_ref, z_ref = reference_trench(d)
        ref_depth = -z_ref[0]
        ref_mean = -z_ref[x_ref < TOOL / 2].mean()
        y, z = cross_section(t_fine.heights, fine)
        ax.plot(y * 1000, z * 1000, color=colour, label=f"{cut} mm cut (2.5 mm cells)")
        yc, zc = cross_section(t_coarse.heights, coarse)
        ax.plot(yc * 1000, zc * 1000, "o", color=colour, ms=3)
        xs = np.concatenate([-x_ref[::-1], x_ref])
        ax.plot(xs * 1000, np.concatenate([z_ref[::-1], z_ref]) * 1000, "--", color=colour, lw=1)
        rows.append(
            (
                f"trench {cut} mm cut: centre / mean over the tool width",
                f"{ref_depth * 1000:.1f} / {ref_mean * 1000:.1f} mm",
                f"{t_fine.depth * 1000:.1f} / {t_fine.mean_depth * 1000:.1f} mm",
                f"- / {t_coarse.mean_depth * 1000:.1f} mm",
            )
        )
    ax.set(xlim=(-60, 60), xlabel="across the stroke [mm]", ylabel="height - h0 [mm]")
    ax.set_title("16 cm strokes, 2 cm tool: lines 2.5 mm cells, dots 1 cm, dashed reference")
    ax.legend(fontsize=7)

    # 2. press rim and pit
    ax = axes[0, 1]
    for cell, style in ((0.0025, "-"), (0.01, "o-")):
        config = box(cell, 0.32)
        result = press(config)
        y, z = cross_section(result["pressed"], config)
        ax.plot(y * 1000, z * 1000, style, ms=3, label=f"pressed 3 cm, {cell * 1000:g} mm cells")
        y, z = cross_section(result["lifted"], config)
        ax.plot(y * 1000, z * 1000, style, ms=3, alpha=0.6, label="after lifting")
        rows.append(
            (
                f"press rim volume ({cell * 1000:g} mm cells)",
                f"{result['volume_pressed'] * 1e6:.2f} cm^3 (pressed)",
                f"{result['rim'] * 1e6:.2f} cm^3",
                "",
            )
        )
        rows.append(
            (
                f"pit after lifting ({cell * 1000:g} mm cells)",
                "< 30 mm, walls at 30 deg",
                f"{result['pit_depth'] * 1000:.1f} mm deep, {result['pit_volume'] * 1e6:.2f} cm^3",
                "",
            )
        )
    ax.set(xlim=(-70, 70), xlabel="across the press [mm]", ylabel="height - h0 [mm]")
    ax.set_title("press rim (tool in) and pit (lifted out)")
    ax.legend(fontsize=7)

    # 3. pile angle
    ax = axes[1, 0]
    worst = 0.0
    for cell in (0.01, 0.005):
        pile, config, volume = column_pile(cell)
        m = pile.shape[0] // 2
        k = np.arange(m)
        profiles = {
            "axis": (pile[m, m:], cell),
            "diagonal": (pile[m + k, m + k], cell * math.sqrt(2)),
        }
        angles = []
        for name, (profile, spacing) in profiles.items():
            angle = flank_angle(profile, spacing)
            worst = max(worst, abs(angle - THETA))
            angles.append(f"{name} {angle:.2f} deg")
            ax.plot(np.arange(len(profile)) * spacing * 1000, profile * 1000, ".-", ms=3,
                    label=f"{name}, {cell * 1000:g} mm cells")  # fmt: skip
        cone_height = (3 * volume * math.tan(math.radians(THETA)) ** 2 / math.pi) ** (1 / 3)
        rows.append(
            (
                f"pile angle ({cell * 1000:g} mm cells)",
                "30.00 deg",
                ", ".join(angles),
                f"peak {pile.max() * 1000:.1f} mm (cone {cone_height * 1000:.1f} mm)",
            )
        )
    r = np.linspace(0, 0.12, 50)
    ax.plot(r * 1000, (cone_height - r * math.tan(math.radians(THETA))).clip(0) * 1000, "k--",
            label="repose cone, same volume")  # fmt: skip
    ax.set(xlabel="from the apex [mm]", ylabel="height [mm]", xlim=(0, 120))
    ax.set_title("collapsed 5 x 5 x 15 cm column")
    ax.legend(fontsize=7)

    # 4. grid convergence
    ax = axes[1, 1]
    cells = (0.01, 0.005, 0.0025)
    trenches = [stroke(box(cell), 0.025) for cell in cells]
    depth = np.array([t.depth for t in trenches]) * 1000
    mean_depth = np.array([t.mean_depth for t in trenches]) * 1000
    berm = np.array([t.berm for t in trenches]) * 1e6
    ax.plot(np.array(cells) * 1000, depth, "o-", label="centre-line depth [mm]")
    ax.plot(np.array(cells) * 1000, mean_depth, "^-", label="mean depth over the tool [mm]")
    ax.plot(np.array(cells) * 1000, berm, "s-", label="berm volume [cm^3]")
    ax.axhline(-reference_trench(0.025)[1][0] * 1000, color="C0", ls="--", lw=1,
               label="reference depth")  # fmt: skip
    ax.set(xlabel="cell size [mm]", xscale="log", title="25 mm stroke on three grids")
    ax.set_xticks([2.5, 5, 10], ["2.5", "5", "10"])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.legend(fontsize=7)
    spread_depth = mean_depth.max() / mean_depth.min() - 1
    spread_centre = depth.max() / depth.min() - 1
    spread_berm = berm.max() / berm.min() - 1
    rows.append(
        (
            "25 mm stroke: mean depth at 10 / 5 / 2.5 mm cells",
            "agree within 15 %",
            " / ".join(f"{v:.1f}" for v in mean_depth) + f" mm (spread {100 * spread_depth:.0f} %)",
            "",
        )
    )
    rows.append(
        (
            "25 mm stroke: centre-line depth at 10 / 5 / 2.5 mm cells",
            "agree within 15 %",
            " / ".join(f"{v:.1f}" for v in depth) + f" mm (spread {100 * spread_centre:.0f} %)",
            "1 cm cells do not resolve the centre of a 2 cm trench",
        )
    )
    rows.append(
        (
            "25 mm stroke: berm at 10 / 5 / 2.5 mm cells",
            "agree within 15 %",
            " / ".join(f"{v:.1f}" for v in berm) + f" cm^3 (spread {100 * spread_berm:.0f} %)",
            "",
        )
    )

    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}\n")
    print("| check | reference | sandshape (fine grid) | sandshape (1 cm cells) / note |")
    print("|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(row) + " |")
    print(f"\nmax_angle_error_deg={worst:.2f} grid_spread_depth={spread_depth:.3f}")


if __name__ == "__main__":
    main()
