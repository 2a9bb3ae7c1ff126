"""``sandshape demo``: one stroke through the sand (press, plough, lift), drawn to a PNG."""

from __future__ import annotations

from pathlib import Path

import typer

from sandshape.commands import check_seed, report_created, user_errors
from sandshape.errors import ConfigError


@user_errors
def demo(
    out: Path = typer.Option(
        Path("sandshape-demo.png"),
        "--out",
        help="Figure to write; the suffix picks the format (.png, .pdf, .svg, ...).",
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the stroke's random start offset."),
    depth_mm: float = typer.Option(
        25.0, "--depth", help="Tool bottom below the flat sand surface [mm]."
    ),
    length_cm: float = typer.Option(16.0, "--length", help="Length of the stroke [cm]."),
) -> None:
    """Press the tool into a flat bed, plough a straight line and lift: trench, berm, walls."""
    import numpy as np

    from sandshape.atomic import Output, created_folders, prepare_outputs
    from sandshape.sim import SandConfig, SandSim
    from sandshape.viz import new_figure, plot_cross_section, plot_height_map, save_figure

    check_seed(seed)
    paths = prepare_outputs([Output("--out", out, kind="figure")])
    new_folders = created_folders([paths["--out"]])

    config = SandConfig()
    box_x, box_y = config.box_size
    depth = depth_mm / 1000.0
    length = length_cm / 100.0
    if not 0.0 < depth <= config.h0:
        raise ConfigError(f"--depth must lie in (0, {config.h0 * 1000:.0f}] mm, got {depth_mm}")
    if not 0.0 < length <= box_x - 0.08:
        raise ConfigError(f"--length must lie in (0, {(box_x - 0.08) * 100:.0f}] cm")
    rng = np.random.default_rng(seed)
    x0 = (box_x - length) / 2 + rng.uniform(-0.01, 0.01)
    y0 = box_y / 2 + rng.uniform(-0.02, 0.02)
    z = config.h0 - depth
    above = config.h0 + 0.03

    sim = SandSim(config, batch_size=1)
    before = sim.heights[0].copy()
    volume0 = sim.volume()[0]
    sim.step(np.array([[x0, y0, above]]))  # place above the sand
    sim.step(np.array([[x0, y0, z]]))  # press down
    n_moves = max(1, int(np.ceil(length / 0.04)))  # 4 cm per step, like the environment
    for x in np.linspace(x0, x0 + length, n_moves + 1)[1:]:
        sim.step(np.array([[x, y0, z]]))
    during = sim.heights[0].copy()
    mask = sim.tool_mask()[0]
    x_end = x0 + length
    sim.step(np.array([[x_end, y0, above]]))  # lift
    after = sim.heights[0].copy()

    drift = abs(sim.volume()[0] - volume0) / volume0
    slope_deg = max_slope_deg(after, config.cell_size)
    row = int(y0 / config.cell_size)
    column = int((x0 + length / 2) / config.cell_size)

    figure = new_figure((11.0, 8.0))
    axes = figure.subplots(2, 3)
    vmin = min(before.min(), during.min(), after.min()) * 1000.0
    vmax = max(before.max(), during.max(), after.max()) * 1000.0
    plot_height_map(before, axes[0, 0], config, title="before", vmin=vmin, vmax=vmax)
    plot_height_map(
        during, axes[0, 1], config, mask, title="end of stroke (tool outlined)", vmin=vmin,
        vmax=vmax,
    )  # fmt: skip
    plot_height_map(after, axes[0, 2], config, title="after lifting", vmin=vmin, vmax=vmax)
    plot_cross_section(
        axes[1, 0], [during, after], config, row=row, labels=["end of stroke", "after"],
        tool=(x_end, z, config.tool_size[0]),
    )  # fmt: skip
    plot_cross_section(axes[1, 1], [after], config, column=column, labels=["after"])
    axes[1, 1].set_title("across the trench (walls at repose)")
    axes[1, 2].set_axis_off()
    axes[1, 2].text(
        0.0,
        0.9,
        "\n".join(
            [
                f"stroke: {length_cm:.0f} cm at {depth_mm:.0f} mm depth",
                f"trench (min after): {after.min() * 1000:.1f} mm",
                f"berm (max after): {after.max() * 1000:.1f} mm",
                f"volume drift: {drift:.1e}",
                f"max slope: {slope_deg:.1f} deg (repose {config.repose_angle_deg:.0f})",
            ]
        ),
        va="top",
        family="monospace",
    )
    figure.tight_layout()
    path = save_figure(figure, paths["--out"], dpi=100)
    typer.echo(f"wrote {path}")
    report_created(new_folders)
    typer.echo(f"volume drift {drift:.1e}, max slope {slope_deg:.1f} deg")


def max_slope_deg(heights, cell_size: float) -> float:
    """Steepest neighbour slope of a height map [deg], diagonals at their true spacing."""
    import numpy as np

    steepest = 0.0
    for shifted_a, shifted_b, run in (
        (heights[:, 1:], heights[:, :-1], cell_size),
        (heights[1:, :], heights[:-1, :], cell_size),
        (heights[1:, 1:], heights[:-1, :-1], np.sqrt(2.0) * cell_size),
        (heights[1:, :-1], heights[:-1, 1:], np.sqrt(2.0) * cell_size),
    ):
        steepest = max(steepest, float(np.abs(shifted_a - shifted_b).max()) / run)
    return float(np.degrees(np.arctan(steepest)))
