"""Steps the geometric baselines share: the observed cloud, the model cloud, ICP refinement."""

from __future__ import annotations

import numpy as np
import open3d as o3d

from perception.errors import NoDepthError
from perception.pointcloud import Cloud, estimate_normals, lift_masked_depth, voxel_downsample
from perception.types import Target
from sim.observation import Observation


def observed_cloud(obs: Observation, target: Target, voxel: float, min_points: int = 30) -> Cloud:
    """Masked depth lifted to the camera frame, downsampled, with camera-facing normals."""
    if not target.mask.any():
        raise NoDepthError("empty mask")
    cloud = lift_masked_depth(obs, target.mask, erode=1)
    if len(cloud) < min_points:
        cloud = lift_masked_depth(obs, target.mask)
    if len(cloud) < min_points:
        raise NoDepthError(f"only {len(cloud)} valid depth pixels in the mask (need {min_points})")
    cloud = voxel_downsample(cloud, voxel)
    return estimate_normals(cloud, radius=voxel * 2.5)


def model_cloud(target: Target, voxel: float, rng: np.random.Generator) -> Cloud:
    """Surface samples of the CAD model with normals, at the same density as the observed cloud."""
    area = float(
        0.5
        * np.linalg.norm(
            np.cross(*np.diff(target.model.vertices[target.model.faces], axis=1).transpose(1, 0, 2)), axis=1
        ).sum()
    )
    n = int(np.clip(area / voxel**2 * 1.5, 500, 20000))
    sample = target.model.sample_surface(n, rng)
    return voxel_downsample(Cloud(sample.points, sample.normals, sample.colors), voxel)


def refine_icp(
    model: Cloud, scene: Cloud, T_cam_obj: np.ndarray, max_distance: float, iterations: int = 40
) -> tuple[np.ndarray, float, float]:
    """Point-to-plane ICP of the observed points onto the model surface.

    Registering scene -> model (not model -> scene) makes the fitness meaningful for partial views: the
    fraction of observed points that lie on the posed model. Returns (T_cam_obj, fitness, inlier RMSE).
    """
    result = o3d.pipelines.registration.registration_icp(
        scene.to_open3d(),
        model.to_open3d(),
        max_distance,
        np.linalg.inv(T_cam_obj),
        o3d.pipelines.registration.TransformationEstimationPointToPlane(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=iterations),
    )
    return np.linalg.inv(np.asarray(result.transformation)), float(result.fitness), float(result.inlier_rmse)
