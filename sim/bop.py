"""BOP-format datasets: export rendered bin scenes, and read any BOP dataset back into Observations.

Layout (https://github.com/thodan/bop_toolkit/blob/master/docs/bop_datasets_format.md):
DIR/models/obj_XXXXXX.ply (mm) + models_info.json, DIR/camera.json, DIR/<split>/<scene_id:06d>/ with
scene_camera.json, scene_gt.json, scene_gt_info.json, rgb/, depth/ (uint16 PNG times depth_scale mm),
mask/ and mask_visib/. This exporter writes one image per scene (im_id 0); the reader takes any.
Extra file `models/models_names.json` maps obj_id to the testbed's object names.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from binpick.objects.library import split_names
from binpick.objects.mesh_io import load_mesh_file
from binpick.objects.model import ObjectModel
from binpick.sim.config import SceneConfig
from binpick.sim.observation import Capture, GroundTruth, Observation
from binpick.sim.ply import write_textured_ply

DEPTH_SCALE = 0.1  # depth PNG unit: 0.1 mm, up to 6.5 m
NAMES_FILE = "models_names.json"


def _write_json(path: Path, data: object) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def _bbox(mask: np.ndarray) -> list[int]:
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return [-1, -1, -1, -1]
    return [
        int(cols.min()),
        int(rows.min()),
        int(cols.max() - cols.min() + 1),
        int(rows.max() - rows.min() + 1),
    ]


def object_ids(split: str, n_procedural: int) -> dict[str, int]:
    """Stable BOP object ids: position in the split's name list, from 1."""
    return {name: i + 1 for i, name in enumerate(split_names(split, n_procedural=n_procedural))}


def models_info_entry(model: ObjectModel) -> dict:
    """models_info.json entry in millimetres, symmetries included."""
    lo, size = model.bbox_min * 1000, model.bbox_size * 1000
    entry = {
        "diameter": model.diameter * 1000,
        "min_x": lo[0],
        "min_y": lo[1],
        "min_z": lo[2],
        "size_x": size[0],
        "size_y": size[1],
        "size_z": size[2],
    }
    if len(model.symmetries_discrete):
        discrete = []
        for transform in model.symmetries_discrete:
            scaled = np.asarray(transform, dtype=np.float64).copy()
            scaled[:3, 3] *= 1000
            discrete.append(scaled.reshape(-1).tolist())
        entry["symmetries_discrete"] = discrete
    if model.symmetries_continuous:
        entry["symmetries_continuous"] = [
            {"axis": list(s.axis), "offset": [o * 1000 for o in s.offset]}
            for s in model.symmetries_continuous
        ]
    return {k: (float(v) if isinstance(v, np.floating) else v) for k, v in entry.items()}


def write_models(root: Path, models: dict[int, ObjectModel]) -> None:
    folder = root / "models"
    folder.mkdir(parents=True, exist_ok=True)
    info, names = {}, {}
    for obj_id, model in sorted(models.items()):
        write_textured_ply(model, folder / f"obj_{obj_id:06d}.ply")
        info[str(obj_id)] = models_info_entry(model)
        names[str(obj_id)] = model.name
    _write_json(folder / "models_info.json", info)
    _write_json(folder / NAMES_FILE, names)


def _save_png(path: Path, image: np.ndarray) -> None:
    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write {path}")


@dataclass
class ExportSummary:
    root: Path
    scenes: int
    objects: int
    failed: list[tuple[int, str]] = field(default_factory=list)


def _write_camera(root: Path, config: SceneConfig) -> None:
    intr = config.camera.intrinsics
    _write_json(
        root / "camera.json",
        {
            "cx": intr.cx,
            "cy": intr.cy,
            "fx": intr.fx,
            "fy": intr.fy,
            "width": intr.width,
            "height": intr.height,
            "depth_scale": DEPTH_SCALE,
        },
    )


