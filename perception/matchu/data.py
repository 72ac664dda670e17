"""Training samples rendered from the simulator: training-split objects only, domain randomisation on.

Samples are written in shards (one `.npz` per scene) so rendering resumes where it stopped and the
training loop can read them back without the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from binpick.perception.matchu.inputs import CloudInputs, InputConfig, MatchUInputs, prepare_inputs
from binpick.perception.pointcloud import Cloud

CLOUD_FIELDS = ("points", "normals", "colors", "knn", "superpoints", "patches", "node")
INDEX_FIELDS = {"knn", "superpoints", "patches", "node"}


@dataclass(frozen=True)
class DataConfig:
    split: str = "train"
    min_objects: int = 3
    max_objects: int = 8
    min_visib_fract: float = 0.3
    n_procedural: int = 500
    # draw the bins from a user's catalogue (objects.catalogue) instead of `split`
    catalogue: str | None = None
    bin: str = "tray"  # the bin preset (sim.config.BIN_PRESETS)


@dataclass
class Sample:
    inputs: MatchUInputs
    T_cam_obj: np.ndarray
    name: str


def render_scene_samples(seed: int, data: DataConfig, inputs: InputConfig) -> list[Sample]:
    """Targets of one randomised training scene, prepared exactly as at inference."""
    from binpick.sim import BinConfig, BinScene, RandomizationConfig, SceneConfig, SceneError

    rng = np.random.default_rng([seed, 17])
    config = SceneConfig(
        num_objects=int(rng.integers(data.min_objects, data.max_objects + 1)),
        split=data.split,
        catalogue=data.catalogue,
        bin=BinConfig.preset(data.bin),
        randomization=RandomizationConfig(),
        n_procedural=data.n_procedural,
    )
    if config.split == "test":
        raise ValueError("MatchU never trains on the test split")
    try:
        scene = BinScene(config, seed=seed)
    except SceneError:
        return []
    samples = []
    with scene:
        obs = scene.capture()
        T_cam_world = np.linalg.inv(obs.T_world_cam)
        for instance, model in zip(scene.instances, scene.object_models, strict=True):
            if instance.visib_fract.get("overhead", 0) < data.min_visib_fract:
                continue
            mask = obs.mask == instance.instance_id
            prepared = prepare_inputs(obs.observation, mask, model, inputs, scene.rng)
            if prepared is not None:
                samples.append(Sample(prepared, T_cam_world @ instance.T_world_obj, model.name))
    return samples


def _pack(samples: list[Sample]) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {}
    for side in ("model", "scene"):
        for name in CLOUD_FIELDS:
            values = np.stack([getattr(getattr(s.inputs, side), name) for s in samples])
            arrays[f"{side}_{name}"] = values.astype(np.int16 if name in INDEX_FIELDS else np.float32)
    arrays["crop"] = np.stack([s.inputs.crop for s in samples])
    arrays["crop_K"] = np.stack([s.inputs.crop_K for s in samples])
    arrays["diameter"] = np.array([s.inputs.diameter for s in samples])
    arrays["T_cam_obj"] = np.stack([s.T_cam_obj for s in samples])
    arrays["name"] = np.array([s.name for s in samples])
    return arrays


def unpack(arrays: dict[str, np.ndarray]) -> list[Sample]:
    samples = []
    for k in range(len(arrays["diameter"])):
        clouds = {}
        for side in ("model", "scene"):
            fields = {
                n: arrays[f"{side}_{n}"][k].astype(np.int64 if n in INDEX_FIELDS else np.float64)
                for n in CLOUD_FIELDS
            }
            clouds[side] = CloudInputs(**fields)
        scene = clouds["scene"]
        inputs = MatchUInputs(
            model=clouds["model"],
            scene=scene,
            crop=arrays["crop"][k],
            crop_K=arrays["crop_K"][k],
            diameter=float(arrays["diameter"][k]),
            scene_full=Cloud(scene.points, scene.normals, scene.colors),
        )
        samples.append(Sample(inputs, arrays["T_cam_obj"][k], str(arrays["name"][k])))
    return samples


def render_shards(
    folder: Path, seeds: range, data: DataConfig, inputs: InputConfig, desc: str = "rendering"
) -> list[Path]:
    """Render one shard per seed into `folder` (skipping shards already there); returns all shard paths."""
    import os
    import tempfile

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for seed in tqdm(seeds, desc=desc, unit="scene"):
        path = folder / f"scene_{seed:07d}.npz"
        if not path.exists():
            samples = render_scene_samples(seed, data, inputs)
            fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
            with os.fdopen(fd, "wb") as handle:
                np.savez(handle, **(_pack(samples) if samples else {"diameter": np.zeros(0)}))
            os.replace(tmp, path)
        paths.append(path)
    return paths


def load_shards(paths: list[Path]) -> list[Sample]:
    samples = []
    for path in paths:
        with np.load(path) as data:
            arrays = {name: data[name] for name in data.files}
        if len(arrays.get("diameter", [])):
            samples.extend(unpack(arrays))
    return samples
