"""Segmenters: the registry, ground truth, the trained one on unseen objects, identification, scores."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from binpick.objects.library import load_object
from binpick.perception.errors import SegmenterError
from binpick.perception.segmentation import segmenter as segmenters
from binpick.perception.segmentation.metrics import average_precision, match_image, summarise
from binpick.perception.segmentation.types import Detection, label_image


class NothingSegmenter:
    name = "nothing"

    def segment(self, obs, catalogue):
        return []


class LyingSegmenter:
    """True masks, every one named as the catalogue's first object (tests wrong_identity)."""

    name = "lying"
    uses_ground_truth = True

    def segment(self, obs, catalogue, truth=None):
        first = catalogue[0]
        others = [m for m in catalogue if m.name != first.name] or [first]
        return [
            Detection(truth.mask == i, others[0] if truth.names[int(i)] == first.name else first, 1.0, 0.5)
            for i in truth.ids
        ]


class RivalledSegmenter:
    """True masks, each part's identity scored 0.45 and another catalogue part 0.05 (a weak name, its
    runner-up outside the close ones' margin); with `lie`, the two names swapped; with `colour`, the
    segment's colour said to match the true part better than the other."""

    uses_ground_truth = True

    def __init__(self, lie: bool, colour: bool = False) -> None:
        self.name, self.lie, self.colour = "rivalled", lie, colour

    def segment(self, obs, catalogue, truth=None):
        by_name = {m.name: m for m in catalogue}
        detections = []
        for i in truth.ids:
            true = truth.names[int(i)]
            rival = next(name for name in by_name if name != true)
            named, other = (rival, true) if self.lie else (true, rival)
            colour = {true: 0.9, rival: 0.5} if self.colour else {}
            detections.append(
                Detection(truth.mask == i, by_name[named], 1.0, 0.45, ((other, 0.05),), colour_scores=colour)
            )
        return detections


class UnsureSegmenter(LyingSegmenter):
    """True masks named wrong as in LyingSegmenter, but unsure: the true identity a close runner-up."""

    name = "unsure"

    def segment(self, obs, catalogue, truth=None):
        detections = super().segment(obs, catalogue, truth)
        for d, i in zip(detections, truth.ids, strict=True):
            d.runner_up = ((truth.names[int(i)], d.identity_score - 0.1),)
        return detections


def test_registry_names_what_it_expects():
    with pytest.raises(SegmenterError, match=r"unknown segmenter 'nope'.*gt.*learned"):
        segmenters.create("nope")
    with pytest.raises(SegmenterError, match="segmenter protocol"):
        segmenters.create(object())
    assert segmenters.create("gt").uses_ground_truth


def test_gt_needs_the_truth_and_returns_every_visible_instance(clean_scene):
    capture = clean_scene.capture(visibility=False)
    gt = segmenters.create("gt")
    with pytest.raises(SegmenterError, match="ground truth"):
        segmenters.segment_frame(gt, capture.observation, clean_scene.object_models)
    with pytest.raises(SegmenterError, match="catalogue is empty"):
        segmenters.segment_frame(gt, capture, [])
    detections = segmenters.segment_frame(gt, capture, clean_scene.object_models)
    assert sorted(d.instance_id for d in detections) == sorted(int(i) for i in capture.ids)
    for d in detections:
        assert d.name == capture.names[d.instance_id] and np.array_equal(
            d.mask, capture.mask == d.instance_id
        )


def test_average_precision_and_iou_on_known_cases():
    gt = np.zeros((10, 10), np.int32)
    gt[:5, :5], gt[5:, 5:] = 1, 2
    perfect = [gt == 1, gt == 2]
    m = match_image(perfect, np.array([0.9, 0.8]), gt, {1, 2})
    assert average_precision([m]) == pytest.approx(1.0) and summarise([m]).mean_iou == pytest.approx(1.0)
    # a false positive scored above both true ones halves precision at every recall level
    false = np.zeros((10, 10), bool)
    false[0, 9] = True
    m = match_image([false, *perfect], np.array([0.95, 0.9, 0.8]), gt, {1, 2})
    assert 0.5 < average_precision([m]) < 0.7
    # one instance found of two, the other one below the visibility floor: not required, not penalised
    m = match_image([gt == 1, gt == 2], np.array([0.9, 0.8]), gt, {1})
    assert average_precision([m]) == pytest.approx(1.0) and m.ignored.tolist() == [False, True]
    # a half-covering mask is no match at IoU 0.5
    half = gt == 1
    half[:, 2:] = False  # IoU 0.4
    assert not match_image([half], np.array([1.0]), gt, {1, 2}).true_positive.any()