def _write_instance(
    folder: Path, im: int, gt_index: int, obs, instance, T_cam_world: np.ndarray, obj_id: int
):
    """The masks of one instance, and its scene_gt and scene_gt_info entries."""
    T_cam_obj = T_cam_world @ instance.T_world_obj
    gt = {
        "cam_R_m2c": T_cam_obj[:3, :3].reshape(-1).tolist(),
        "cam_t_m2c": (T_cam_obj[:3, 3] * 1000).tolist(),
        "obj_id": obj_id,
    }
    visib = obs.mask == instance.instance_id
    full = obs.full_masks.get(instance.instance_id, visib)
    _save_png(folder / "mask" / f"{im:06d}_{gt_index:06d}.png", full.astype(np.uint8) * 255)
    _save_png(folder / "mask_visib" / f"{im:06d}_{gt_index:06d}.png", visib.astype(np.uint8) * 255)
    px_all = int(full.sum())
    info = {
        "bbox_obj": _bbox(full),
        "bbox_visib": _bbox(visib),
        "px_count_all": px_all,
        "px_count_valid": int((full & (obs.depth > 0)).sum()),
        "px_count_visib": int(visib.sum()),
        "visib_fract": float(visib.sum() / px_all) if px_all else 0.0,
    }
    return gt, info


