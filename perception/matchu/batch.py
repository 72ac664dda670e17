"""Turning prepared inputs into network tensors (coordinates divided by the object diameter)."""

from __future__ import annotations

import numpy as np
import torch

from binpick.perception.matchu.inputs import CloudInputs, MatchUInputs


def _cloud(
    clouds: list[CloudInputs], scales: np.ndarray, device: torch.device, dtype: torch.dtype
) -> dict[str, torch.Tensor]:
    def stack(name: str, kind: torch.dtype = dtype) -> torch.Tensor:
        return torch.as_tensor(np.stack([getattr(c, name) for c in clouds]), dtype=kind, device=device)

    # divide in float64 before the cast so that float64 batches stay exact
    points = torch.as_tensor(
        np.stack([c.points for c in clouds]) / scales[:, None, None], dtype=dtype, device=device
    )
    return {
        "points": points,
        "normals": stack("normals"),
        "colors": stack("colors"),
        "knn": stack("knn", torch.int64),
        "superpoints": stack("superpoints", torch.int64),
        "patches": stack("patches", torch.int64),
        "node": stack("node", torch.int64),
    }


def collate_cloud(cloud: CloudInputs, diameter: float, dtype: torch.dtype = torch.float32) -> dict:
    """One cloud as a batch of one (coordinates divided by the object's diameter)."""
    return _cloud([cloud], np.array([diameter], dtype=np.float64), torch.device("cpu"), dtype)


def collate(
    items: list[MatchUInputs],
    poses: list[np.ndarray] | None = None,
    device: torch.device | str = "cpu",
    dtype: torch.dtype = torch.float32,
) -> dict:
    """Batch of inputs; `poses` (T_cam_obj in metres) become diameter-normalised `T` for training."""
    device = torch.device(device)
    scales = np.array([item.diameter for item in items], dtype=np.float64)
    crops = np.stack([item.crop for item in items]).astype(np.float32) / 255.0
    batch = {
        "model": _cloud([i.model for i in items], scales, device, dtype),
        "scene": _cloud([i.scene for i in items], scales, device, dtype),
        "crop": torch.as_tensor(crops, dtype=dtype, device=device).permute(0, 3, 1, 2).contiguous(),
        "crop_K": torch.as_tensor(np.stack([i.crop_K for i in items]), dtype=dtype, device=device),
    }
    if poses is not None:
        normalised = np.stack(poses).astype(np.float64).copy()
        normalised[:, :3, 3] /= scales[:, None]
        batch["T"] = torch.as_tensor(normalised, dtype=dtype, device=device)
    return batch
