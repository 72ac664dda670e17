"""Closed-loop picking through the Gymnasium API: planner, controller, metrics in `info`."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from binpick.tasks.grasping.outcome import Reason


def _pick_all(env: gym.Env, seed: int) -> tuple[int, list[dict]]:
    """Try the detected objects in turn (least-tried first, by the campaigns' policy) until the episode
    ends."""
    from binpick.tasks.grasping.policy import AttemptMemory, choose_detection

    observation, _ = env.reset(seed=seed)
    memory = AttemptMemory()
    infos, picked, done = [], 0, False
    while not done:
        detections = env.unwrapped.detections
        if not detections:  # recorded as no_detection; the attempt budget ends the episode
            observation, reward, terminated, truncated, info = env.step(0)
        else:
            candidates = list(range(len(detections)))
            index = choose_detection(observation["depth"], observation["segmentation"], candidates, memory)
            mask = detections[index].mask
            observation, reward, terminated, truncated, info = env.step(index)
            memory.record(mask, info["bin_unchanged"])
        infos.append(info)
        picked += int(reward)
        done = terminated or truncated
    return picked, infos


@pytest.mark.e2e
@pytest.mark.parametrize("segmenter", ["learned", "gt"])
def test_oracle_picks_two_of_three_through_gymnasium(segmenter):
    """From the camera (the trained segmenter, the default) and from the renderer's masks."""
    env = gym.make(
        "binpick/BinPick-v0",
        split="test",
        num_objects=3,
        estimator="oracle",
        segmenter=segmenter,
        max_attempts=9,
    )
    picked, infos = _pick_all(env, seed=0)
    assert picked >= 2, [(i["object"], i["reason"], i["detail"]) for i in infos]
    for info in infos:
        assert info["estimator"] == "oracle" and info["reason"] in {r.value for r in Reason}
        assert info["is_success"] == (info["reason"] == "success")
        assert info["segmenter"] == segmenter and info["segmenter_uses_ground_truth"] == (segmenter == "gt")
        if not (info.get("instance_id") and info.get("identity_correct")):
            continue  # a segment on no object, or the wrong CAD model: no pose error is scored
        errors = info["pose_errors"]
        # the oracle's estimate is the truth: every error is zero
        assert errors["add_mm"] == pytest.approx(0, abs=1e-6) and errors["mssd_mm"] == pytest.approx(
            0, abs=1e-6
        )
        assert errors["add_01d"] is True
    successes = [i for i in infos if i["is_success"]]
    for info in successes:
        assert info["lift_height"] >= 0.10
        assert set(info["timings"]) >= {"open", "pregrasp", "approach", "close", "lift", "hold"}
        assert info["grasp"]["width"] <= 0.08
    env.close()


@pytest.mark.e2e
def test_noisy_estimates_are_measured_not_hidden():
    env = gym.make(
        "binpick/BinPick-v0",
        num_objects=3,
        estimator="oracle-noisy",
        estimator_options={"rotation_deg": 8.0, "translation_mm": 6.0},
        max_attempts=3,
    )
    _, infos = _pick_all(env, seed=1)
    for info in infos:
        if info["reason"] != "invalid_action":
            assert info["pose_errors"]["rotation_deg"] == pytest.approx(8.0, abs=1e-3)
            assert info["pose_errors"]["translation_mm"] == pytest.approx(6.0, abs=1e-3)
    env.close()


def test_invalid_action_is_reported_not_raised():
    env = gym.make("binpick/BinPick-v0", num_objects=2, estimator="oracle")
    env.reset(seed=4)
    observation, reward, terminated, _, info = env.step(7)
    assert reward == 0.0 and not terminated
    assert info["reason"] == "invalid_action" and "no detection with index 7" in info["detail"]
    assert env.observation_space.contains(observation)
    env.close()


def test_default_environment_passes_the_env_checker():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("binpick/BinPick-v0").unwrapped  # the default, exactly as a user makes it
    check_env(env, skip_render_check=True)
    env.close()


def test_wall_clock_metrics_only_when_asked_for():
    env = gym.make("binpick/BinPick-v0", num_objects=1, estimator="oracle", wall_clock_metrics=True)
    env.reset(seed=2)
    info = env.step(0)[-1]
    assert info["wall_time"] > 0 and "estimator_runtime" in info
    env.close()


def test_reset_is_seeded_and_options_choose_the_scene():
    env = gym.make("binpick/BinPick-v0")
    first, info_a = env.reset(seed=9, options={"num_objects": 2, "split": "test"})
    second, info_b = env.reset(seed=9, options={"num_objects": 2, "split": "test"})
    assert info_a["objects"] == info_b["objects"] and len(info_a["objects"]) == 2
    np.testing.assert_array_equal(first["rgb"], second["rgb"])
    np.testing.assert_array_equal(first["depth"], second["depth"])
    env.close()


def test_render_and_episode_statistics():
    from gymnasium.wrappers import RecordEpisodeStatistics

    env = RecordEpisodeStatistics(
        gym.make(
            "binpick/BinPick-v0", num_objects=1, estimator="oracle", max_attempts=1, render_mode="rgb_array"
        )
    )
    env.reset(seed=2)
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.std() > 5
    _, _, terminated, truncated, info = env.step(0)
    assert terminated or truncated
    assert "episode" in info and info["episode"]["l"] == 1
    env.close()


def test_async_vector_env_gives_each_worker_its_own_renderer():
    # "spawn": this test process has GL contexts already, and forking a process with a live Mesa
    # context can deadlock the child (a fresh program can use the default "fork").
    envs = gym.make_vec(
        "binpick/BinPick-v0",
        num_envs=2,
        vectorization_mode="async",
        vector_kwargs={"context": "spawn"},
        num_objects=1,
        estimator="oracle",
        max_attempts=1,
    )
    observations, _ = envs.reset(seed=[0, 1])
    assert observations["rgb"].shape == (2, 480, 640, 3)
    assert not np.array_equal(observations["rgb"][0], observations["rgb"][1])
    envs.close()


@pytest.mark.e2e
def test_matchu_in_the_loop_logs_metrics_that_match_a_recomputation():
    """The shipped MatchU checkpoint drives picks; the reported pose error is recomputed independently."""
    from binpick.perception.metrics import add, mssd, rotation_error_deg

    env = gym.make(
        "binpick/BinPick-v0",
        num_objects=3,
        estimator="matchu-fast",
        max_attempts=3,
        depth_noise=False,
        wall_clock_metrics=True,
    )
    env.reset(seed=0)
    unwrapped = env.unwrapped
    scene = unwrapped.scene
    for _ in range(3):
        if not unwrapped.detections:
            break
        obs = unwrapped.last_observation
        poses = {i: np.linalg.inv(obs.T_world_cam) @ scene.object_pose(i) for i in unwrapped.remaining()}
        _, _, terminated, truncated, info = env.step(0)
        assert info["estimator"] == "matchu-fast" and info["segmenter"] == "learned"
        assert info["estimator_runtime"] > 0 and info["segmenter_runtime"] > 0
        if info["reason"] in ("no_estimate", "wrong_identity") or not info["instance_id"]:
            continue
        instance = info["instance_id"]
        truth = poses[instance]
        estimate = info["pose_errors"]
        model = scene.object_models[instance - 1]
        assert estimate["rotation_deg"] >= 0 and np.isfinite(estimate["add_mm"])
        # independent recomputation from the estimate the attempt used
        T_est = unwrapped.last_estimate
        points = model.vertices  # every vertex (the env samples 1000)
        assert estimate["rotation_deg"] == pytest.approx(
            rotation_error_deg(T_est[:3, :3], truth[:3, :3]), abs=1e-6
        )
        assert estimate["add_mm"] == pytest.approx(add(T_est, truth, points) * 1000, rel=0.05)
        assert estimate["mssd_mm"] == pytest.approx(
            mssd(T_est, truth, points, np.eye(4)[None]) * 1000, rel=0.1
        )
        if terminated or truncated:
            break
    env.close()


def test_eef_env_moves_the_hand_by_the_action_and_passes_the_checker():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("binpick/BinPickEEF-v0", num_objects=2, max_steps=10)
    observation, _ = env.reset(seed=3)
    start = observation["tcp_pose"][:3].copy()
    up, hold = np.array([0, 0, 1.0, 0, 0, 0, 1.0]), np.array([0, 0, 0, 0, 0, 0, 1.0])
    for action in (up, up, up, hold, hold):  # three 2 cm steps up, then let the arm catch up
        observation, reward, terminated, _, info = env.step(action)
    assert observation["tcp_pose"][2] - start[2] == pytest.approx(0.06, abs=0.01)
    assert reward == 0.0 and not terminated and not info["is_success"]
    env.close()
    check_env(gym.make("binpick/BinPickEEF-v0", num_objects=1, max_steps=3).unwrapped, skip_render_check=True)


def test_the_eef_environment_observes_the_segmenters_labels_not_the_renderers():
    env = gym.make("binpick/BinPickEEF-v0", num_objects=2, max_steps=3, segmenter="broken_segmenters:OneBox")
    observation, info = env.reset(seed=3)
    expected = np.zeros(observation["depth"].shape, np.int32)
    expected[100:120, 200:230] = 1
    np.testing.assert_array_equal(observation["segmentation"], expected)
    assert info["segmenter"] == "one-box" and not info["segmenter_uses_ground_truth"]
    env.close()
    truth = gym.make("binpick/BinPickEEF-v0", num_objects=2, max_steps=3, segmenter="gt")
    observation, info = truth.reset(seed=3)
    assert info["segmenter_uses_ground_truth"] and set(np.unique(observation["segmentation"])) >= {0, 1, 2}
    truth.close()


def test_record_video(tmp_path):
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(
        gym.make(
            "binpick/BinPick-v0", num_objects=1, estimator="oracle", max_attempts=1, render_mode="rgb_array"
        ),
        video_folder=str(tmp_path / "videos"),
        episode_trigger=lambda episode: True,
        disable_logger=True,
    )
    env.reset(seed=2)
    env.step(0)
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000


def test_a_declined_part_waits_until_the_bin_changes_near_it():
    """A part the planner refused is not asked again after a pick elsewhere in the bin (same refusal,
    one more failed attempt), only once the depth image changed near it (a neighbour gone, a push)."""
    from binpick.tasks.grasping.policy import AttemptMemory

    rng = np.random.default_rng(0)
    floor = np.full((240, 320), 0.65, np.float32)
    refused = np.zeros(floor.shape, bool)
    refused[100:140, 40:80] = True
    far, near = np.zeros_like(refused), np.zeros_like(refused)
    far[100:140, 260:300] = True  # 180 px away
    near[100:140, 90:120] = True  # 10 px away
    with_parts = floor.copy()
    for part in (refused, far, near):
        with_parts[part] = 0.60

    def frame(depth):  # a new capture: new noise
        return depth + rng.normal(0, 0.0016, depth.shape).astype(np.float32)

    memory = AttemptMemory()
    memory.record(refused, True, frame(with_parts))
    assert memory.declined(refused)
    far_gone = with_parts.copy()
    far_gone[far] = 0.65
    memory.record(far, False, frame(far_gone))  # picked: far from the refused part
    assert memory.declined(refused)
    near_gone = far_gone.copy()
    near_gone[near] = 0.65
    memory.record(near, False, frame(near_gone))  # its neighbour picked
    assert not memory.declined(refused)
    # without depth images any change of the bin makes it worth another try
    blind = AttemptMemory()
    blind.record(refused, True)
    blind.record(far, False)
    assert not blind.declined(refused)


def test_a_part_that_keeps_failing_is_set_aside_and_counted():
    """Grasps that reached a part and failed (dropped, missed) count per part where it lies; at
    SET_ASIDE_AFTER the part is left for the rest of the bin, and only that part."""
    from binpick.tasks.grasping.policy import SET_ASIDE_AFTER, AttemptMemory

    stuck, other = np.zeros((60, 80), bool), np.zeros((60, 80), bool)
    stuck[10:30, 10:30] = True
    other[10:30, 50:70] = True
    memory = AttemptMemory()
    for _ in range(SET_ASIDE_AFTER):
        assert not memory.set_aside(stuck)
        memory.record(stuck, False)
        memory.record_failure(stuck)
    assert memory.set_aside(stuck) and not memory.set_aside(other)
    assert memory.set_aside_count == 1
    memory.record_failure(stuck)  # failing again does not count the part twice
    assert memory.set_aside_count == 1


def test_a_thin_part_nudged_by_each_failed_attempt_is_still_set_aside_and_its_neighbour_is_not():
    """A 12-pixel-wide pin rolled 5 pixels by each failed seal (its plain masks' IoU 0.41) is the same
    part to the memory, and is set aside at SET_ASIDE_AFTER; a pin touching it is not."""
    from binpick.tasks.grasping.policy import SET_ASIDE_AFTER, AttemptMemory

    def pin(left: int) -> np.ndarray:
        mask = np.zeros((120, 160), bool)
        mask[30:90, left : left + 12] = True
        return mask

    memory = AttemptMemory()
    for k in range(SET_ASIDE_AFTER):
        assert not memory.set_aside(pin(40 + 5 * k))
        memory.record(pin(40 + 5 * k), False)
        memory.record_failure(pin(40 + 5 * k))
    assert memory.set_aside(pin(40 + 5 * SET_ASIDE_AFTER))
    assert not memory.set_aside(pin(40 + 5 * (SET_ASIDE_AFTER - 1) + 12))  # the pin beside it
