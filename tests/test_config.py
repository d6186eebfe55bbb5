"""One ConfigBase for every saved config: strict from_dict (unknown keys name themselves and the
valid ones), to_dict -> JSON -> from_dict round trips, nested configs included."""
import json

import pytest

from gem_lite.clip.pretrain.train import V2, PretrainConfig
from gem_lite.relevancy.extractor import RelevancyConfig
from gem_lite.sim.env import EnvConfig


@pytest.mark.parametrize("config", [RelevancyConfig(view_names=("front",), multi_view=False),
                                    EnvConfig(image_size=(480, 640)), PretrainConfig(steps=3, betas=(0.8, 0.9)),
                                    V2])
def test_saved_configs_round_trip_through_json(config):
    again = type(config).from_dict(json.loads(json.dumps(config.to_dict())))
    assert again == config


@pytest.mark.parametrize("cls,valid", [(RelevancyConfig, "patch_size"), (EnvConfig, "hz"), (PretrainConfig, "seed")])
def test_unknown_key_names_the_key_and_the_valid_ones(cls, valid):
    with pytest.raises(ValueError, match=rf"unknown {cls.__name__} key\(s\) \['colour'\]; valid keys are \[") as err:
        cls.from_dict({"colour": 1})
    assert f"'{valid}'" in str(err.value)


def test_nested_unknown_key_is_caught_too():
    with pytest.raises(ValueError, match=r"unknown PickPlaceConfig key\(s\) \['speedy'\]"):
        EnvConfig.from_dict({"primitive": {"speedy": 1.0}})
