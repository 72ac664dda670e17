"""Point-pair-feature voting (Drost et al., CVPR 2010), vectorised with numpy, with optional ICP.

Offline, every ordered pair of model points (m_r, m_i) is described by the quantised feature
F = (|d|, angle(n_r, d), angle(n_i, d), angle(n_r, n_i)) and stored with the angle alpha_m that turns
the pair about the x axis once m_r is moved to the origin with n_r along x. Online, pairs of scene
points look up matching model pairs; each match votes for (model reference point, alpha_m - alpha_s)
in the accumulator of its scene reference point. Peaks give poses; poses are clustered and the cluster
with the most votes wins.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from binpick.perception.baselines.common import NoDepthError, model_cloud, observed_cloud, refine_icp
from binpick.perception.pointcloud import Cloud
from binpick.perception.types import PoseEstimate, Target
from binpick.sim.observation import Observation


def _align_to_x(normals: np.ndarray) -> np.ndarray:
    """Rotations (N, 3, 3) taking each unit normal onto +x."""
    x_axis = np.array([1.0, 0.0, 0.0])
    axis = np.cross(normals, x_axis)
    sin = np.linalg.norm(axis, axis=1)
    cos = normals @ x_axis
    angle = np.arctan2(sin, cos)
    safe = sin > 1e-9
    rotvec = np.zeros_like(normals)
    rotvec[safe] = axis[safe] / sin[safe, None] * angle[safe, None]
    opposite = ~safe & (cos < 0)
    rotvec[opposite] = [0.0, 0.0, np.pi]
    return Rotation.from_rotvec(rotvec).as_matrix()


def _pair_features(p_r, n_r, p_i, n_i, distance_step: float, angle_step: float):
    d = p_i - p_r
    length = np.linalg.norm(d, axis=1)
    unit = d / np.maximum(length, 1e-12)[:, None]

    def angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0))

    f = np.stack(
        [
            np.floor(length / distance_step),
            np.floor(angle(n_r, unit) / angle_step),
            np.floor(angle(n_i, unit) / angle_step),
            np.floor(angle(n_r, n_i) / angle_step),
        ],
        axis=1,
    ).astype(np.int64)
    return f[:, 0] * 1_000_000 + f[:, 1] * 10_000 + f[:, 2] * 100 + f[:, 3]


def _alpha(rotations: np.ndarray, p_r: np.ndarray, p_i: np.ndarray) -> np.ndarray:
    """Angle about x that brings each (rotated) pair partner into the x-y half plane with y > 0."""
    moved = np.einsum("nij,nj->ni", rotations, p_i - p_r)
    return np.arctan2(-moved[:, 2], moved[:, 1])


@dataclass
class PPFModel:
    """Hash table of a model's point pair features, as sorted arrays."""

    cloud: Cloud
    keys: np.ndarray
    reference: np.ndarray
    alpha: np.ndarray
    rotations: np.ndarray
    distance_step: float
    angle_step: float


def build_model(cloud: Cloud, distance_step: float, angle_step: float) -> PPFModel:
    n = len(cloud)
    ref, other = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    keep = ref != other
    ref, other = ref[keep], other[keep]
    keys = _pair_features(
        cloud.points[ref],
        cloud.normals[ref],
        cloud.points[other],
        cloud.normals[other],
        distance_step,
        angle_step,
    )
    rotations = _align_to_x(cloud.normals)
    alpha = _alpha(rotations[ref], cloud.points[ref], cloud.points[other])
    order = np.argsort(keys, kind="stable")
    return PPFModel(cloud, keys[order], ref[order], alpha[order], rotations, distance_step, angle_step)