def test_label_image_keeps_the_first_detection_on_overlap():
    a, b = np.zeros((4, 4), bool), np.zeros((4, 4), bool)
    a[:2], b[1:3] = True, True
    model = load_object("ketchup")
    labels = label_image([Detection(a, model), Detection(b, model)], (4, 4))
    assert labels[1].tolist() == [1] * 4 and labels[2].tolist() == [2] * 4 and labels[3].tolist() == [0] * 4


def test_identification_tells_texture_variants_apart(tmp_path, monkeypatch):
    """ketchup, green_ketchup and blue_ketchup share one mesh: only appearance tells them apart."""
    from binpick.perception.segmentation.descriptor import describe
    from binpick.perception.segmentation.identify import IdentifyConfig, identify
    from binpick.sim import BinScene, SceneConfig

    names = ("ketchup", "green_ketchup", "blue_ketchup")
    scene = BinScene(SceneConfig(object_names=names, depth_noise=None), seed=5)
    with scene:
        capture = scene.capture()
        segments, truth = [], []
        for instance in scene.instances:
            if instance.visib_fract["overhead"] >= 0.3:
                segments.append(
                    describe(capture.rgb, capture.depth, capture.K, capture.mask == instance.instance_id)
                )
                truth.append(instance.name)
        assert len(segments) >= 2
        found = identify(segments, scene.object_models, IdentifyConfig(assign=False))
    assert [model.name for model, _, _ in found] == truth
    for (_, score, runner_up), name in zip(found, truth, strict=True):
        assert runner_up and all(score > other for _, other in runner_up), (name, score, runner_up)


def grey_parts(folder: Path) -> str:
    """The example catalogue with every part in one grey (untextured metal), written into `folder`."""
    import re
    import shutil

    parts = Path(__file__).resolve().parents[1] / "objects" / "examples" / "parts"
    for mesh in parts.glob("*.stl"):
        shutil.copy(mesh, folder / mesh.name)
    grey = re.sub(r"color = \[[0-9, ]+\]", "color = [150, 152, 158]", (parts / "catalogue.toml").read_text())
    (folder / "catalogue.toml").write_text(grey)
    return str(folder / "catalogue.toml")


def test_identification_tells_plain_parts_of_one_colour_apart_by_shape(tmp_path):
    """The five example parts all in one grey: colour says nothing, the observed surface's shape does
    (without the shape term, colour and size alone name 2 of the 5)."""
    from binpick.perception.segmentation.descriptor import describe
    from binpick.perception.segmentation.identify import IdentifyConfig, identify
    from binpick.sim import BinScene, SceneConfig

    names = ("bracket", "flange", "pin", "hex_spacer", "t_block")
    config = SceneConfig(object_names=names, catalogue=grey_parts(tmp_path), depth_noise=None)
    with BinScene(config, seed=2) as scene:
        capture = scene.capture()
        shown = [i for i in scene.instances if i.visib_fract["overhead"] >= 0.5]
        segments = [
            describe(capture.rgb, capture.depth, capture.K, capture.mask == i.instance_id) for i in shown
        ]
        truth = [i.name for i in shown]
        by_shape = identify(segments, scene.object_models, IdentifyConfig(assign=False))
        by_colour = identify(segments, scene.object_models, IdentifyConfig(assign=False, shape_weight=0.0))
    assert len(truth) == 5
    assert [model.name for model, _, _ in by_shape] == truth
    assert sum(model.name == name for (model, _, _), name in zip(by_colour, truth, strict=True)) <= 3


def test_templates_are_cached_by_content(tmp_path, monkeypatch):
    from binpick.perception.segmentation import templates

    monkeypatch.setenv("BINPICK_CACHE_DIR", str(tmp_path))
    model = load_object("ketchup")
    first = templates.templates_for(model)
    assert len(list((tmp_path / templates.CACHE_KIND).glob("*.npz"))) == 1
    calls = []
    monkeypatch.setattr(templates, "render_views", lambda m, n=0: calls.append(m) or [])
    again = templates.templates_for(model)
    assert not calls and np.array_equal(first.colour, again.colour)
    assert first.colour.shape == (templates.N_VIEWS, first.colour.shape[1])


def test_learned_segmenter_finds_unseen_test_objects():
    """The shipped network, trained on training-split objects only, on a bin of test objects."""
    from binpick.perception.segmentation.evaluate import BinSet, score_segmenter

    scores = score_segmenter(
        segmenters.create("learned"), BinSet("test", scenes=2, objects=4, seed=77), progress=False
    )
    assert scores["ap50"] >= 0.6 and scores["mean_iou"] >= 0.7, scores
    assert scores["identification"] >= 0.75, scores


