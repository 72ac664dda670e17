"""Grasp planning from an estimated object pose: the object's annotated grasps moved by the estimate,
filtered by an approach cone from above, by MuJoCo distance queries between a proxy of the hand (fingers
opened to the grasp's width plus a margin, palm with its approach sweep) and the bin, table and other
objects, and by IK reachability; ranked by grasp quality and clearance. The planner never sees the true
pose."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from objects.grasps import PANDA_HAND, grasp_slides, hand_boxes
from objects.model import ObjectModel
from sim.builder import PROXY_BODY, READY_QPOS, STATIC_GEOMS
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
    # The fingers open to the grasp width plus this on each side (capped at the hand's full opening):
    # room for pose error without sweeping fully open fingers into walls and neighbours.
    finger_margin: float = 0.012
    max_ik_checks: int = 12  # distinct poses (depth and turn variants of a failed one are skipped)
    # Shallower variants (m back along the approach), which lift the fingertips off the floor for flat
    # objects: a grasp moves back as far as its contacts stay on the object (GraspSet.slides), or by
    # `pad_tolerance` in any case (the contacts then sit nearer the fingertips, still on the pads).
    depth_offsets: tuple[float, ...] = (0.0, 0.004, 0.008, 0.012)
    pad_tolerance: float = 0.004
    min_turn_deg: float = 5.0  # grasps closer than this to their most upright turn are not turned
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
        self._finger_geoms = self._proxy_geoms[:2]  # the -y finger, the +y finger, then the palm
        self._palm_geom = int(self._proxy_geoms[2])
        self._static_geoms = [model.geom(n).id for n in STATIC_GEOMS]
        # What objects rest on: the hand must clear it, but distance from it earns no score (a flat
        # object's best grasp has its fingertips just above the floor).
        self._support_geoms = {model.geom(n).id for n in ("table", "bin_floor")}

    def _collision_geoms(self, instance_id: int) -> list[int]:
        model = self.scene.model
        body = self.scene.body_id(instance_id)
        return [
            int(g)
            for g in np.nonzero(model.geom_bodyid == body)[0]
            if model.geom_contype[g] or model.geom_conaffinity[g]
        ]

    def _obstacles(self, target_instance: int, near: np.ndarray) -> list[int]:
        """Static scenery plus collision geoms of the other objects still in the bin near the grasp."""
        geoms = list(self._static_geoms)
        for instance in self.scene.instances:
            if instance.instance_id == target_instance or not self.scene.in_play(instance.instance_id):
                continue
            body = self.scene.body_id(instance.instance_id)
            reach = self.scene.object_models[instance.instance_id - 1].diameter / 2 + 0.3
            if np.linalg.norm(self.scene.data.xpos[body] - near) <= reach:
                geoms += self._collision_geoms(instance.instance_id)
        return geoms

    def opening(self, width: float) -> float:
        """The finger gap to approach a grasp of this width with."""
        return float(min(PANDA_HAND.max_width, width + 2 * self.config.finger_margin))

    def clearance(
        self,
        T_world_tcp: np.ndarray,
        obstacles: list[int],
        cap: float,
        opening: float | None = None,
        palm_obstacles: list[int] | tuple[int, ...] = (),
    ) -> float:
        """Smallest distance (capped) from the hand proxy at this TCP pose, fingers `opening` apart
        (default: fully open), to the obstacles. The floor and table must be cleared by min_clearance but
        do not count toward the clearance; `palm_obstacles` must not touch the palm and do not count
        either (a penetration returns its negative distance)."""
        from scipy.spatial.transform import Rotation

        model, data = self.scene.model, self.scene.data
        for centre, geom in zip(_finger_centres(opening), self._finger_geoms, strict=True):
            model.geom_pos[geom] = centre
        x, y, z, w = Rotation.from_matrix(T_world_tcp[:3, :3]).as_quat()
        data.mocap_pos[self._mocap] = T_world_tcp[:3, 3]
        data.mocap_quat[self._mocap] = [w, x, y, z]
        mujoco.mj_kinematics(model, data)
        fromto = np.zeros(6)
        for geom in palm_obstacles:
            distance = mujoco.mj_geomDistance(model, data, int(self._palm_geom), int(geom), cap, fromto)
            if distance < 0:
                return distance
        best = cap
        for proxy in self._proxy_geoms:
            for geom in obstacles:
                distance = mujoco.mj_geomDistance(model, data, int(proxy), int(geom), cap, fromto)
                if distance < self.config.min_clearance:
                    return distance
                if geom not in self._support_geoms:
                    best = min(best, distance)
        return best

    def _park_proxy(self) -> None:
        self.scene.data.mocap_pos[self._mocap] = [0.0, 0.0, -10.0]
        mujoco.mj_kinematics(self.scene.model, self.scene.data)

    def candidates(self, T_world_obj: np.ndarray, model: ObjectModel) -> dict[str, np.ndarray]:
        """Every grasp variant to consider, in the world frame: each annotation with both finger
        assignments, also turned about its closing axis to approach as straight down as it can (same
        contacts: on a flat object only near-vertical grasps keep the fingertips off the floor), each at
        the depth offsets it allows. Returns poses, quality, widths, annotation index and `turned`."""
        grasps = model.grasps
        base = np.einsum("ij,njk->nik", T_world_obj, grasps.poses)
        base = np.concatenate([base, base @ FLIP_ABOUT_APPROACH])
        index = np.tile(np.arange(len(grasps)), 2)
        upright = _turned_towards_down(base)
        cos_turn = (np.einsum("nij,nij->n", upright[:, :3, :3], base[:, :3, :3]) - 1) / 2
        moved = cos_turn < np.cos(np.radians(self.config.min_turn_deg))
        turned = np.concatenate([np.zeros(len(base), dtype=bool), np.ones(int(moved.sum()), dtype=bool)])
        base = np.concatenate([base, upright[moved]])
        index = np.concatenate([index, index[moved]])
        slides = grasps.slides[index]
        if turned.any():  # slides along the new approach, measured on the mesh in the object frame
            T_obj_tcp = np.einsum("ij,njk->nik", np.linalg.inv(T_world_obj), base[turned])
            slides[turned] = grasp_slides(model, T_obj_tcp, grasps.widths[index[turned]])
        reach = np.maximum(slides, self.config.pad_tolerance) + 1e-9
        variants, indices, flags, depths = [], [], [], []
        for offset in self.config.depth_offsets:
            keep = offset <= reach
            shifted = base[keep].copy()
            shifted[:, :3, 3] -= shifted[:, :3, 2] * offset
            variants.append(shifted)
            indices.append(index[keep])
            flags.append(turned[keep])
            depths.append(np.full(int(keep.sum()), offset))
        index, depth = np.concatenate(indices), np.concatenate(depths)
        return {
            "poses": np.concatenate(variants),
            "quality": grasps.scores[index] - self.config.depth_penalty * depth,
            "widths": grasps.widths[index],
            "index": index,
            "turned": np.concatenate(flags),
        }

    def plan(self, T_world_obj: np.ndarray, model: ObjectModel, instance_id: int) -> PlanResult:
        """The best grasp on `instance_id` given its estimated pose, or why there is none. IK is checked
        from the ready pose, where every pick starts."""
        if len(model.grasps) == 0:
            return PlanResult(None, f"object '{model.name}' has no grasp the hand can make")
        found = self.candidates(T_world_obj, model)
        poses, quality, widths, index = found["poses"], found["quality"], found["widths"], found["index"]
        turned = found["turned"]
        down = -poses[:, 2, 2]  # approach z-axis . (0, 0, -1)
        in_cone = down >= np.cos(np.radians(self.config.approach_cone_deg))
        # Prefer the finger orientation whose hand x-axis points away from the robot base (wrist comfort).
        comfort = poses[:, :3, 0] @ np.array([0.0, -1.0, 0.0])
        result = PlanResult(None, "", candidates=len(poses), in_cone=int(in_cone.sum()))
        if not in_cone.any():
            result.reason = "no grasp approaches from above within the cone"
            return result
        obstacles = self._obstacles(instance_id, T_world_obj[:3, 3])
        # A turned grasp's palm was never checked against the object itself (the annotation's was): it
        # is, against the object where the estimate puts it.
        target_geoms = self._collision_geoms(instance_id)
        ranked = []
        with self.scene.object_moved_to(instance_id, T_world_obj):
            try:
                for k in np.nonzero(in_cone)[0]:
                    gap = self.clearance(
                        poses[k],
                        obstacles,
                        self.config.clearance_cap,
                        self.opening(widths[k]),
                        palm_obstacles=target_geoms if turned[k] else (),
                    )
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
        failed: list[np.ndarray] = []
        checks = 0
        for score, k, gap in ranked:
            if checks >= self.config.max_ik_checks:
                break
            if any(_near(poses[k], pose) for pose in failed):
                continue  # a depth or turn variant of a pose the arm could not reach
            checks += 1
            pregrasp = poses[k].copy()
            pregrasp[:3, 3] -= poses[k][:3, 2] * self.config.pregrasp_distance
            q_pre, ok_pre = self.ik.solve(pregrasp, READY_QPOS)
            ok_grasp = ok_pre and self.ik.solve(poses[k], q_pre)[1]
            if not ok_grasp:
                failed.append(poses[k])
            else:
                result.grasp = Grasp(
                    poses[k],
                    float(widths[k]),
                    float(score),
                    float(gap),
                    int(index[k]),
                    opening=self.opening(widths[k]),
                )
                result.reason = "ok"
                return result
        result.reason = f"none of the {checks} best distinct collision-free grasps is reachable"
        return result


def _turned_towards_down(poses: np.ndarray) -> np.ndarray:
    """Each TCP pose rotated about its own closing (y) axis so its approach (z) comes closest to world
    -z; the grasp centre and closing axis are unchanged."""
    down_local = np.einsum("nji,j->ni", poses[:, :3, :3], np.array([0.0, 0.0, -1.0]))
    angle = np.arctan2(down_local[:, 0], down_local[:, 2])
    c, s = np.cos(angle), np.sin(angle)
    about_y = np.zeros((len(poses), 3, 3))
    about_y[:, 0, 0], about_y[:, 0, 2], about_y[:, 1, 1] = c, s, 1.0
    about_y[:, 2, 0], about_y[:, 2, 2] = -s, c
    turned = poses.copy()
    turned[:, :3, :3] = poses[:, :3, :3] @ about_y
    return turned


def _near(a: np.ndarray, b: np.ndarray, distance: float = 0.015, angle_deg: float = 15.0) -> bool:
    """Whether two TCP poses are within `distance` and `angle_deg` of each other."""
    cos = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2
    return bool(np.linalg.norm(a[:3, 3] - b[:3, 3]) < distance and cos > np.cos(np.radians(angle_deg)))


@lru_cache(maxsize=256)
def _finger_centres(opening: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Centres of the two finger boxes of `hand_boxes` (the -y one first) at this finger gap."""
    return tuple((lo + hi) / 2 for lo, hi in hand_boxes(PANDA_HAND, opening=opening)[:2])
