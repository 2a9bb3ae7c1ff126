"""The episode layer: one draw, one rollout (with its on_step hook), one metrics table."""

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.episodes import (
    LIFT,
    METRICS,
    PAPER_METRICS,
    episode_metrics,
    make_strategy,
    paired_episodes,
    rollout,
)
from sandshape.evaluate import EvalConfig, evaluate
from sandshape.goals import sand_config_for
from sandshape.rl.validation import validate


def test_validation_draws_exactly_as_the_harness(small_goals):
    env = EnvConfig(sand=sand_config_for(small_goals))
    evaluation = evaluate("rand", small_goals, EvalConfig(episodes=4, seed=5), env)
    values = evaluation.results["rand"].values
    # rand draws from its own generator: the same means only if every stream is the harness's
    means = validate(make_strategy("rand"), small_goals, env, 4, 5, batch_size=3, method="rand")
    for name in PAPER_METRICS:
        assert means[name] == values[name].mean()


def test_paired_episodes_are_the_same_for_every_method_but_their_own_generator(small_goals):
    env = EnvConfig(sand=sand_config_for(small_goals))
    a = paired_episodes("bcpp", small_goals, np.arange(3), 1, env)
    b = paired_episodes("rand", small_goals, np.arange(3), 1, env)
    np.testing.assert_array_equal(a.batch.goals, b.batch.goals)
    np.testing.assert_array_equal(a.batch.ee_start, b.batch.ee_start)
    assert a.sensor_rngs[0].random() == b.sensor_rngs[0].random()
    assert a.batch.rngs[0].random() != b.batch.rngs[0].random()


def test_on_step_sees_every_transition_and_the_idle_action_lifts(small_goals):
    env = EnvConfig(sand=sand_config_for(small_goals))
    drawn = paired_episodes("bcpp", small_goals, np.arange(2), 0, env)
    steps = []
    result = rollout(
        make_strategy("bcpp"),
        drawn.batch,
        length=env.max_steps,
        idle_action=LIFT,
        on_step=steps.append,
    )
    assert [s.t for s in steps] == list(range(env.max_steps))
    assert (result.horizon == env.max_steps).all()
    # B-CPP's plans are shorter than the horizon: the last actions lift the tool out
    np.testing.assert_array_equal(steps[-1].actions, np.tile(LIFT, (2, 1)))
    assert steps[-1].next_obs is not steps[-1].obs
    values = episode_metrics(drawn.batch, result)
    assert set(values) == set(METRICS)


def test_metrics_table_reads_as_columns():
    assert PAPER_METRICS == ("height_diff_mm", "changed_pct", "execution_steps")
    assert METRICS["height_diff_mm"].heading == "Height Diff [mm]"
    assert METRICS["changed_pct"].better(90.0, 80.0)
    assert METRICS["height_diff_mm"].better(1.0, 2.0)
