"""Leave-one-family-out runs: the held-out family is in neither the training nor the
validation goals; an unknown family is refused."""

import numpy as np
import pytest
from rl_helpers import tiny_config

from sandshape.errors import ConfigError
from sandshape.goals import load_shipped_goals
from sandshape.rl.dagger_config import DaggerConfig
from sandshape.rl.train import Trainer


def test_the_held_out_family_is_left_out_of_training_and_validation(tmp_path):
    goals = load_shipped_goals("train")
    keep = np.concatenate([np.flatnonzero(goals.families == f)[:6] for f in ("l", "fresco")])
    trainer = Trainer(tiny_config(hold_out_family="fresco"), tmp_path, goals=goals.subset(keep))
    assert set(trainer.train_goals.families.tolist()) == {"l"}
    assert set(trainer.val_goals.families.tolist()) == {"l"}


def test_an_unknown_family_is_refused():
    with pytest.raises(ConfigError, match="unknown goal family 'frescoes'"):
        DaggerConfig(hold_out_family="frescoes")
    with pytest.raises(ConfigError, match="unknown goal family"):
        tiny_config(hold_out_family="circle")
