import numpy as np

from sandshape.env import EnvConfig
from sandshape.episodes.strategy import EpisodeBatch
from sandshape.planners import RandomStrategy


def _batch(seed: int) -> EpisodeBatch:
    goal = np.full((2, 32, 32), 0.06)
    goal[:, 12:18, 12:18] = 0.055
    mask = goal < 0.06 - 1e-4
    return EpisodeBatch(
        goal,
        mask,
        np.zeros((2, 3)),
        EnvConfig(),
        tuple(np.random.default_rng([seed, b]) for b in range(2)),
    )


def test_rand_starts_at_the_surface_over_a_goal_cell():
    batch = _batch(0)
    starts = RandomStrategy().start_positions(batch)
    np.testing.assert_allclose(starts[:, 2], 0.06)
    cols, rows = (starts[:, 0] / 0.01).astype(int), (starts[:, 1] / 0.01).astype(int)
    assert batch.goal_masks[np.arange(2), rows, cols].all()


def test_rand_acts_uniformly_for_forty_steps_and_is_reproducible():
    strategy_a, strategy_b = RandomStrategy(), RandomStrategy()
    strategy_a.reset(_batch(3), {})
    strategy_b.reset(_batch(3), {})
    assert (strategy_a.horizon == 40).all()
    actions = np.stack([strategy_a.act({}) for _ in range(40)])
    np.testing.assert_array_equal(actions, np.stack([strategy_b.act({}) for _ in range(40)]))
    assert actions.min() >= -1 and actions.max() <= 1
    assert abs(actions.mean()) < 0.15 and actions.std() > 0.5