class SwapsIdentities:
    """The renderer's masks, each identified as the next part of the catalogue: every identity wrong."""

    name = "swaps"
    uses_ground_truth = True

    def segment(self, obs, catalogue, truth=None):
        from binpick.perception.segmentation.gt import GroundTruthSegmenter

        found = GroundTruthSegmenter().segment(obs, catalogue, truth)
        names = sorted({m.name for m in catalogue})
        by_name = {m.name: m for m in catalogue}
        turned = {name: by_name[names[(k + 1) % len(names)]] for k, name in enumerate(names)}
        return [replace(d, model=turned[d.model.name]) for d in found]


def test_the_segmenter_is_scored_on_a_users_parts_and_names_its_confusions(tmp_path):
    """`binpick segmenter score --catalogue --object-names` on the example parts: the renderer's
    identities are all right; a segmenter that swaps them is scored 0 with each confusion named."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    from binpick.perception.segmentation.evaluate import BinSet, score_segmenter

    example = str(Path(__file__).resolve().parents[1] / "objects" / "examples" / "parts" / "catalogue.toml")
    out = tmp_path / "scores.json"
    command = [sys.executable, "-m", "binpick.tasks.cli", "segmenter", "score", "--segmenters", "gt"]
    options = [
        "--catalogue",
        example,
        "--object-names",
        "pin,pin,flange",
        "--scenes",
        "1",
        "--json",
        str(out),
    ]
    result = subprocess.run([*command, *options], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    record = json.loads(out.read_text())
    scores = record["segmenters"]["gt"]
    assert record["provenance"]["cpu"] and record["provenance"]["packages"]["torch"]
    assert scores["identification"] == 1.0 and scores["confusions"] == []
    assert scores["bins"]["object_names"] == ["pin", "pin", "flange"]
    bins = BinSet(
        "test", scenes=1, objects=3, seed=4000, catalogue=example, object_names=("pin", "pin", "flange")
    )
    swapped = score_segmenter(SwapsIdentities(), bins, progress=False)
    assert swapped["identification"] == 0.0
    taken = {(c["object"], c["identified_as"]): c["count"] for c in swapped["confusions"]}
    # the scene's catalogue is its own parts, flange and pin: each is taken for the other
    assert taken == {("pin", "flange"): 2, ("flange", "pin"): 1}, taken


def test_small_parts_are_enlarged_until_they_look_as_large_as_the_training_parts(tmp_path, clean_scene):
    """Touching grey example parts (median footprint 42 mm; the network learnt on 74 mm parts) merge at
    the training stride: the learned segmenter enlarges the frame for them, and finds more of them; a
    bin of groceries the training parts' size is seen as before."""
    from binpick.objects.catalogue import load_catalogue
    from binpick.perception.segmentation.evaluate import BinSet, score_segmenter

    catalogue = load_catalogue(grey_parts(tmp_path))
    parts = [catalogue.model(name) for name in catalogue.names]
    learned = segmenters.create("learned")
    obs = clean_scene.capture(visibility=False).observation
    assert learned.zoom_for(obs, clean_scene.object_models) == 1.0
    assert 1.5 <= learned.zoom_for(obs, parts) <= 2.0
    assert segmenters.create("learned?zoom=1").zoom_for(obs, parts) == 1.0
    bins = BinSet("test", scenes=2, objects=12, seed=39000, catalogue=grey_parts(tmp_path))
    enlarged = score_segmenter(learned, bins, progress=False)
    as_trained = score_segmenter(segmenters.create("learned?zoom=1"), bins, progress=False)
    assert enlarged["recall"] >= as_trained["recall"] + 0.1, (enlarged, as_trained)
    assert enlarged["ap50"] > as_trained["ap50"], (enlarged, as_trained)


def test_a_zoom_outside_1_to_4_is_refused():
    with pytest.raises(SegmenterError, match="zoom"):
        segmenters.create("learned?zoom=0.5")


def test_an_enlarged_frame_keeps_its_geometry(clean_obs):
    """The network's input at any zoom: its intrinsics project a point where the resized image shows it."""
    from binpick.perception.segmentation.inputs import downsample, resample

    obs = clean_obs.observation
    for a, b in zip(resample(obs, 2, 1.0), downsample(obs, 2), strict=True):
        np.testing.assert_array_equal(a, b)
    rgb, depth, K = resample(obs, 2, 1.5)
    assert rgb.shape[:2] == depth.shape == (360, 480)
    point = np.array([0.05, -0.03, 0.6])
    u, v = (obs.K @ point)[:2] / point[2]
    u2, v2 = (K @ point)[:2] / point[2]
    assert u2 == pytest.approx((u + 0.5) * 0.75 - 0.5) and v2 == pytest.approx((v + 0.5) * 0.75 - 0.5)
    assert np.isin(depth[depth > 0], obs.depth[obs.depth > 0]).all()  # readings kept, none blended


