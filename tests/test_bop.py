"""BOP export and reader: what is written reads back as the same observations and ground truth."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from binpick.sim import BinScene, SceneConfig
from binpick.sim.bop import DEPTH_SCALE, BopDataset, export_dataset


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("bop")
    config = SceneConfig(num_objects=3, split="test")
    summary = export_dataset(root, split="test", n_scenes=2, seed=40, config=config, progress=False)
    return root, summary, config


def test_layout(exported):
    root, summary, _ = exported
    assert summary.scenes == 2 and not summary.failed
    assert (root / "camera.json").exists() and (root / "test_targets_bop19.json").exists()
    info = json.loads((root / "models" / "models_info.json").read_text())
    for obj_id, entry in info.items():
        assert (root / "models" / f"obj_{int(obj_id):06d}.ply").exists()
        assert {"diameter", "min_x", "size_x", "size_y", "size_z"} <= set(entry)
        assert 50 < entry["diameter"] < 250  # millimetres
    scene = root / "test" / "000000"
    for name in ("scene_gt.json", "scene_gt_info.json", "scene_camera.json"):
        assert (scene / name).exists()
    camera = json.loads((scene / "scene_camera.json").read_text())["0"]
    assert camera["depth_scale"] == DEPTH_SCALE and len(camera["cam_K"]) == 9
    assert (scene / "rgb" / "000000.png").exists() and (scene / "depth" / "000000.png").exists()
    assert len(list((scene / "mask_visib").iterdir())) == 3


def test_round_trip(exported):
    root, _, config = exported
    dataset = BopDataset(root)
    assert list(dataset.images()) == [(0, 0), (1, 0)]
    for scene_id in (0, 1):
        with BinScene(config, seed=40 + scene_id) as scene:
            original = scene.capture()
            obs, truths = dataset.load(scene_id, 0)
            np.testing.assert_array_equal(obs.rgb, original.rgb)
            np.testing.assert_allclose(obs.depth, original.depth, atol=DEPTH_SCALE / 1000 / 2 + 1e-6)
            np.testing.assert_array_equal(obs.mask, original.mask)
            np.testing.assert_allclose(obs.K, original.K)
            np.testing.assert_allclose(obs.T_world_cam, original.T_world_cam, atol=1e-6)
            for truth, instance, model in zip(truths, scene.instances, scene.object_models, strict=True):
                assert truth.name == instance.name and truth.instance_id == instance.instance_id
                expected = np.linalg.inv(original.T_world_cam) @ instance.T_world_obj
                np.testing.assert_allclose(truth.T_cam_obj, expected, atol=1e-6)
                assert truth.visib_fract == pytest.approx(instance.visib_fract["overhead"])
                loaded = dataset.model(truth.obj_id)
                assert loaded.mesh_hash != "" and len(loaded.faces) == len(model.faces)
                np.testing.assert_allclose(loaded.diameter, model.diameter, rtol=1e-5)
                np.testing.assert_allclose(
                    np.sort(loaded.vertices.min(0)), np.sort(model.vertices.min(0)), atol=1e-6
                )
                colours = loaded.sample_surface(500, np.random.default_rng(0)).colors
                reference = model.sample_surface(500, np.random.default_rng(0)).colors
                assert np.abs(colours.mean(0) - reference.mean(0)).max() < 0.05


def test_symmetries_survive_the_round_trip(tmp_path):
    from binpick.objects.procedural import procedural_object
    from binpick.sim.bop import write_models

    model = next(
        procedural_object(s)
        for s in range(300)
        if not procedural_object(s).metadata["textured"]
        and procedural_object(s).metadata["kind"] == "cylinder"
    )
    write_models(tmp_path, {7: model})
    (tmp_path / "test").mkdir()
    loaded = BopDataset(tmp_path).model(7)
    np.testing.assert_allclose(loaded.symmetries_discrete, model.symmetries_discrete, atol=1e-9)
    assert loaded.symmetries_continuous == model.symmetries_continuous


def test_dataset_cli(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "binpick.tasks.cli",
            "dataset",
            "--split",
            "test",
            "--scenes",
            "1",
            "--seed",
            "3",
            "--objects",
            "2",
            "--out",
            str(tmp_path / "ds"),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert json.loads(out.stdout.strip().splitlines()[-1])["scenes"] == 1
    assert (tmp_path / "ds" / "test" / "000000" / "scene_gt.json").exists()


def test_scene_cli(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "binpick.tasks.cli",
            "scene",
            "--seed",
            "2",
            "--objects",
            "3",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    for name in ("rgb.png", "depth.png", "mask.png", "overview.png", "scene.json"):
        assert (tmp_path / name).exists(), out.stdout
    description = json.loads((tmp_path / "scene.json").read_text())
    assert len(description["objects"]) == 3 and np.array(description["K"]).shape == (3, 3)


def test_estimates_on_the_learned_segmenter_are_scored_as_bop_results(exported, tmp_path):
    """`binpick estimate --segmenter learned`: each detection is estimated as the object it was identified
    as, and scored by BOP's matching; the oracle's pose of what it covers bounds what masks cost."""
    from binpick.perception.estimator import create
    from binpick.perception.runner import run_on_dataset
    from binpick.perception.scoring import score_results
    from binpick.perception.segmentation.segmenter import create as create_segmenter

    root, _, _ = exported
    dataset = BopDataset(root)
    oracle = create("oracle")
    on_gt = [r.as_row() for r in run_on_dataset(oracle, dataset, progress=False)]
    results = list(run_on_dataset(oracle, dataset, progress=False, segmenter=create_segmenter("learned")))
    assert results and all(r.obj_id in dataset.names for r in results if r.estimated)
    on_learned = [r.as_row() for r in results if r.estimated]
    ar_gt = score_results(dataset, [r for r in on_gt if r], progress=False).overall.ar
    ar_learned = score_results(dataset, on_learned, progress=False).overall.ar
    assert ar_gt == pytest.approx(1.0, abs=0.02) and 0.5 <= ar_learned <= ar_gt + 1e-9, (ar_gt, ar_learned)
