"""Estimator registry, oracles, baselines on rendered data, and failures recorded as reasons."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import types

import numpy as np
import pytest

from binpick.perception import EstimatorError, PoseEstimate, Target, available, create
from binpick.perception.metrics import ErrorContext, pose_errors
from binpick.perception.runner import estimate_target, read_results, run_on_dataset, write_results
from binpick.perception.scoring import score_results
from binpick.sim.bop import BopDataset, export_dataset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    from binpick.sim import SceneConfig

    root = tmp_path_factory.mktemp("bop_est")
    export_dataset(
        root, split="test", n_scenes=2, seed=200, config=SceneConfig(num_objects=4), progress=False
    )
    return BopDataset(root)


def test_registry_names():
    assert {"oracle", "oracle-noisy", "fpfh", "ppf"} <= set(available())
    with pytest.raises(EstimatorError, match="unknown estimator 'nope'"):
        create("nope")


def test_user_estimator_by_import_path(tmp_path, monkeypatch):
    module = types.ModuleType("my_estimators")

    class Centroid:
        name = "centroid"

        def estimate(self, obs, target):
            return PoseEstimate(np.eye(4))

    module.Centroid = Centroid
    module.not_an_estimator = object()
    monkeypatch.setitem(sys.modules, "my_estimators", module)
    assert create("my_estimators:Centroid").name == "centroid"
    with pytest.raises(EstimatorError, match="cannot import module 'no_such_module'"):
        create("no_such_module:Thing")
    with pytest.raises(EstimatorError, match="has no 'Missing'"):
        create("my_estimators:Missing")
    with pytest.raises(EstimatorError, match="does not fit the estimator protocol"):
        create("my_estimators:not_an_estimator")


def test_oracle_is_perfect_and_noisy_oracle_degrades(dataset):
    ars = []
    for estimator in (
        create("oracle"),
        *(create("oracle-noisy", rotation_deg=r, translation_mm=r) for r in (3, 10, 30)),
    ):
        results = list(run_on_dataset(estimator, dataset, progress=False))
        assert all(r.estimated for r in results)
        rows = [r.as_row() for r in results]
        ars.append(score_results(dataset, rows, progress=False).overall.ar)
    assert ars[0] == pytest.approx(1.0)
    assert ars[0] > ars[1] > ars[2] > ars[3]


def test_noisy_oracle_applies_the_requested_error(dataset):
    obs, truths = dataset.load(0, 0)
    truth = truths[0]
    target = Target(
        obs.mask == truth.instance_id,
        dataset.model(truth.obj_id),
        truth.obj_id,
        truth.T_cam_obj,
    )
    estimate = create("oracle-noisy", rotation_deg=7, translation_mm=4, seed=1).estimate(obs, target)
    errors = pose_errors(estimate.T_cam_obj, truth.T_cam_obj, ErrorContext.for_model(target.model), obs.K)
    assert errors.rotation_deg == pytest.approx(7, abs=1e-6)
    assert errors.translation_m * 1000 == pytest.approx(4, abs=1e-6)
    again = create("oracle-noisy", rotation_deg=7, translation_mm=4, seed=1).estimate(obs, target)
    np.testing.assert_array_equal(estimate.T_cam_obj, again.T_cam_obj)


@pytest.mark.parametrize("name", ["ppf", "fpfh"])
def test_baselines_find_poses_and_are_deterministic(dataset, name):
    obs, truths = dataset.load(0, 0)
    truth = max(truths, key=lambda t: t.visib_fract)
    target = Target(obs.mask == truth.instance_id, dataset.model(truth.obj_id), truth.obj_id)
    first = create(name).estimate(obs, target)
    second = create(name).estimate(obs, target)
    np.testing.assert_allclose(first.T_cam_obj, second.T_cam_obj, atol=1e-9)
    assert first.runtime > 0


def test_ppf_verified_puts_ppfs_hypotheses_through_matchus_pose_step(dataset):
    """`ppf-verified`, the fair baseline for MatchU's network: its hypotheses are exactly PPF's
    clusters (before PPF's own ICP), ranked by MatchU's verification; deterministic."""
    obs, truths = dataset.load(0, 0)
    truth = max(truths, key=lambda t: t.visib_fract)
    target = Target(obs.mask == truth.instance_id, dataset.model(truth.obj_id), truth.obj_id)
    estimator = create("ppf-verified")
    assert estimator.name == "ppf-verified"
    first, second = estimator.estimate(obs, target), create("ppf-verified").estimate(obs, target)
    np.testing.assert_allclose(first.T_cam_obj, second.T_cam_obj, atol=1e-9)
    clusters = [pose for pose, _ in create("ppf", icp=False).estimate(obs, target).hypotheses]
    assert len(first.hypotheses) == len(clusters)
    assert all(any(np.allclose(pose, c) for c in clusters) for pose, _ in first.hypotheses)
    scores = [score for _, score in first.hypotheses]
    assert scores == sorted(scores, reverse=True) and first.score >= scores[0]


def test_ppf_beats_chance_on_rendered_scenes(dataset):
    results = list(run_on_dataset(create("ppf"), dataset, progress=False))
    rows = [r.as_row() for r in results if r.estimated]
    assert score_results(dataset, rows, progress=False).overall.ar > 0.3


class _Broken:
    def __init__(self, mode):
        self.name = f"broken-{mode}"
        self.mode = mode

    def estimate(self, obs, target):
        if self.mode == "raise":
            raise RuntimeError("boom")
        if self.mode == "nan":
            return PoseEstimate(np.full((4, 4), np.nan))
        if self.mode == "none":
            return None
        return "not a pose"


@pytest.mark.parametrize(
    ("mode", "reason"),
    [
        ("raise", "estimator raised RuntimeError: boom"),
        ("nan", "non-finite"),
        ("none", "no pose"),
        ("str", "not a PoseEstimate"),
    ],
)
def test_failures_are_recorded_and_the_run_goes_on(dataset, tmp_path, mode, reason):
    results = list(run_on_dataset(_Broken(mode), dataset, progress=False))
    assert results and all(not r.estimated and reason in r.reason for r in results)
    estimated, failed = write_results(results, tmp_path / "r.csv")
    assert (estimated, failed) == (0, len(results))
    lines = (tmp_path / "r.failures.jsonl").read_text().splitlines()
    assert len(lines) == len(results) and reason in json.loads(lines[0])["reason"]


def test_empty_mask_and_missing_depth(dataset):
    obs, truths = dataset.load(0, 0)
    model = dataset.model(truths[0].obj_id)
    empty = Target(np.zeros_like(obs.mask, dtype=bool), model)
    assert estimate_target(create("ppf"), obs, empty)[2] == "empty mask"
    blind = dataclasses.replace(obs.observation, depth=np.zeros_like(obs.depth))
    target = Target(obs.mask == truths[0].instance_id, model)
    assert estimate_target(create("ppf"), blind, target)[2] == "no valid depth in the mask"


def test_an_oracle_on_a_false_detection_is_told_why_it_has_no_pose(dataset):
    """A segment over the bare bin floor covers no object: the oracle has no true pose, and says so."""
    obs, truths = dataset.load(0, 0)
    floor = (obs.mask == 0) & (obs.depth > 0)
    ys, xs = np.nonzero(floor)
    patch = np.zeros_like(floor)
    patch[ys[0] : ys[0] + 3, xs[0] : xs[0] + 3] = True
    patch &= floor
    estimate, _, why = estimate_target(create("oracle"), obs, Target(patch, dataset.model(truths[0].obj_id)))
    assert estimate is None and "covers no object" in why, why


def test_missing_model_is_recorded(dataset, tmp_path):
    import shutil

    from binpick.perception.segmentation.segmenter import create as create_segmenter

    copy = tmp_path / "copy"
    shutil.copytree(dataset.root, copy)
    _, truths = dataset.load(0, 0)
    (copy / "models" / f"obj_{truths[0].obj_id:06d}.ply").unlink()
    for segmenter in (None, create_segmenter("learned")):
        results = list(
            run_on_dataset(create("oracle"), BopDataset(copy), progress=False, segmenter=segmenter)
        )
        missing = [r for r in results if r.reason and "model could not be loaded" in r.reason]
        assert missing and any(r.estimated for r in results), segmenter
        if segmenter is None:  # on gt masks nothing else fails
            assert all(r.estimated for r in results if r not in missing)


def test_estimate_and_score_cli(dataset, tmp_path):
    results = tmp_path / "oracle.csv"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "binpick.tasks.cli",
            "estimate",
            "--estimator",
            "oracle",
            "--dataset",
            str(dataset.root),
            "--segmenter",
            "gt",
            "--out",
            str(results),
        ],
        check=True,
        capture_output=True,
    )
    assert len(read_results(results)) > 0
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "binpick.tasks.cli",
            "score",
            "--dataset",
            str(dataset.root),
            "--results",
            str(results),
            "--json",
            str(tmp_path / "s.json"),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    last = out.stdout.strip().splitlines()[-1]
    assert last == "AR 1.0000"
    assert json.loads((tmp_path / "s.json").read_text())["overall"]["ar"] == pytest.approx(1.0)
