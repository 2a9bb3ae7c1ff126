"""``sandshape perceive``: a real depth image + calibration -> the sand's height map (.npy)."""

from __future__ import annotations

from pathlib import Path

import typer

from sandshape.commands import report_created, user_errors


@user_errors
def perceive(
    depth: Path = typer.Argument(..., help="Depth image: 16-bit PNG in mm, or .npy in metres."),
    intrinsics: Path = typer.Option(
        ..., "--intrinsics", help="Intrinsics: JSON, or ROS CameraInfo / calibration YAML."
    ),
    extrinsics: Path = typer.Option(
        ..., "--extrinsics", help="Camera pose in the box frame (JSON)."
    ),
    out: Path = typer.Option(Path("heights.npy"), "--out", help="Height map to write (.npy, m)."),
    plot: Path = typer.Option(None, "--plot", help="Also draw depth and height map to this PNG."),
    rows: int = typer.Option(32, "--rows", help="Grid rows (y)."),
    cols: int = typer.Option(32, "--cols", help="Grid columns (x)."),
    cell_size: float = typer.Option(0.01, "--cell-size", help="Cell edge [m]."),
    h0: float = typer.Option(0.06, "--h0", help="Flat-bed height [m] (the constant fill)."),
    binning: str = typer.Option("mean", "--bin", help="Cell height: mean, min or max."),
    fill: str = typer.Option(
        "constant", "--fill", help="Empty cells: constant (h0), nearest or interpolate."
    ),
    near: float = typer.Option(0.3, "--near", help="Nearest valid depth [m]."),
    far: float = typer.Option(1.0, "--far", help="Farthest valid depth [m]."),
    depth_scale: float = typer.Option(
        0.001, "--depth-scale", help="Metres per unit of a 16-bit PNG."
    ),
    edge_filter: float = typer.Option(
        0.01, "--edge-filter", help="Drop pixels with a depth jump above this [m]; 0: keep all."
    ),
    tool: str = typer.Option(
        None,
        "--tool",
        help="Tool bottom centre 'x,y,z' [m, box frame]: its points are not sand.",
    ),
    tool_size: str = typer.Option(
        "0.02,0.02,0.15", "--tool-size", help="Tool box 'x,y,z' extent [m]."
    ),
) -> None:
    """Rebuild the sand's height map from one depth image of a camera beside the box."""
    import numpy as np

    from sandshape.atomic import Output, all_or_none, atomic_write, created_folders, prepare_outputs
    from sandshape.errors import ConfigError
    from sandshape.perception import Binning, Camera, Fill, Occluders, Reconstructor
    from sandshape.perception.io import (
        PerceptionInputError,
        read_depth,
        read_intrinsics,
        read_pose,
    )
    from sandshape.sim import SandConfig

    # Every output is checked, and its folders made, before the work; inputs are only read.
    paths = prepare_outputs(
        [Output("--out", out, suffixes=(".npy",)), Output("--plot", plot, kind="figure")],
        {"DEPTH": depth, "--intrinsics": intrinsics, "--extrinsics": extrinsics},
    )
    new_folders = created_folders([paths.get("--out"), paths.get("--plot")])
    try:
        bin_mode, fill_mode = Binning(binning), Fill(fill)
    except ValueError:
        raise ConfigError(
            f"--bin must be mean, min or max and --fill constant, nearest or interpolate; got "
            f"{binning!r}, {fill!r}"
        ) from None
    from sandshape.goals.io import MAX_GOAL_CELLS

    if not (min(rows, cols) >= 1 and rows * cols <= MAX_GOAL_CELLS):
        raise ConfigError(
            f"--rows {rows} --cols {cols}: the grid must have 1 to {MAX_GOAL_CELLS} cells "
            "(256 x 256)"
        )
    sand = SandConfig(grid_shape=(rows, cols), cell_size=cell_size, h0=h0)
    robot = None
    if tool is not None:
        pos, size = _triple("--tool", tool), _triple("--tool-size", tool_size)
        if not min(size) > 0:
            raise ConfigError(f"--tool-size must be three sizes > 0 m, got {tool_size!r}")
        robot = Occluders.tool(np.array([pos]), (size[0], size[1]), size[2])
    if not edge_filter >= 0:
        raise ConfigError(f"--edge-filter must be >= 0 m, got {edge_filter}")
    image = read_depth(depth, depth_scale)
    camera = Camera(read_intrinsics(intrinsics), read_pose(extrinsics), near, far)
    k = camera.intrinsics
    if image.shape != (k.height, k.width):
        raise PerceptionInputError(
            f"{depth}: image is {image.shape[1]} x {image.shape[0]} px but the intrinsics say "
            f"{k.width} x {k.height}"
        )
    camera.box_window(sand, sand.max_height)  # raises when the box is not in view at all
    reconstructor = Reconstructor(
        camera, sand, bin_mode, fill_mode, edge_filter=edge_filter if edge_filter > 0 else None
    )
    result = reconstructor(image[None], robot)
    observed = result.observed[0]
    valid = int(np.isfinite(image).sum())
    if not observed.any():
        raise PerceptionInputError(
            f"{depth}: none of the {valid} valid depth pixels lands on the "
            f"{sand.box_size[0]:.2f} x {sand.box_size[1]:.2f} m box; check the extrinsics "
            "(camera pose in the box frame) and the depth units"
        )
    heights = result.heights[0]
    with all_or_none():  # the height map and its plot, or neither
        with atomic_write(paths["--out"]) as handle:
            np.save(handle, heights)
        if plot is not None:
            _plot(paths["--plot"], image, heights, observed, sand)
    typer.echo(
        f"wrote {paths['--out']}: {rows} x {cols} cells, {int(observed.sum())} observed "
        f"({100.0 * observed.mean():.1f} %, the rest filled: {fill_mode.value}), heights "
        f"{heights.min() * 1000:.1f} to {heights.max() * 1000:.1f} mm"
    )
    if plot is not None:
        typer.echo(f"wrote {paths['--plot']}")
    report_created(new_folders)


def _triple(flag: str, text: str) -> tuple[float, float, float]:
    import math

    from sandshape.errors import ConfigError

    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ConfigError(f"{flag} must be three numbers 'x,y,z' in metres, got {text!r}")
    return values  # type: ignore[return-value]


def _plot(path: Path, image, heights, observed, sand) -> Path:
    from sandshape.viz import new_figure, plot_height_map, save_figure

    figure = new_figure((11.0, 4.5))
    left, right = figure.subplots(1, 2)
    shown = left.imshow(image * 1000.0, cmap="magma")
    left.set_title("depth [mm]")
    figure.colorbar(shown, ax=left)
    plot_height_map(heights, right, sand, ~observed, title="height map (unseen cells outlined)")
    figure.tight_layout()
    return save_figure(figure, path)
