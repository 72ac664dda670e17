"""Writing one rendered scene to plain files a person can open, plus a labelled overview image."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from binpick.sim.observation import Capture

if TYPE_CHECKING:
    from binpick.sim.scene import BinScene


def colorize_depth(depth: np.ndarray) -> np.ndarray:
    """Depth as a BGR colour map (near = warm), black where there is no reading."""
    valid = depth > 0
    image = np.zeros((*depth.shape, 3), dtype=np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [1, 99])
        scaled = np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
        image = cv2.applyColorMap(((1 - scaled) * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
        image[~valid] = 0
    return image


def colorize_mask(mask: np.ndarray) -> np.ndarray:
    """Instance ids as distinct BGR colours (background black)."""
    palette = np.array(
        [
            [0, 0, 0],
            [230, 25, 75],
            [60, 180, 75],
            [255, 225, 25],
            [0, 130, 200],
            [245, 130, 48],
            [145, 30, 180],
            [70, 240, 240],
            [240, 50, 230],
            [210, 245, 60],
            [250, 190, 212],
        ],
        dtype=np.uint8,
    )
    return palette[np.mod(mask, len(palette))][..., ::-1].copy()


def overview_image(obs: Capture) -> np.ndarray:
    """RGB | depth | instance mask side by side, each object labelled with its id and name (BGR)."""
    panels = [obs.rgb[..., ::-1].copy(), colorize_depth(obs.depth), colorize_mask(obs.mask)]
    for instance_id in obs.ids:
        rows, cols = np.nonzero(obs.mask == instance_id)
        if len(rows) == 0:
            continue
        label = f"{instance_id}:{obs.names.get(int(instance_id), '')}"
        org = (int(cols.mean()) - 30, int(rows.mean()))
        for panel in (panels[0], panels[2]):
            cv2.putText(panel, label, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(panel, label, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return np.concatenate(panels, axis=1)


def write_scene_files(scene: BinScene, obs: Capture, out: Path) -> dict[str, Path]:
    """rgb.png, depth.png (uint16 millimetres), mask.png (uint8 instance ids), overview.png, scene.json."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {name: out / f"{name}.png" for name in ("rgb", "depth", "mask", "overview")}
    cv2.imwrite(str(paths["rgb"]), obs.rgb[..., ::-1])
    cv2.imwrite(str(paths["depth"]), np.clip(np.round(obs.depth * 1000), 0, 65535).astype(np.uint16))
    cv2.imwrite(str(paths["mask"]), obs.mask.astype(np.uint8))
    cv2.imwrite(str(paths["overview"]), overview_image(obs))
    description = {
        "seed": scene.seed,
        "split": scene.config.split,
        "K": obs.K.tolist(),
        "T_world_cam": obs.T_world_cam.tolist(),
        "image_size": [obs.width, obs.height],
        "depth_png_unit_m": 0.001,
        "objects": [
            {
                "instance_id": inst.instance_id,
                "name": inst.name,
                "T_world_obj": inst.T_world_obj.tolist(),
                "T_cam_obj": (np.linalg.inv(obs.T_world_cam) @ inst.T_world_obj).tolist(),
                "visib_fract": inst.visib_fract.get(obs.camera),
            }
            for inst in scene.instances
        ],
    }
    paths["scene"] = out / "scene.json"
    paths["scene"].write_text(json.dumps(description, indent=1))
    return paths
