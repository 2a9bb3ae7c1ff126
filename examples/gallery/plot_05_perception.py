"""
Perceive a rendered depth image
===============================

Render what the depth camera beside the box sees (a numba ray caster over the height field, no
OpenGL) when the sand has been shaped into a goal and the tool stands in it, add the camera's
noise, and rebuild the height map ``H^R`` from the depth points with the same code that reads a
real depth image (``sandshape perceive``). The error against the true heights ``H^P`` sits on
the pit walls and in the cells the tool hides.
"""

# %%
# The scene: the sand shaped like a shipped fresco goal, the tool at the bottom of its pit.
import numpy as np

from sandshape.goals import load_shipped_goals, sand_config_for
from sandshape.perception import (
    Camera,
    DepthRenderer,
    NoiseConfig,
    Occluders,
    PerceptionConfig,
    Reconstructor,
    apply_depth_noise,
)

goals = load_shipped_goals("test")
goal = goals[320]
sand = sand_config_for(goals)
heights = goal.heights[None]  # (B, H, W) [m], B = 1
row, col = np.unravel_index(np.argmin(goal.heights), goal.heights.shape)
tool = np.array([[(col + 0.5) * sand.cell_size, (row + 0.5) * sand.cell_size, heights.min()]])
shapes = Occluders.tool(tool, sand.tool_size, PerceptionConfig().tool_height)

# %%
# Render the full 448 x 252 image, add noise (seeded per box and frame), reconstruct.
camera = Camera.default(sand)
renderer = DepthRenderer(camera, sand, window=False)
clean = renderer.render(heights, shapes)
seeds, frames = np.array([7], np.uint64), np.zeros(1, np.uint64)  # per box: its seed, frame
noisy = apply_depth_noise(clean, NoiseConfig(), seeds, frames)
reconstruction = Reconstructor(renderer.camera, sand)(noisy, shapes)
error_mm = np.abs(reconstruction.heights[0] - heights[0]) * 1000
unseen = ~reconstruction.observed[0]
print(f"image {clean.shape[2]} x {clean.shape[1]} px")
print(f"{np.isfinite(noisy).mean():.0%} of the pixels return a depth (the rest miss the box)")
print(f"|H^R - H^P|: mean {error_mm.mean():.2f} mm, max {error_mm.max():.2f} mm")
print(f"unseen cells (filled with h0): {unseen.sum()} of {unseen.size}")

# %%
# The depth image, the reconstruction and its error.
from sandshape.viz import new_figure, plot_height_map  # noqa: E402

views = new_figure((15, 4))
depth_ax, rebuilt_ax, error_ax = views.subplots(1, 3)
rows, cols = np.nonzero(np.isfinite(noisy[0]))  # crop the image to the pixels that see the box
crop = noisy[0, rows.min() : rows.max() + 1, cols.min() : cols.max() + 1]
image = depth_ax.imshow(crop, cmap="viridis")
depth_ax.set_title("noisy depth image [m], cropped")
depth_ax.set_axis_off()
views.colorbar(image, ax=depth_ax, shrink=0.7)
lo, hi = heights.min() * 1000, sand.h0 * 1000 + 2
plot_height_map(reconstruction.heights[0], rebuilt_ax, sand, title="H^R", vmin=lo, vmax=hi)
plot_height_map(reconstruction.heights[0] - heights[0], error_ax, sand, title="H^R - H^P")
views.tight_layout()
