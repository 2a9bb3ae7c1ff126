"""Goal height maps: goals and goal sets, files, generators, viability, placement."""

from sandshape.goals.box import check_goals_fit, sand_config_for
from sandshape.goals.fresco import fragment_goal_from_mesh, procedural_fresco_heights
from sandshape.goals.goal import (
    FAMILIES,
    GOAL_MASK_TOL,
    MAX_SHIFT,
    PLACEMENT_WINDOW,
    Goal,
    GoalSet,
    goal_mask,
    place_goal,
    random_shift,
)
from sandshape.goals.io import (
    load_goal,
    load_goal_set,
    save_goal,
    save_goal_set,
)
from sandshape.goals.shapes import (
    GENERATED_FAMILIES,
    generate_goal,
    generate_goal_set,
    goal_seed,
)
from sandshape.goals.shipped import default_goal_set_path, load_shipped_goals
from sandshape.goals.viability import (
    MAX_GOAL_DEPTH,
    MAX_GOAL_EXTENT,
    NotViableWarning,
    ViabilityReport,
    goal_rule_violations,
    is_single_stroke,
    is_viable,
    make_viable,
    viability_report,
)

__all__ = [
    "FAMILIES",
    "GENERATED_FAMILIES",
    "GOAL_MASK_TOL",
    "MAX_GOAL_DEPTH",
    "MAX_GOAL_EXTENT",
    "MAX_SHIFT",
    "PLACEMENT_WINDOW",
    "Goal",
    "GoalSet",
    "NotViableWarning",
    "ViabilityReport",
    "check_goals_fit",
    "default_goal_set_path",
    "fragment_goal_from_mesh",
    "generate_goal",
    "generate_goal_set",
    "goal_mask",
    "goal_rule_violations",
    "goal_seed",
    "is_single_stroke",
    "is_viable",
    "load_goal",
    "load_goal_set",
    "load_shipped_goals",
    "make_viable",
    "place_goal",
    "procedural_fresco_heights",
    "random_shift",
    "save_goal",
    "sand_config_for",
    "save_goal_set",
    "viability_report",
]