def _write_scene(
    folder: Path, scene, ids: dict[str, int], used: dict[int, ObjectModel], scene_index: int
) -> list[dict]:
    """One rendered scene as a BOP scene folder (image 0); returns its BOP19 targets (instances at least
    10 % visible) and records the models it used in `used`."""
    obs = scene.capture()
    for sub in ("rgb", "depth", "mask", "mask_visib"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    im = 0
    _save_png(folder / "rgb" / f"{im:06d}.png", obs.rgb[..., ::-1])
    depth_units = np.round(obs.depth * 1000.0 / DEPTH_SCALE)
    _save_png(folder / "depth" / f"{im:06d}.png", np.clip(depth_units, 0, 65535).astype(np.uint16))
    T_cam_world = np.linalg.inv(obs.T_world_cam)
    gt, gt_info = [], []
    counts: dict[int, int] = {}
    for gt_index, instance in enumerate(scene.instances):
        model = scene.object_models[gt_index]
        obj_id = ids[model.name]
        used[obj_id] = model
        if instance.visib_fract.get(obs.camera, 0.0) >= 0.1:
            counts[obj_id] = counts.get(obj_id, 0) + 1
        entry, info = _write_instance(folder, im, gt_index, obs, instance, T_cam_world, obj_id)
        gt.append(entry)
        gt_info.append(info)
    _write_json(folder / "scene_gt.json", {str(im): gt})
    _write_json(folder / "scene_gt_info.json", {str(im): gt_info})
    _write_json(
        folder / "scene_camera.json",
        {
            str(im): {
                "cam_K": obs.K.reshape(-1).tolist(),
                "depth_scale": DEPTH_SCALE,
                "cam_R_w2c": T_cam_world[:3, :3].reshape(-1).tolist(),
                "cam_t_w2c": (T_cam_world[:3, 3] * 1000).tolist(),
            }
        },
    )
    return [
        {"im_id": im, "inst_count": n, "obj_id": obj_id, "scene_id": scene_index}
        for obj_id, n in sorted(counts.items())
    ]


def export_dataset(
    root: str | Path,
    split: str = "test",
    n_scenes: int = 10,
    seed: int = 0,
    config: SceneConfig | None = None,
    dataset_split: str = "test",
    progress: bool = True,
) -> ExportSummary:
    """Render `n_scenes` seeded bin scenes (seed, seed+1, ...) into a BOP dataset rooted at `root`.

    A scene that cannot be built is skipped and reported; the others are written.
    """
    from binpick.sim.errors import SceneError
    from binpick.sim.scene import BinScene

    root = Path(root)
    config = replace(config or SceneConfig(), split=split)
    if config.catalogue is not None:  # a user's catalogue: ids by its order
        from binpick.objects.catalogue import load_catalogue

        ids = {name: i + 1 for i, name in enumerate(load_catalogue(config.catalogue).names)}
    else:
        ids = object_ids(split, config.n_procedural)
    used: dict[int, ObjectModel] = {}
    failed: list[tuple[int, str]] = []
    _write_camera(root, config)
    targets = []
    for scene_index in tqdm(range(n_scenes), desc="scenes", unit="scene", disable=not progress):
        try:
            scene = BinScene(config, seed=seed + scene_index)
        except SceneError as error:
            failed.append((scene_index, str(error)))
            continue
        with scene:
            targets += _write_scene(
                root / dataset_split / f"{scene_index:06d}", scene, ids, used, scene_index
            )
    write_models(root, used)
    _write_json(root / f"{dataset_split}_targets_bop19.json", targets)
    return ExportSummary(root=root, scenes=n_scenes - len(failed), objects=len(used), failed=failed)


# ---- reading ---------------------------------------------------------------------------------------
@dataclass
class BopGroundTruth:
    """One annotated object instance of a BOP image."""

    instance_id: int  # gt index + 1, the value of this object in Capture.mask
    obj_id: int
    name: str
    T_cam_obj: np.ndarray  # (4, 4), metres
    visib_fract: float | None = None


class BopDataset:
    """Read a BOP dataset (this project's exports or any BOP dataset on disk)."""

    def __init__(self, root: str | Path, split: str = "test") -> None:
        self.root = Path(root)
        self.split = split
        if not (self.root / "models").is_dir():
            raise FileNotFoundError(f"'{self.root}' is not a BOP dataset root: it has no models/ folder")
        if not (self.root / split).is_dir():
            raise FileNotFoundError(f"BOP dataset '{self.root}' has no '{split}/' folder")
        self._models: dict[int, ObjectModel] = {}

    @cached_property
    def models_info(self) -> dict[int, dict]:
        path = self.root / "models" / "models_info.json"
        return {int(k): v for k, v in json.loads(path.read_text()).items()} if path.exists() else {}

    @cached_property
    def names(self) -> dict[int, str]:
        path = self.root / "models" / NAMES_FILE
        if path.exists():
            return {int(k): v for k, v in json.loads(path.read_text()).items()}
        return {obj_id: f"obj_{obj_id:06d}" for obj_id in self.models_info}

    def model_path(self, obj_id: int) -> Path:
        return self.root / "models" / f"obj_{obj_id:06d}.ply"

    def model(self, obj_id: int) -> ObjectModel:
        """The object's model in metres, in the model file's own frame, with models_info symmetries."""
        if obj_id not in self._models:
            self._models[obj_id] = self._load_model(obj_id)
        return self._models[obj_id]

    def _load_model(self, obj_id: int) -> ObjectModel:
        model = load_mesh_file(
            self.model_path(obj_id), units="mm", name=self.names.get(obj_id), recentre=False
        )
        from binpick.objects.catalogue import bop_symmetries

        model.symmetries_discrete, model.symmetries_continuous = bop_symmetries(
            self.models_info.get(obj_id, {})
        )
        model.source = "bop"
        return model

    def scene_ids(self) -> list[int]:
        return sorted(
            int(p.name) for p in (self.root / self.split).iterdir() if p.is_dir() and p.name.isdigit()
        )

    def _scene_json(self, scene_id: int, name: str) -> dict:
        path = self.root / self.split / f"{scene_id:06d}" / name
        return json.loads(path.read_text()) if path.exists() else {}

    def images(self) -> Iterator[tuple[int, int]]:
        """(scene_id, im_id) of every annotated image."""
        for scene_id in self.scene_ids():
            for im_id in sorted(int(k) for k in self._scene_json(scene_id, "scene_camera.json")):
                yield scene_id, im_id

    def _image_path(self, folder: Path, sub: str, im_id: int) -> Path:
        for suffix in (".png", ".jpg", ".tif"):
            path = folder / sub / f"{im_id:06d}{suffix}"
            if path.exists():
                return path
        raise FileNotFoundError(f"no {sub} image {im_id:06d} in {folder}")

    def load(self, scene_id: int, im_id: int) -> tuple[Capture, list[BopGroundTruth]]:
        """The frame (instance ids = gt index + 1 in its mask) and the ground truth of one image."""
        folder = self.root / self.split / f"{scene_id:06d}"
        cam = self._scene_json(scene_id, "scene_camera.json")[str(im_id)]
        gts = self._scene_json(scene_id, "scene_gt.json").get(str(im_id), [])
        infos = self._scene_json(scene_id, "scene_gt_info.json").get(str(im_id), [])
        rgb = cv2.imread(str(self._image_path(folder, "rgb", im_id)), cv2.IMREAD_COLOR)[..., ::-1].copy()
        depth_raw = cv2.imread(str(self._image_path(folder, "depth", im_id)), cv2.IMREAD_UNCHANGED)
        depth = (depth_raw.astype(np.float32) * float(cam.get("depth_scale", 1.0)) / 1000.0).astype(
            np.float32
        )
        mask = np.zeros(depth.shape, dtype=np.int32)
        truths = []
        for gt_index, gt in enumerate(gts):
            instance_id = gt_index + 1
            mask_path = folder / "mask_visib" / f"{im_id:06d}_{gt_index:06d}.png"
            if mask_path.exists():
                visible = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE) > 0
                mask[visible & (mask == 0)] = instance_id
            pose = np.eye(4)
            pose[:3, :3] = np.asarray(gt["cam_R_m2c"], dtype=np.float64).reshape(3, 3)
            pose[:3, 3] = np.asarray(gt["cam_t_m2c"], dtype=np.float64) / 1000.0
            info = infos[gt_index] if gt_index < len(infos) else {}
            truths.append(
                BopGroundTruth(
                    instance_id=instance_id,
                    obj_id=int(gt["obj_id"]),
                    name=self.names.get(int(gt["obj_id"]), ""),
                    T_cam_obj=pose,
                    visib_fract=info.get("visib_fract"),
                )
            )
        T_world_cam = np.eye(4)
        if "cam_R_w2c" in cam:
            T_cam_world = np.eye(4)
            T_cam_world[:3, :3] = np.asarray(cam["cam_R_w2c"], dtype=np.float64).reshape(3, 3)
            T_cam_world[:3, 3] = np.asarray(cam["cam_t_w2c"], dtype=np.float64) / 1000.0
            T_world_cam = np.linalg.inv(T_cam_world)
        observation = Observation(
            rgb=rgb,
            depth=depth,
            K=np.asarray(cam["cam_K"], dtype=np.float64).reshape(3, 3),
            T_world_cam=T_world_cam,
            camera=f"bop/{scene_id}/{im_id}",
        )
        truth = GroundTruth(
            mask=mask,
            ids=np.unique(mask[mask > 0]),
            names={t.instance_id: t.name for t in truths},
            poses={t.instance_id: T_world_cam @ t.T_cam_obj for t in truths},
        )
        return Capture(observation, truth), truths


def held_out_export(folder: str | Path, split: str, scenes: int, seed: int, objects: int) -> BopDataset:
    """The benchmarks' held-out export of `scenes` bins of `objects` objects of `split` from `seed`,
    rendered into `folder/{split}_s{seed}_n{scenes}_k{objects}` the first time and read back after."""
    root = Path(folder) / f"{split}_s{seed}_n{scenes}_k{objects}"
    if not (root / "models" / "models_info.json").exists():
        export_dataset(
            root,
            split=split,
            n_scenes=scenes,
            seed=seed,
            config=SceneConfig(num_objects=objects, split=split),
        )
    return BopDataset(root)
