"""Nothing but the camera reaches an estimator: sensor data and the target's own mask, never another
instance's mask, the names, or any pose (oracles alone declare that they need the true pose)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
from spy_estimators import Spy

SENSOR_FIELDS = ["K", "T_world_cam", "camera", "depth", "rgb"]
TARGET_FIELDS = ["T_cam_obj_true", "mask", "model", "obj_id"]  # nothing names the true instance


def _check(records: list[dict]) -> None:
    assert records, "the spy was never called"
    for record in records:
        assert record["obs_type"] == "Observation"
        assert record["obs_fields"] == SENSOR_FIELDS and record["leaks"] == []
        assert record["target_fields"] == TARGET_FIELDS and record["mask_dtype"] == "bool"
        assert not record["truth_pose_given"]


def test_the_pick_loop_gives_estimators_sensor_data_only(tmp_path, monkeypatch):
    log = tmp_path / "spy.jsonl"
    monkeypatch.setenv("SPY_LOG", str(log))
    env = gym.make("binpick/BinPick-v0", num_objects=2, estimator=Spy(), max_attempts=2)
    env.reset(seed=3)
    env.step(0)
    env.close()
    _check([json.loads(line) for line in log.read_text().splitlines()])


def test_a_campaign_worker_gives_estimators_sensor_data_only(tmp_path, monkeypatch):
    from binpick.tasks.campaign import CampaignConfig, run_campaign

    log = tmp_path / "spy.jsonl"
    monkeypatch.setenv("SPY_LOG", str(log))
    config = CampaignConfig.of(estimators=("spy_estimators:Spy",), episodes=1, objects=2, max_attempts=1)
    run_campaign(config, tmp_path / "run", workers=1, progress=False)
    _check([json.loads(line) for line in log.read_text().splitlines()])


def test_bop_estimation_gives_estimators_sensor_data_only(tmp_path, monkeypatch):
    from binpick.perception.runner import run_on_dataset
    from binpick.sim import SceneConfig
    from binpick.sim.bop import BopDataset, export_dataset

    log = tmp_path / "spy.jsonl"
    monkeypatch.setenv("SPY_LOG", str(log))
    export_dataset(tmp_path / "bop", n_scenes=1, seed=4, config=SceneConfig(num_objects=3), progress=False)
    results = list(run_on_dataset(Spy(), BopDataset(tmp_path / "bop"), progress=False))
    assert results and all(r.estimated for r in results)
    _check([json.loads(line) for line in log.read_text().splitlines()])


def test_oracles_declare_that_they_need_the_truth(clean_scene):
    from binpick.perception import create
    from binpick.perception.runner import estimate_target
    from binpick.perception.types import Target

    capture = clean_scene.capture()
    oracle = create("oracle")
    assert oracle.uses_ground_truth
    truth = np.linalg.inv(capture.T_world_cam) @ clean_scene.object_pose(1)
    target = Target(capture.mask == 1, clean_scene.object_models[0], T_cam_obj_true=truth)
    estimate, _, _ = estimate_target(oracle, capture, target)
    np.testing.assert_allclose(estimate.T_cam_obj, truth)
