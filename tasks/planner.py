"""Grasp planning from an estimated object pose: the object's annotated grasps moved by the estimate,
filtered by an approach cone from above, by MuJoCo distance queries between a proxy of the open hand
(with its approach sweep) and the bin, table and other objects, and by IK reachability; ranked by grasp
quality and clearance. The planner never sees the true pose."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from objects.model import ObjectModel
from sim.builder import PROXY_BODY, STATIC_GEOMS
from sim.scene import BinScene
from tasks.ik import ArmIK
from tasks.outcome import Grasp

FLIP_ABOUT_APPROACH = np.diag([-1.0, -1.0, 1.0, 1.0])  # the same grasp with the fingers swapped


@dataclass(frozen=True)
class PlannerConfig:
    approach_cone_deg: float = 50.0  # max angle between the approach and straight down
    min_clearance: float = 0.003  # m between the hand proxy and any obstacle
    clearance_cap: float = 0.03  # clearance beyond this earns no extra score
    clearance_weight: float = 0.5
    verticality_weight: float = 0.3
    pregrasp_distance: float = 0.10
    max_ik_checks: int = 8
    depth_offsets: tuple[float, ...] = (0.0, 0.005, 0.010)  # shallower variants (m back along the approach)
    depth_penalty: float = 10.0  # score lost per metre of shallower grasp


@dataclass
class PlanResult:
    grasp: Grasp | None
    reason: str  # "ok" or why there is no grasp
    candidates: int = 0
    in_cone: int = 0
    collision_free: int = 0


class GraspPlanner:
    """Chooses a grasp for one target of a BinScene from an estimated T_world_obj."""

    def __init__(self, scene: BinScene, ik: ArmIK, config: PlannerConfig | None = None) -> None:
        self.scene = scene
        self.ik = ik
        self.config = config or PlannerConfig()
        model = scene.model
        self._proxy_body = model.body(PROXY_BODY).id
        self._mocap = int(model.body_mocapid[self._proxy_body])
        self._proxy_geoms = np.nonzero(model.geom_bodyid == self._proxy_body)[0]
        self._static_geoms = [model.geom(n).id for n in STATIC_GEOMS]

    def _obstacles(self, target_instance: int, near: np.ndarray) -> list[int]:
        """Static scenery plus collision geoms of other objects still in the bin near the grasp."""
        model = self.scene.model
        geoms = list(self._static_geoms)
        for instance in self.scene.instances:
            if instance.instance_id == target_instance or not self.scene.in_play(instance.instance_id):
                continue
            body = self.scene.body_id(instance.instance_id)
            reach = self.scene.object_models[instance.instance_id - 1].diameter / 2 + 0.3
            if np.linalg.norm(self.scene.data.xpos[body] - near) > reach:
                continue
            geoms += [
                g
                for g in np.nonzero(model.geom_bodyid == body)[0]
                if model.geom_contype[g] or model.geom_conaffinity[g]
            ]
        return geoms

    def clearance(self, T_world_tcp: np.ndarray, obstacles: list[int], cap: float) -> float:
        """Smallest distance (capped) from the hand proxy at this TCP pose to the obstacles."""
        from scipy.spatial.transform import Rotation

        model, data = self.scene.model, self.scene.data
        x, y, z, w = Rotation.from_matrix(T_world_tcp[:3, :3]).as_quat()
        data.mocap_pos[self._mocap] = T_world_tcp[:3, 3]
        data.mocap_quat[self._mocap] = [w, x, y, z]
        mujoco.mj_kinematics(model, data)
        best = cap
        fromto = np.zeros(6)
        for proxy in self._proxy_geoms:
            for geom in obstacles:
                distance = mujoco.mj_geomDistance(model, data, int(proxy), int(geom), cap, fromto)
                best = min(best, distance)
                if best < self.config.min_clearance:
                    return best
        return best

    def _park_proxy(self) -> None:
        self.scene.data.mocap_pos[self._mocap] = [0.0, 0.0, -10.0]
        mujoco.mj_kinematics(self.scene.model, self.scene.data)

    def plan(
        self, T_world_obj: np.ndarray, model: ObjectModel, instance_id: int, q_arm: np.ndarray
    ) -> PlanResult:
        grasps = model.grasps
        if len(grasps) == 0:
            return PlanResult(None, f"object '{model.name}' has no grasp the hand can make")
        base = np.einsum("ij,njk->nik", T_world_obj, grasps.poses)
        base = np.concatenate([base, base @ FLIP_ABOUT_APPROACH])
        variants, offsets = [], []
        for offset in self.config.depth_offsets:
            shifted = base.copy()
            shifted[:, :3, 3] -= shifted[:, :3, 2] * offset
            variants.append(shifted)
            offsets.append(np.full(len(base), offset))
        poses, depth = np.concatenate(variants), np.concatenate(offsets)
        repeats = 2 * len(self.config.depth_offsets)
        quality = np.tile(grasps.scores, repeats) - self.config.depth_penalty * depth
        widths = np.tile(grasps.widths, repeats)
        index = np.tile(np.arange(len(grasps)), repeats)
        down = -poses[:, 2, 2]  # approach z-axis . (0, 0, -1)
        in_cone = down >= np.cos(np.radians(self.config.approach_cone_deg))
        # Prefer the finger orientation whose hand x-axis points away from the robot base (wrist comfort).
        comfort = poses[:, :3, 0] @ np.array([0.0, -1.0, 0.0])
        result = PlanResult(None, "", candidates=len(poses), in_cone=int(in_cone.sum()))
        if not in_cone.any():
            result.reason = "no grasp approaches from above within the cone"
            return result
        obstacles = self._obstacles(instance_id, T_world_obj[:3, 3])
        ranked = []
        try:
            for k in np.nonzero(in_cone)[0]:
                gap = self.clearance(poses[k], obstacles, self.config.clearance_cap)
                if gap < self.config.min_clearance:
                    continue
                score = (
                    quality[k]
                    + self.config.clearance_weight * gap / self.config.clearance_cap
                    + self.config.verticality_weight * down[k]
                    + 0.1 * comfort[k]
                )
                ranked.append((score, k, gap))
        finally:
            self._park_proxy()
        result.collision_free = len(ranked)
        if not ranked:
            result.reason = "every grasp in the cone collides with the bin or other objects"
            return result
        ranked.sort(key=lambda item: -item[0])
        for score, k, gap in ranked[: self.config.max_ik_checks]:
            pregrasp = poses[k].copy()
            pregrasp[:3, 3] -= poses[k][:3, 2] * self.config.pregrasp_distance
            q_pre, ok_pre = self.ik.solve(pregrasp, q_arm)
            if not ok_pre:
                continue
            _, ok_grasp = self.ik.solve(poses[k], q_pre)
            if ok_grasp:
                result.grasp = Grasp(poses[k], float(widths[k]), float(score), float(gap), int(index[k]))
                result.reason = "ok"
                return result
        result.reason = f"none of the {min(len(ranked), self.config.max_ik_checks)} best collision-free grasps is reachable"
        return result
