import numpy as np
import pytest

from sandshape.env import EnvConfig
from sandshape.env.episodes import paired_episode, placed_goal
from sandshape.episodes import metrics
from sandshape.episodes.run import rollout
from sandshape.episodes.strategy import EpisodeBatch
from sandshape.errors import ConfigError
from sandshape.goals import default_goal_set_path, goal_mask, load_goal_set
from sandshape.planners.mpc import PRESETS, MpcConfig, MpcStrategy
from sandshape.planners.mpc.model import goal_area_error_mm
from sandshape.planners.mpc.strategy import seek_goal

ENV = EnvConfig()
H0 = ENV.sand.h0
# small budgets: these tests check behaviour, not the tuned quality
SMALL = MpcConfig(horizon=3, samples=12, iters=2, elites=3)


@pytest.fixture(scope="module")
def shipped():
    return load_goal_set(default_goal_set_path("test"))


def _batch(goals, goal_indices, seed=0) -> EpisodeBatch:
    """Paired-style episodes on the given goals (placement and start from ``(seed, k)``)."""
    specs = [paired_episode(seed, k, len(goals), ENV) for k in range(len(goal_indices))]
    placed = np.stack(
        [
            placed_goal(goals, type(spec)(int(g), spec.shift, spec.ee_start), ENV)
            for spec, g in zip(specs, goal_indices, strict=True)
        ]
    )
    return EpisodeBatch(
        placed,
        goal_mask(placed, H0),
        np.stack([s.ee_start for s in specs]),
        ENV,
        tuple(np.random.default_rng([seed, k, 7]) for k in range(len(goal_indices))),
    )


class Recording(MpcStrategy):
    """MPC that records where it commands the tool to go."""

    def reset(self, batch, obs):
        super().reset(batch, obs)
        self.targets, self.actions = [], []

    def act(self, obs):
        pos = self._get_state().tool_pos
        actions = super().act(obs)
        self.actions.append(actions.copy())
        self.targets.append(pos + actions * ENV.max_delta)
        return actions


def _one_per_family(goals) -> list[int]:
    families = np.asarray(goals.families)
    return [int(np.flatnonzero(families == family)[0]) for family in np.unique(families)]


def test_improves_on_doing_nothing_on_every_family_and_stays_in_the_workspace(shipped):
    indices = _one_per_family(shipped)
    batch = _batch(shipped, indices)
    strategy = Recording(SMALL)
    result = rollout(strategy, batch)
    flat = np.full_like(batch.goals, H0)
    before = metrics.height_diff_mm(batch.goals, flat, batch.goal_masks)
    after = metrics.height_diff_mm(batch.goals, result.final, batch.goal_masks)
    assert (after < 0.7 * before).all(), (before, after)
    targets, actions = np.stack(strategy.targets), np.stack(strategy.actions)
    assert np.abs(actions).max() <= 1.0
    half = np.asarray(ENV.sand.tool_size) / 2
    box = np.asarray(ENV.sand.box_size)
    assert (targets[..., :2] >= half - 1e-12).all()
    assert (targets[..., :2] <= box - half + 1e-12).all()
    assert (targets[..., 2] >= -1e-12).all()
    assert (targets[..., 2] <= ENV.workspace_height + 1e-12).all()


def test_stops_by_itself_and_leaves_the_sand(shipped):
    batch = _batch(shipped, [0, 150, 250])
    strategy = MpcStrategy(SMALL)
    result = rollout(strategy, batch)
    assert (strategy.horizon == SMALL.max_steps).all()
    # stopped for good, and out of the sand for three steps well before the cap
    assert strategy.stopped.all()
    executed = metrics.execution_steps(result.in_sand, result.horizon)
    assert (executed > 0).all()
    assert (executed < SMALL.max_steps - 5).all(), executed
    assert not result.in_sand[:, -3:].any()
    # once out for the Execution metric's three steps, it never comes back: the metric counts
    # all of its work
    steps = np.arange(1, result.in_sand.shape[1] + 1)
    np.testing.assert_array_equal(np.where(result.in_sand, steps, 0).max(axis=1), executed)


def test_deterministic_for_a_seed_and_the_same_alone_or_in_a_batch(shipped):
    batch = _batch(shipped, [3, 120, 220])
    first = rollout(MpcStrategy(SMALL), batch)
    again = rollout(MpcStrategy(SMALL), _batch(shipped, [3, 120, 220]))
    np.testing.assert_array_equal(first.final, again.final)
    # fresh generators: the batch above has drawn from its own
    fresh = _batch(shipped, [3, 120, 220])
    alone = EpisodeBatch(
        fresh.goals[1:2], fresh.goal_masks[1:2], fresh.ee_start[1:2], ENV, fresh.rngs[1:2]
    )
    single = rollout(MpcStrategy(SMALL), alone)
    np.testing.assert_array_equal(single.final[0], first.final[1])
    other_seed = rollout(MpcStrategy(SMALL), _batch(shipped, [3, 120, 220], seed=5))
    assert not np.array_equal(other_seed.final, first.final)


def test_needs_the_observations_or_for_the_oracle_the_simulator():
    batch = EpisodeBatch(
        np.full((1, 32, 32), H0), np.zeros((1, 32, 32), bool), np.zeros((1, 3)), ENV, ()
    )
    with pytest.raises(RuntimeError, match="bind_observed"):
        MpcStrategy().reset(batch, {})
    with pytest.raises(RuntimeError, match="bind_sim"):
        MpcStrategy(MpcConfig(oracle=True)).reset(batch, {})


