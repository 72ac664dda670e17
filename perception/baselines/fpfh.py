"""FPFH + RANSAC global registration with point-to-plane ICP (Open3D), scaled by the object diameter."""

from __future__ import annotations

import time

import numpy as np
import open3d as o3d

from binpick.perception.baselines.common import NoDepthError, model_cloud, observed_cloud, refine_icp
from binpick.perception.types import PoseEstimate, Target
from binpick.sim.observation import Observation

o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)


class FPFHEstimator:
    """Open3D's feature-matching pipeline: FPFH descriptors, RANSAC on mutual matches, then ICP."""

    name = "fpfh"

    def __init__(
        self,
        voxel_fraction: float = 0.04,
        ransac_iterations: int = 100_000,
        mutual_filter: bool = False,
        icp: bool = True,
        seed: int = 0,
    ) -> None:
        self.mutual_filter = mutual_filter
        self.voxel_fraction = voxel_fraction
        self.ransac_iterations = ransac_iterations
        self.icp = icp
        self.seed = seed

    def _features(self, cloud, voxel: float):
        return o3d.pipelines.registration.compute_fpfh_feature(
            cloud.to_open3d(), o3d.geometry.KDTreeSearchParamHybrid(radius=voxel * 5, max_nn=100)
        )

    def estimate(self, obs: Observation, target: Target) -> PoseEstimate | None:
        start = time.perf_counter()
        voxel = max(target.model.diameter * self.voxel_fraction, 0.002)
        rng = np.random.default_rng(self.seed)
        try:
            scene = observed_cloud(obs, target, voxel)
        except NoDepthError:
            return None
        model = model_cloud(target, voxel, rng)
        o3d.utility.random.seed(self.seed)
        result = o3d.pipelines.registration.registration_ransac_based_on_feature_matching(
            model.to_open3d(),
            scene.to_open3d(),
            self._features(model, voxel),
            self._features(scene, voxel),
            self.mutual_filter,
            voxel * 1.5,
            o3d.pipelines.registration.TransformationEstimationPointToPoint(False),
            3,
            [
                o3d.pipelines.registration.CorrespondenceCheckerBasedOnEdgeLength(0.9),
                o3d.pipelines.registration.CorrespondenceCheckerBasedOnDistance(voxel * 1.5),
            ],
            o3d.pipelines.registration.RANSACConvergenceCriteria(self.ransac_iterations, 0.999),
        )
        pose, fitness = np.asarray(result.transformation), float(result.fitness)
        if self.icp:
            pose, fitness, _ = refine_icp(model, scene, pose, voxel * 1.5)
        return PoseEstimate(T_cam_obj=pose, score=fitness, runtime=time.perf_counter() - start)
