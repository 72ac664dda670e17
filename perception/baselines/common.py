"""Steps the geometric baselines share: the observed cloud, the model cloud, ICP refinement."""

from __future__ import annotations

import numpy as np

from binpick.perception.errors import NoDepthError
from binpick.perception.pointcloud import Cloud, estimate_normals, lift_masked_depth, voxel_downsample
from binpick.perception.types import Target
from binpick.sim.observation import Observation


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

    Written here rather than Open3D's `registration_icp`, whose parallel correspondence search gives
    different last digits from run to run (30 runs on one input: 8 distinct results with one OpenMP
    thread), which a RANSAC downstream can turn into another hypothesis: campaign rows must not depend
    on the number of workers. Nearest neighbours by scipy's KD-tree, a Gauss-Newton step on the
    linearised point-to-plane error, Open3D's stopping rule (fitness and RMSE change below 1e-6).
    """
    from scipy.spatial import cKDTree
    from scipy.spatial.transform import Rotation

    tree = cKDTree(model.points)
    T_obj_cam = np.linalg.inv(T_cam_obj)
    points = np.ascontiguousarray(scene.points, dtype=np.float64)
    fitness, rmse = 0.0, 0.0
    for _ in range(iterations):
        moved = points @ T_obj_cam[:3, :3].T + T_obj_cam[:3, 3]
        distance, index = tree.query(moved, k=1, distance_upper_bound=max_distance)
        matched = np.isfinite(distance)
        new_fitness = float(matched.mean()) if len(points) else 0.0
        new_rmse = float(np.sqrt(np.mean(distance[matched] ** 2))) if matched.any() else 0.0
        if matched.sum() < 6:
            fitness, rmse = new_fitness, new_rmse
            break
        if abs(new_fitness - fitness) < 1e-6 and abs(new_rmse - rmse) < 1e-6:
            fitness, rmse = new_fitness, new_rmse
            break
        fitness, rmse = new_fitness, new_rmse
        p, q, n = moved[matched], model.points[index[matched]], model.normals[index[matched]]
        jacobian = np.hstack([np.cross(p, n), n])  # d/d(rotation vector, translation) of (p - q) . n
        residual = np.sum((p - q) * n, axis=1)
        step = np.linalg.lstsq(jacobian.T @ jacobian, -(jacobian.T @ residual), rcond=None)[0]
        update = np.eye(4)
        update[:3, :3] = Rotation.from_rotvec(step[:3]).as_matrix()
        update[:3, 3] = step[3:]
        T_obj_cam = update @ T_obj_cam
    return np.linalg.inv(T_obj_cam), fitness, rmse