def test_learned_segmenter_gives_an_empty_bin_nothing_and_survives_no_depth(clean_scene):
    from dataclasses import replace

    learned = segmenters.create("learned")
    capture = clean_scene.capture(visibility=False)
    blank = replace(capture.observation, depth=np.zeros_like(capture.depth))
    assert segmenters.segment_frame(learned, blank, clean_scene.object_models) == []


def test_an_empty_bin_gives_no_detections():
    from binpick.sim import BinScene, SceneConfig

    with BinScene(SceneConfig(num_objects=2, split="val"), seed=11) as scene:
        for instance in scene.instances:
            scene.remove_object(instance.instance_id)
        capture = scene.capture(visibility=False)
        assert segmenters.segment_frame(segmenters.create("learned"), capture, scene.object_models) == []


@pytest.mark.e2e
def test_nothing_detected_is_a_named_outcome_not_a_crash():
    import gymnasium as gym

    env = gym.make("binpick/BinPick-v0", num_objects=2, estimator="oracle", segmenter=NothingSegmenter())
    observation, info = env.reset(seed=1)
    assert info["segmenter"] == "nothing" and not info["segmenter_uses_ground_truth"]
    assert not observation["segmentation"].any()
    _, reward, terminated, _, info = env.step(0)
    # nothing seen: a named outcome, and the episode ends (the robot sees nothing to try)
    assert info["reason"] == "no_detection" and reward == 0.0 and terminated
    env.close()


@pytest.mark.e2e
def test_a_wrong_identity_is_named_and_the_pose_error_not_scored_against_the_wrong_model():
    import gymnasium as gym

    env = gym.make("binpick/BinPick-v0", num_objects=3, estimator="ppf", segmenter=LyingSegmenter())
    env.reset(seed=2)
    _, reward, _, _, info = env.step(0)
    assert info["reason"] == "wrong_identity" and reward == 0.0, info
    assert not info["identity_correct"] and info["identified"] != info["object"]
    assert info["pose_errors"] == {} and f"it is {info['object']}" in info["detail"]
    env.close()


@pytest.mark.e2e
@pytest.mark.parametrize("estimator", ["oracle", "ppf"])
def test_an_uncertain_identity_is_decided_by_which_model_fits_the_depth(estimator):
    """A detection named wrong, with the right name a close runner-up: each candidate is estimated and
    the one whose estimate fits the segment's depth is believed (and reported with the fits)."""
    import gymnasium as gym

    env = gym.make("binpick/BinPick-v0", num_objects=3, estimator=estimator, segmenter=UnsureSegmenter())
    env.reset(seed=2)
    _, _, _, _, info = env.step(0)
    assert info["identity_correct"] and info["identified"] == info["object"], info
    fits = info["identity_fits"]
    assert len(fits) == 2 and fits[info["object"]] == max(fits.values()), fits
    env.close()


@pytest.mark.e2e
def test_a_weak_identity_whose_estimate_does_not_fit_the_depth_is_doubted_among_parts_of_its_colour(tmp_path):
    """Grey parts: a weak wrong name (the true one far down) whose estimate fits the segment's depth
    poorly is doubted, the parts of its colour are estimated too, and the one that fits is believed;
    a weak right name that fits is estimated once. Groceries of other colours are not doubted: their
    wrong name stays wrong (colour, not a fit, tells their labels apart), unless the segment's own
    colour speaks for the right one."""
    import gymnasium as gym

    grey = {
        "catalogue": grey_parts(tmp_path),
        "object_names": ("bracket", "flange", "t_block"),
        "num_objects": 3,
    }
    for lie in (True, False):
        env = gym.make("binpick/BinPick-v0", estimator="oracle", segmenter=RivalledSegmenter(lie), **grey)
        env.reset(seed=2)
        _, _, _, _, info = env.step(0)
        assert info["identity_correct"] and info["identified"] == info["object"], info
        if lie:
            fits = info["identity_fits"]
            assert len(fits) >= 2 and fits[info["object"]] == max(fits.values()) >= 0.6, fits
        else:
            assert "identity_fits" not in info, info
        env.close()
    env = gym.make("binpick/BinPick-v0", num_objects=3, estimator="oracle", segmenter=RivalledSegmenter(True))
    env.reset(seed=2)
    _, _, _, _, info = env.step(0)
    assert info["reason"] == "wrong_identity" and "identity_fits" not in info, info
    env.close()
    # ... unless the segment's own colour matches the right part better than the name it was given
    segmenter = RivalledSegmenter(True, colour=True)
    env = gym.make("binpick/BinPick-v0", num_objects=3, estimator="oracle", segmenter=segmenter)
    env.reset(seed=2)
    _, _, _, _, info = env.step(0)
    assert info["identity_correct"] and len(info["identity_fits"]) >= 2, info
    env.close()


