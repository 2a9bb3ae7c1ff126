"""
Generate goals and preview them
===============================

Draw two goals of each of the four families (rectangle, L, terraced polygon, fresco fragment)
from one seed, check that they obey the goal rules, and show them on one colour scale. The
same goals come out of ``sandshape goals generate --type all --count 2 --seed 7``.
"""

# %%
# Generate a goal set. Goal ``i`` of a family depends only on ``(seed, family, i)``.
from sandshape.goals import generate_goal_set, goal_rule_violations, sand_config_for
from sandshape.viz import new_figure, plot_height_map

goals = generate_goal_set("all", count=2, seed=7, split="test")
sand = sand_config_for(goals)
print(f"{len(goals)} goals on a {sand.grid_shape} grid of {sand.cell_size * 100:g} cm cells")
for index in range(len(goals)):
    goal = goals[index]
    depth_mm = (sand.h0 - goal.heights.min()) * 1000
    problems = goal_rule_violations(goal.heights, sand)
    print(f"{goal.family:10s} depth {depth_mm:5.1f} mm, rule violations: {problems or 'none'}")

# %%
# Preview them: heights above the box floor [mm], row 0 at the bottom (y up).
lo = goals.heights.min() * 1000
hi = goals.heights.max() * 1000
preview = new_figure((12, 6))
for ax, index in zip(preview.subplots(2, 4).flat, range(len(goals)), strict=True):
    plot_height_map(goals[index].heights, ax, sand, vmin=lo, vmax=hi, colorbar=False)
    ax.set_title(f"{goals[index].family} #{index}", fontsize=9)
preview.tight_layout()
