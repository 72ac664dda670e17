"""Training frames for the segmenter, rendered from the simulator: training-split objects only, domain
randomisation on (lights, table and bin textures, camera pose), 1 to 10 objects a bin.

Each scene gives two frames: the bin as it settled and the bin with a random part of its objects taken
out (what the camera sees between picks). Frames are kept at the network's resolution, one `.npz` per
scene, so rendering resumes where it stopped and training reads them without the simulator.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from binpick.perception.segmentation.inputs import downsample
from binpick.sim.config import MAX_OBJECTS


@dataclass(frozen=True)
class SegDataConfig:
    split: str = "train"
    min_objects: int = 1
    max_objects: int = 10
    n_procedural: int = 2000
    stride: int = 2  # network resolution = camera resolution / stride
    # draw the bins from a user's catalogue (objects.catalogue) instead of `split`
    catalogue: str | None = None
    bin: str = "tray"  # the bin preset (sim.config.BIN_PRESETS); "tray,tote": each scene draws one
    # the share of scenes whose objects are all one plain colour (a grey metal, or a tinted one), and of
    # scenes that hold copies of one object only: bins of untextured industrial parts, touching
    plain: float = 0.0
    copies: float = 0.0


@dataclass
class Frame:
    """One frame at network resolution; `mask` holds instance ids (0 = background)."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres
    mask: np.ndarray  # (H, W) uint8
    K: np.ndarray  # (3, 3)
    visib: np.ndarray | None = None  # (MAX_OBJECTS + 1,) visible fraction by instance id, when rendered


def _frame(capture, stride: int, visibility: bool) -> Frame:
    rgb, depth, K = downsample(capture.observation, stride)
    h, w = depth.shape
    mask = capture.mask[: h * stride : stride, : w * stride : stride].astype(np.uint8)
    visib = None
    if visibility:
        visib = np.zeros(MAX_OBJECTS + 1, np.float32)
        for instance_id, full in capture.full_masks.items():
            total = int(full.sum())
            visib[instance_id] = float((capture.mask == instance_id).sum()) / total if total else 0.0
    return Frame(rgb, depth, mask, K, visib)


def render_scene_frames(seed: int, config: SegDataConfig, visibility: bool = False) -> list[Frame]:
    """The frames of one randomised scene (none if the scene could not be built); with `visibility`,
    each instance's visible fraction too (validation: BOP's 10 % floor)."""
    from binpick.sim import BinConfig, BinScene, RandomizationConfig, SceneConfig, SceneError

    if config.split == "test":
        raise ValueError("the segmenter never trains on the test split")
    rng = np.random.default_rng([seed, 29])
    num_objects = int(rng.integers(config.min_objects, config.max_objects + 1))
    bins = BinConfig.presets(config.bin)
    scene_config = SceneConfig(
        num_objects=num_objects,
        split=config.split,
        catalogue=config.catalogue,
        # one bin draws nothing, so its scenes stay those rendered before mixed bins existed
        bin=bins[int(rng.integers(len(bins)))] if len(bins) > 1 else bins[0],
        randomization=RandomizationConfig(),
        n_procedural=config.n_procedural,
    )
    scene_config = _industrial(scene_config, seed, config)
    try:
        scene = BinScene(scene_config, seed=seed)
    except SceneError:
        return []
    with scene:
        frames = [_frame(scene.capture(visibility=visibility), config.stride, visibility)]
        ids = [i.instance_id for i in scene.instances]
        if len(ids) > 1:
            taken = rng.choice(ids, size=int(rng.integers(1, len(ids))), replace=False)
            for instance_id in taken:
                scene.remove_object(int(instance_id))
            frames.append(_frame(scene.capture(visibility=visibility), config.stride, visibility))
    return frames


def _industrial(scene_config, seed: int, config: SegDataConfig):
    """The scene made plain (one colour for every object) and/or copies of one object, each with its
    share of the seeds; drawn from a generator of their own, so configs without them render the very
    scenes they rendered before."""
    from dataclasses import replace

    from binpick.sim.scene import choose_objects

    if not (config.plain or config.copies):
        return scene_config
    rng = np.random.default_rng([seed, 31])
    if rng.random() < config.copies:
        name = choose_objects(replace(scene_config, num_objects=1), rng)[0]
        scene_config = replace(scene_config, object_names=(name,) * scene_config.num_objects)
    if rng.random() < config.plain:
        grey = rng.uniform(70, 220)
        colour = np.clip(grey + rng.uniform(-12, 12, size=3), 0, 255).round().astype(int)
        scene_config = replace(scene_config, plain_colour=tuple(int(c) for c in colour))
    return scene_config


def shard_path(folder: Path, seed: int) -> Path:
    return folder / f"scene_{seed:07d}.npz"


def render_shards(
    folder: Path,
    seeds: range | list[int],
    config: SegDataConfig,
    desc: str = "rendering",
    visibility: bool = False,
) -> None:
    """One shard per seed into `folder`, skipping shards already there (written atomically)."""
    folder.mkdir(parents=True, exist_ok=True)
    for seed in tqdm(seeds, desc=desc, unit="scene"):
        path = shard_path(folder, seed)
        if path.exists():
            continue
        frames = render_scene_frames(seed, config, visibility)
        arrays = {}
        if frames:
            arrays = {
                "rgb": np.stack([f.rgb for f in frames]),
                "depth": np.stack([f.depth for f in frames]).astype(np.float32),
                "mask": np.stack([f.mask for f in frames]),
                "K": np.stack([f.K for f in frames]),
            }
            if visibility:
                arrays["visib"] = np.stack([f.visib for f in frames])
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
        with os.fdopen(fd, "wb") as handle:
            np.savez_compressed(handle, **(arrays or {"K": np.zeros((0, 3, 3))}))
        os.replace(tmp, path)


def load_frames(paths: list[Path]) -> list[Frame]:
    frames = []
    for path in paths:
        try:
            with np.load(path) as data:
                if len(data["K"]) == 0:
                    continue
                arrays = {name: data[name] for name in data.files}
        except (OSError, ValueError, KeyError):  # a shard being written by a parallel renderer
            continue
        for k in range(len(arrays["K"])):
            visib = arrays["visib"][k] if "visib" in arrays else None
            frames.append(
                Frame(arrays["rgb"][k], arrays["depth"][k], arrays["mask"][k], arrays["K"][k], visib)
            )
    return frames