def test_broken_segmenter_plugins_are_named_recorded_and_the_campaign_goes_on(tmp_path):
    from binpick.tasks.campaign import CampaignConfig, run_campaign
    from binpick.tasks.campaign.store import read_rows

    for spec, expected in (
        ("broken_segmenters:Raises", "segmenter 'raises' raised RuntimeError: weights not found"),
        (
            "broken_segmenters:WrongShape",
            "segmenter 'wrong-shape' returned Detection; expected Detection with a mask of shape (480, 640)",
        ),
    ):
        out = tmp_path / spec.partition(":")[2]
        config = CampaignConfig.of(
            estimators=("oracle",), episodes=2, objects=1, segmenter=spec, overlay_episodes=0
        )
        result = run_campaign(config, out, progress=False)
        rows = read_rows(out / "episodes.jsonl")
        assert [r["episode"] for r in rows] == [0, 1], rows
        assert all(r["reason"] == "episode_error" and expected in r["detail"] for r in rows), rows[0][
            "detail"
        ]
        assert result.summary["segmenter"] == spec


def test_an_unknown_segmenter_fails_at_the_door(tmp_path):
    from binpick.tasks.campaign import CampaignConfig, CampaignError, run_campaign

    config = CampaignConfig.of(estimators=("oracle",), episodes=1, objects=1, segmenter="nope")
    with pytest.raises(CampaignError, match="unknown segmenter 'nope'"):
        run_campaign(config, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_segmenter_training_data_can_mix_bins_and_names_an_unknown_one():
    """`--bin tray,tote` renders each training scene in one of the two bins, drawn from its seed."""
    from dataclasses import replace

    from binpick.perception.segmentation.data import SegDataConfig, render_scene_frames
    from binpick.perception.segmentation.train import SegTrainConfig, check_config

    config = SegTrainConfig()
    config.data = replace(SegDataConfig(), bin="tray,box")
    with pytest.raises(ValueError, match="unknown bin 'box'"):
        check_config(config)
    mixed = replace(SegDataConfig(), bin="tray,tote", min_objects=1, max_objects=1, n_procedural=20)
    nearest = []
    for seed in range(6):
        depth = render_scene_frames(seed, mixed)[0].depth
        # the camera is 0.65 m above either floor: a tote's 0.20 m rim is the nearest thing in its frames,
        # a tray's 5 cm rim and one object lie beyond 0.5 m
        nearest.append(float(np.percentile(depth[depth > 0], 1)))
    totes = sum(d < 0.5 for d in nearest)
    assert 0 < totes < len(nearest), f"nearest depths {np.round(nearest, 3)}: expected trays and totes"
    assert (
        render_scene_frames(0, mixed)[0].depth.tobytes() == render_scene_frames(0, mixed)[0].depth.tobytes()
    )


def test_training_bins_of_plain_copies_are_drawn_apart_from_the_others():
    """`plain` and `copies` make a share of the training scenes one colour and one object; a config
    without them draws exactly the scenes it drew before (their own generator)."""
    from binpick.perception.segmentation.data import SegDataConfig, _industrial
    from binpick.sim import SceneConfig

    base = SceneConfig(num_objects=12, split="train")
    assert _industrial(base, 5, SegDataConfig()) is base
    both = _industrial(base, 5, SegDataConfig(plain=1.0, copies=1.0))
    assert both.object_names is not None and len(set(both.object_names)) == 1 and len(both.object_names) == 12
    assert both.plain_colour is not None and all(0 <= c <= 255 for c in both.plain_colour)
    assert _industrial(base, 5, SegDataConfig(plain=1.0, copies=1.0)) == both  # seeded


def test_a_plain_scene_renders_every_object_in_its_one_colour():
    from binpick.sim import BinScene, SceneConfig

    with BinScene(SceneConfig(num_objects=2, split="val", plain_colour=(150, 152, 158)), seed=3) as scene:
        for model in scene.object_models:
            assert (model.texture == np.array([150, 152, 158], np.uint8)).all()
