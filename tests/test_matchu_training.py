"""`binpick train`: renders training-split data, logs, validates with a full AR, checkpoints, resumes."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch

from binpick.perception.matchu.train import TrainConfig, train

TINY = {
    "seed": 3,
    "train_scenes": 2,
    "val_scenes": 1,
    "val_bop_scenes": 1,
    "batch_size": 2,
    "steps": 3,
    "log_every": 1,
    "validate_every": 3,
    "checkpoint_every": 3,
    "val_pose_targets": 2,
}


def test_train_logs_validates_checkpoints_and_resumes(tmp_path):
    config_path = tmp_path / "tiny.json"
    config_path.write_text(json.dumps(TINY))
    out = tmp_path / "run"
    subprocess.run(
        [sys.executable, "-m", "binpick.tasks.cli", "train", "--config", str(config_path), "--out", str(out)],
        check=True,
        capture_output=True,
    )
    rows = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    train_rows = [r for r in rows if r["kind"] == "train"]
    val_rows = [r for r in rows if r["kind"] == "val"]
    assert [r["step"] for r in train_rows] == [1, 2, 3] and train_rows[-1]["samples"] == 6
    assert len(val_rows) == 1 and 0.0 <= val_rows[0]["val_ar"] <= 1.0 and "val_inlier_ratio" in val_rows[0]
    assert (out / "checkpoint.pt").exists() and (out / "loss_curve.png").exists()
    weights = torch.load(out / "matchu.pt", weights_only=False)
    assert weights["meta"]["samples_seen"] == 6 and weights["meta"]["seed"] == 3
    # resume: two more steps continue the count instead of starting over
    config = TrainConfig.from_json(config_path)
    config.steps = 5
    train(config, out)
    rows = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if r["kind"] == "train"][-2:] == [4, 5]


def test_training_on_the_test_split_is_refused(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({**TINY, "data": {"split": "test"}}))
    config = TrainConfig.from_json(path)
    with pytest.raises(ValueError, match="train split only"):
        train(config, tmp_path / "run")


def test_auto_precision_is_bf16_only_where_it_pays(monkeypatch):
    import binpick.perception.matchu.train as training

    assert training.resolve_precision("fp32", torch.device("cuda")) == "fp32"
    assert training.resolve_precision("auto", torch.device("cuda")) == "bf16"
    monkeypatch.setattr(training, "cpu_has_amx", lambda: False)
    assert training.resolve_precision("auto", torch.device("cpu")) == "fp32"
    monkeypatch.setattr(training, "cpu_has_amx", lambda: True)
    assert training.resolve_precision("auto", torch.device("cpu")) == "bf16"
    with pytest.raises(ValueError, match="expected one of"):
        training.check_config(TrainConfig(precision="fp16"))


def test_warm_start_copies_what_matches_and_refuses_what_does_not(tmp_path):
    from binpick.perception.matchu.network import MatchUNet, NetworkConfig
    from binpick.perception.matchu.train import warm_start

    older = MatchUNet(NetworkConfig(fusion_layers=1, colors_in_3d=True))
    newer = MatchUNet(NetworkConfig(fusion_layers=2, colors_in_3d=False))
    copied, total = warm_start(newer, older.state_dict(), tmp_path / "older.pt")
    assert 0 < copied < total
    image = "image_encoder"
    for name, tensor in newer.state_dict().items():
        if name.startswith(image):
            assert torch.equal(tensor, older.state_dict()[name])
    # the first point layer takes colours in one and not the other: it keeps its own initialisation
    first = "point_encoder.point_mlp.0.weight"
    assert newer.state_dict()[first].shape != older.state_dict()[first].shape
    with pytest.raises(ValueError, match="none of its 1 tensors"):
        warm_start(newer, {"unrelated.weight": torch.zeros(3)}, tmp_path / "other.pt")