class Blindfolded(MpcStrategy):
    """MPC whose handle on the true sand fails when it is read."""

    def bind_sim(self, get_state):
        def refuse():
            raise AssertionError("the default MPC read the true simulator state")

        super().bind_sim(refuse)


def test_default_plans_on_the_observation_and_the_oracle_on_the_true_state(shipped):
    """Without the oracle MPC never reads the simulator; on the privileged heights (which are
    the true ones) it still does about as well as the oracle, which plans on the simulator's
    full state."""
    observed = rollout(Blindfolded(SMALL), _batch(shipped, [0, 150, 250]))
    oracle_config = MpcConfig(horizon=3, samples=12, iters=2, elites=3, oracle=True)
    oracle = rollout(MpcStrategy(oracle_config), _batch(shipped, [0, 150, 250]))
    batch = _batch(shipped, [0, 150, 250])
    mine = metrics.height_diff_mm(batch.goals, observed.final, batch.goal_masks)
    theirs = metrics.height_diff_mm(batch.goals, oracle.final, batch.goal_masks)
    start = metrics.height_diff_mm(batch.goals, observed.start, batch.goal_masks)
    assert (mine < 0.7 * start).all() and (theirs < 0.7 * start).all()
    assert abs(mine.mean() - theirs.mean()) < 0.5 * theirs.mean()
    with pytest.raises(AssertionError, match="true simulator state"):
        rollout(Blindfolded(oracle_config), _batch(shipped, [0]))


def test_presets_fill_what_is_not_given_and_options_override():
    assert MpcConfig().horizon == PRESETS["default"]["horizon"]
    fast = MpcConfig(preset="fast")
    assert (fast.horizon, fast.samples, fast.iters) == tuple(
        PRESETS["fast"][k] for k in ("horizon", "samples", "iters")
    )
    assert fast.rollouts_per_decision < MpcConfig().rollouts_per_decision
    assert MpcConfig(preset="fast", samples=50).samples == 50


@pytest.mark.parametrize(
    "options",
    [
        {"preset": "slow"},
        {"horizon": 0},
        {"samples": 8, "elites": 9},
        {"min_std": 0.0},
        {"smoothing": 1.0},
        {"stop_tol_mm": -1.0},
        {"overdig": -0.01},
    ],
)
def test_impossible_options_are_config_errors(options):
    with pytest.raises(ConfigError):
        MpcConfig(**options)


def test_seek_goal_heads_for_the_sand_left_to_remove_at_goal_depth():
    goals = np.full((1, 32, 32), H0)
    goals[0, 10:14, 20:24] = H0 - 0.01
    masks = goals < H0 - 1e-4
    heights = np.full_like(goals, H0)
    heights[0, 10:14, 22:24] = H0 - 0.01  # the right half is done
    pos = np.array([[0.05, 0.05, 0.07]])
    actions = seek_goal(pos, heights, goals, masks, 6, 0.04, 0.01, (2, 2), 0.005)
    path = pos + np.cumsum(actions, axis=1)[0] * 0.04
    # a 2 x 2 window over the left half: columns 20-21, between rows 10-13, at goal depth
    np.testing.assert_allclose(path[-1, 0], 0.21)
    assert 0.11 <= path[-1, 1] <= 0.13
    np.testing.assert_allclose(path[-1, 2], H0 - 0.01)
    # it travels above the sand and only sinks over the target
    over = np.isclose(path[:, 0], 0.21) & (np.abs(path[:, 1] - path[-1, 1]) < 1e-9)
    assert (path[~over, 2] >= H0 + 0.005 - 1e-12).all()
    assert np.abs(actions).max() <= 1.0


def test_goal_area_error_reads_like_height_diff_without_piles():
    goals = np.full((1, 32, 32), H0)
    goals[0, :4, :4] = H0 - 0.004
    masks = goals < H0 - 1e-4
    heights = np.full_like(goals, H0)
    # the flat bed is the full goal depth off on each of the 16 goal cells
    np.testing.assert_allclose(goal_area_error_mm(goals, heights, masks, H0), [4.0])
    heights[0, 20, 20] = H0 + 0.01  # a pile outside costs nothing here
    heights[0, 21, 21] = H0 - 0.0016  # a dip outside does: 1.6 mm over 16 goal cells
    np.testing.assert_allclose(goal_area_error_mm(goals, heights, masks, H0), [4.1])


@pytest.mark.slow
def test_plan_command_runs_mpc_and_plots_the_executed_path(tmp_path):
    import json

    from typer.testing import CliRunner

    from sandshape.cli import app

    goal = np.full((32, 32), H0)
    goal[12:18, 12:17] = H0 - 0.005  # one step, within the angle of repose
    np.save(tmp_path / "goal.npy", goal)
    runner = CliRunner()
    args = [
        "plan",
        str(tmp_path / "goal.npy"),
        "--method",
        "mpc",
        "--out",
        str(tmp_path / "p.json"),
    ]
    refused = runner.invoke(app, args)
    assert refused.exit_code != 0 and "--simulate" in refused.output
    done = runner.invoke(app, [*args, "--simulate", "--plot", str(tmp_path / "p.png")])
    assert done.exit_code == 0, done.output
    record = json.loads((tmp_path / "p.json").read_text())
    assert record["method"] == "mpc" and record["execution_steps"] > 0
    assert len(record["tool_path"]) == record["steps"] + 1  # the start, then every step
    assert record["steps"] >= record["execution_steps"]
    assert (tmp_path / "p.png").stat().st_size > 0
