"""One owner for the pick settings: every setting is a field of `PickSettings`, validated once, with one
command-line flag generated from it; campaigns, the environment and config.json use the same fields."""

from __future__ import annotations

import argparse
import dataclasses
import json

import gymnasium as gym
import pytest

from binpick.tasks import settings
from binpick.tasks.campaign import CampaignConfig
from binpick.tasks.campaign.cli import add_arguments, config_from_args
from binpick.tasks.errors import SettingsError
from binpick.tasks.settings import PickSettings


def test_every_setting_has_one_flag_and_the_flags_give_the_settings():
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    dests = {action.dest for action in parser._actions}
    assert set(settings.NAMES) <= dests
    args = parser.parse_args(
        ["--estimators", "oracle", "--out", "x", "--object-names", "a*2,b", "--bin", "tote", "--no-push"]
    )
    config = config_from_args(args)
    assert config.settings == PickSettings(object_names=("a", "a", "b"), objects=3, bin="tote", push=False)


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"objects": 0}, "objects must be 1 to"),
        ({"split": "holdout"}, "unknown split 'holdout'"),
        ({"bin": "box"}, "unknown bin 'box'"),
        ({"gripper": "magnet"}, "unknown gripper 'magnet'"),
        ({"planner": "psychic"}, "unknown planner 'psychic'"),
        ({"max_attempts": 0}, "max_attempts must be at least 1"),
        ({"attempt_timeout": float("nan")}, "attempt_timeout must be >= 0"),
        ({"object_names": ("a", "b")}, "object_names lists 2 objects but objects is 3"),
        ({"colour": "red"}, "unknown settings \\['colour'\\]"),
    ],
)
def test_a_bad_setting_is_named_with_what_it_may_be(changes, words):
    with pytest.raises(SettingsError, match=words):
        PickSettings().with_(**changes)


def test_config_json_holds_the_settings_at_one_level_and_old_files_still_read(tmp_path):
    config = CampaignConfig.of(estimators=("oracle",), episodes=2, objects=2, bin="tote")
    config.write(tmp_path)
    data = json.loads((tmp_path / "config.json").read_text())
    assert data["bin"] == "tote" and data["objects"] == 2 and "settings" not in data
    assert CampaignConfig.read(tmp_path) == config
    old = {k: v for k, v in data.items() if k not in ("push", "pass_over")}  # before pushes existed
    assert not CampaignConfig.from_dict(old).settings.push


def test_the_environment_takes_the_same_settings_and_its_options_change_one_episode():
    chosen = PickSettings(objects=2, max_attempts=1, depth_noise=False)
    env = gym.make("binpick/BinPick-v0", settings=chosen, segmenter="gt")
    unwrapped = env.unwrapped
    assert unwrapped.settings == dataclasses.replace(chosen, segmenter="gt")
    _, info = env.reset(seed=1, options={"num_objects": 1, "planner": "privileged"})
    assert len(info["objects"]) == 1 and info["planner"] == "privileged"
    assert unwrapped.settings.objects == 2  # the options were this episode's only
    with pytest.raises(SettingsError, match="unknown options \\['colour'\\]"):
        env.reset(seed=1, options={"colour": "red"})
    env.close()


def test_estimators_are_parsed_once_at_the_door_into_typed_references():
    from binpick.tasks.campaign import CampaignError

    config = CampaignConfig.of(estimators=("oracle-noisy?rotation_deg=8&translation_mm=2.5", "ppf"))
    ref = config.ref("oracle-noisy?rotation_deg=8&translation_mm=2.5")
    assert (ref.name, ref.options) == ("oracle-noisy", {"rotation_deg": 8, "translation_mm": 2.5})
    assert str(ref) == "oracle-noisy?rotation_deg=8&translation_mm=2.5"  # rows stay keyed by the text
    assert [r.name for r in config.refs] == ["oracle-noisy", "ppf"]
    with pytest.raises(CampaignError, match="must look like key=value"):
        CampaignConfig.of(estimators=("oracle?rotation_deg",))
