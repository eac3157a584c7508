"""Model and training configs: YAML round trip, defaults, and clear errors."""

from __future__ import annotations

import pytest

from ecflow_opt.errors import InvalidInputError
from ecflow_opt.learn.config import Config, ModelConfig, TrainConfig, load_config


def test_released_config_loads_and_round_trips():
    cfg = load_config("models/metaworld.yaml")
    assert cfg.model.horizon == 8 and cfg.model.goal_branch and cfg.train.goal_loss_weight == 0.4
    assert Config.from_dict(cfg.to_dict()) == cfg


def test_partial_configs_take_defaults(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("model:\n  width: 64\ntrain:\n  steps: 10\n")
    cfg = load_config(path)
    assert cfg.model.width == 64 and cfg.model.depth == ModelConfig().depth and cfg.train.steps == 10


def test_bad_configs(tmp_path):
    with pytest.raises(InvalidInputError, match="unknown model keys"):
        Config.from_dict({"model": {"widht": 64}})
    with pytest.raises(InvalidInputError, match="unknown sections"):
        Config.from_dict({"optimiser": {}})
    with pytest.raises(InvalidInputError, match="multiples of model.heads"):
        ModelConfig(width=30, heads=4)
    with pytest.raises(InvalidInputError, match="goal_patch"):
        ModelConfig(goal_size=(60, 48), goal_patch=8)
    with pytest.raises(InvalidInputError, match="text_encoder"):
        ModelConfig(text_encoder="clip")
    with pytest.raises(InvalidInputError, match="train.start"):
        TrainConfig(start="middle")
    with pytest.raises(InvalidInputError, match="train.steps"):
        TrainConfig(steps=0)
    (tmp_path / "bad.yaml").write_text("- a list")
    with pytest.raises(InvalidInputError, match="mapping"):
        load_config(tmp_path / "bad.yaml")