class PPFEstimator:
    """Drost point pair feature voting with pose clustering and optional ICP."""

    name = "ppf"

    def __init__(
        self,
        voxel_fraction: float = 0.05,
        angle_bins: int = 30,
        reference_fraction: float = 0.2,
        alpha_bins: int = 30,
        icp: bool = True,
        candidates: int = 5,
        seed: int = 0,
    ) -> None:
        self.voxel_fraction = voxel_fraction
        self.angle_step = np.pi / angle_bins
        self.reference_fraction = reference_fraction
        self.alpha_bins = alpha_bins
        self.icp = icp
        self.candidates = candidates
        self.seed = seed
        self._models: dict[str, PPFModel] = {}

    def _model(self, target: Target, voxel: float) -> PPFModel:
        key = f"{target.model.mesh_hash}:{voxel:.6f}"
        if key not in self._models:
            cloud = model_cloud(target, voxel, np.random.default_rng(self.seed))
            self._models[key] = build_model(cloud, voxel, self.angle_step)
        return self._models[key]

    def _vote(self, model: PPFModel, scene: Cloud, rng: np.random.Generator, diameter: float):
        n_ref = max(1, int(len(scene) * self.reference_fraction))
        refs = np.sort(rng.choice(len(scene), size=min(n_ref, len(scene)), replace=False))
        tree = cKDTree(scene.points)
        neighbours = tree.query_ball_point(scene.points[refs], r=diameter)
        scene_rot = _align_to_x(scene.normals[refs])
        poses, votes = [], []
        alpha_step = 2 * np.pi / self.alpha_bins
        n_model = len(model.cloud)
        for k, ref in enumerate(refs):
            partners = np.array([j for j in neighbours[k] if j != ref], dtype=np.int64)
            if len(partners) == 0:
                continue
            p_r = np.broadcast_to(scene.points[ref], (len(partners), 3))
            n_r = np.broadcast_to(scene.normals[ref], (len(partners), 3))
            keys = _pair_features(
                p_r,
                n_r,
                scene.points[partners],
                scene.normals[partners],
                model.distance_step,
                model.angle_step,
            )
            alpha_s = _alpha(
                np.broadcast_to(scene_rot[k], (len(partners), 3, 3)), p_r, scene.points[partners]
            )
            lo = np.searchsorted(model.keys, keys, side="left")
            hi = np.searchsorted(model.keys, keys, side="right")
            counts = hi - lo
            if counts.sum() == 0:
                continue
            pair_index = np.repeat(np.arange(len(keys)), counts)
            starts = np.repeat(lo - np.cumsum(counts) + counts, counts)
            entries = np.arange(counts.sum()) + starts
            alpha = model.alpha[entries] - alpha_s[pair_index]
            alpha_bin = (
                np.floor(np.mod(alpha + np.pi, 2 * np.pi) / alpha_step).astype(np.int64) % self.alpha_bins
            )
            accumulator = np.bincount(
                model.reference[entries] * self.alpha_bins + alpha_bin, minlength=n_model * self.alpha_bins
            )
            for peak in np.argsort(accumulator)[::-1][:2]:
                if accumulator[peak] == 0:
                    break
                m_r, a_bin = divmod(int(peak), self.alpha_bins)
                angle = (a_bin + 0.5) * alpha_step - np.pi
                rot_x = Rotation.from_rotvec([angle, 0.0, 0.0]).as_matrix()
                rotation = scene_rot[k].T @ rot_x @ model.rotations[m_r]
                translation = scene.points[ref] - rotation @ model.cloud.points[m_r]
                pose = np.eye(4)
                pose[:3, :3], pose[:3, 3] = rotation, translation
                poses.append(pose)
                votes.append(float(accumulator[peak]))
        return poses, np.array(votes)

    def _cluster(
        self, poses: list[np.ndarray], votes: np.ndarray, diameter: float
    ) -> list[tuple[np.ndarray, float]]:
        order = np.argsort(votes)[::-1]
        clusters: list[dict] = []
        for i in order:
            pose = poses[i]
            for cluster in clusters:
                head = cluster["head"]
                close = np.linalg.norm(pose[:3, 3] - head[:3, 3]) < 0.1 * diameter
                angle = np.degrees(
                    np.arccos(np.clip((np.trace(pose[:3, :3] @ head[:3, :3].T) - 1) / 2, -1, 1))
                )
                if close and angle < 20.0:
                    cluster["members"].append(i)
                    cluster["votes"] += votes[i]
                    break
            else:
                clusters.append({"head": pose, "members": [i], "votes": votes[i]})
        clusters.sort(key=lambda c: -c["votes"])
        result = []
        for cluster in clusters[: self.candidates]:
            members = cluster["members"]
            weights = votes[members]
            quats = Rotation.from_matrix(np.stack([poses[m][:3, :3] for m in members])).as_quat()
            quats[quats @ quats[0] < 0] *= -1
            mean = np.eye(4)
            mean[:3, :3] = Rotation.from_quat((quats * weights[:, None]).sum(0)).as_matrix()
            mean[:3, 3] = np.average(np.stack([poses[m][:3, 3] for m in members]), axis=0, weights=weights)
            result.append((mean, float(cluster["votes"])))
        return result

    def estimate(self, obs: Observation, target: Target) -> PoseEstimate | None:
        start = time.perf_counter()
        diameter = target.model.diameter
        voxel = max(diameter * self.voxel_fraction, 0.002)
        rng = np.random.default_rng(self.seed)
        try:
            scene = observed_cloud(obs, target, voxel)
        except NoDepthError:
            return None
        model = self._model(target, voxel)
        poses, votes = self._vote(model, scene, rng, diameter)
        if not poses:
            return None
        hypotheses = self._cluster(poses, votes, diameter)
        if self.icp:
            refined = []
            for pose, _ in hypotheses:
                pose, fitness, rmse = refine_icp(model.cloud, scene, pose, voxel * 1.5)
                refined.append((pose, fitness - rmse / voxel * 0.01))
            hypotheses = sorted(refined, key=lambda h: -h[1])
        best, score = hypotheses[0]
        return PoseEstimate(
            T_cam_obj=best, score=score, runtime=time.perf_counter() - start, hypotheses=hypotheses
        )
