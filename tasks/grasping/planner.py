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

from objects.grasps import grasp_slides
from objects.model import ObjectModel
from sim.builder import STATIC_GEOMS
from sim.panda import PANDA, hand_boxes
from sim.scene import BinScene
from tasks.grasping.ik import ArmIK
from tasks.grasping.outcome import Reason

FLIP_ABOUT_APPROACH = np.diag([-1.0, -1.0, 1.0, 1.0])  # the same grasp with the fingers swapped


@dataclass
class Grasp:
    """A parallel-jaw grasp in the world frame, chosen from the estimated pose only."""

    T_world_tcp: np.ndarray  # (4, 4): z = approach, y = closing axis
    width: float
    score: float
    clearance: float
    index: int  # which annotation of the object (in its grasp set)
    opening: float = PANDA.full_opening  # finger gap for the approach, metres
    pregrasp_distance: float = PANDA.pregrasp_distance  # the straight approach starts this far back

    @property
    def approach(self) -> np.ndarray:
        return self.T_world_tcp[:3, 2]

    @property
    def T_world_pregrasp(self) -> np.ndarray:
        """Where the straight approach starts: `pregrasp_distance` back along the approach."""
        pose = self.T_world_tcp.copy()
        pose[:3, 3] -= self.approach * self.pregrasp_distance
        return pose

    def as_dict(self) -> dict:
        return {
            "T_world_tcp": self.T_world_tcp.tolist(),
            "width": self.width,
            "score": self.score,
            "clearance": self.clearance,
            "index": self.index,
            "opening": self.opening,
        }


@dataclass
class GraspCandidates:
    """Grasp variants of one object in the world frame, one row each."""

    poses: np.ndarray  # (N, 4, 4) T_world_tcp
    quality: np.ndarray  # (N,) annotation score less the depth penalty
    widths: np.ndarray  # (N,) contact distance, metres
    index: np.ndarray  # (N,) annotation index in the object's grasp set
    turned: np.ndarray  # (N,) bool: turned about the closing axis to come straight down

    def __len__(self) -> int:
        return len(self.poses)


@dataclass(frozen=True)
class PlannerConfig:
    approach_cone_deg: float = 50.0  # max angle between the approach and straight down
    min_clearance: float = 0.003  # m between the hand proxy and any obstacle
    clearance_cap: float = 0.03  # clearance beyond this earns no extra score
    clearance_weight: float = 0.5
    verticality_weight: float = 0.3
    # Preference for the hand's x-axis pointing away from the robot base (wrist comfort), per unit cosine.
    comfort_weight: float = 0.1
    # Other objects whose centre is farther than their radius plus this from the grasp are not checked.
    neighbour_reach: float = 0.3
    pregrasp_distance: float = PANDA.pregrasp_distance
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
    """The chosen grasp, or the reason there is none (always `NO_REACHABLE_GRASP`) with a detail."""

    grasp: Grasp | None
    reason: Reason | None = None  # None when a grasp was found
    detail: str = ""
    candidates: int = 0
    in_cone: int = 0
    collision_free: int = 0

    @property
    def ok(self) -> bool:
        return self.grasp is not None

    def fail(self, detail: str) -> PlanResult:
        self.grasp, self.reason, self.detail = None, Reason.NO_REACHABLE_GRASP, detail
        return self


class GraspPlanner:
    """Chooses a grasp for one target of a BinScene from an estimated T_world_obj."""

    def __init__(self, scene: BinScene, ik: ArmIK, config: PlannerConfig | None = None) -> None:
        self.scene = scene
        self.ik = ik
        self.config = config or PlannerConfig()
        model = scene.model
        self._mocap = int(model.body_mocapid[model.body(PANDA.proxy_body).id])
        self._proxy_geoms = [model.geom(name).id for name in PANDA.proxy_geoms]
        self._finger_geoms = self._proxy_geoms[:2]  # the -y finger, the +y finger (hand_boxes order)
        self._palm_geom = self._proxy_geoms[2]
        # The palm box sweeps this planner's own approach (its pre-grasp distance).
        lo, hi = hand_boxes(PANDA.hand, sweep=self.config.pregrasp_distance)[2]
        half = (hi - lo) / 2
        model.geom_size[self._palm_geom] = half
        model.geom_pos[self._palm_geom] = (hi + lo) / 2
        model.geom_rbound[self._palm_geom] = float(np.linalg.norm(half))  # the broad phase's sphere
        model.geom_aabb[self._palm_geom] = np.concatenate([np.zeros(3), half])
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
            reach = (
                self.scene.object_models[instance.instance_id - 1].diameter / 2 + self.config.neighbour_reach
            )
            if np.linalg.norm(self.scene.data.xpos[body] - near) <= reach:
                geoms += self._collision_geoms(instance.instance_id)
        return geoms

    def opening(self, width: float) -> float:
        """The finger gap to approach a grasp of this width with."""
        return float(min(PANDA.hand.max_width, width + 2 * self.config.finger_margin))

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

    def candidates(self, T_world_obj: np.ndarray, model: ObjectModel) -> GraspCandidates:
        """Every grasp variant to consider, in the world frame: each annotation with both finger
        assignments, also turned about its closing axis to approach as straight down as it can (same
        contacts: on a flat object only near-vertical grasps keep the fingertips off the floor), each at
        the depth offsets it allows."""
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
        return GraspCandidates(
            poses=np.concatenate(variants),
            quality=grasps.scores[index] - self.config.depth_penalty * depth,
            widths=grasps.widths[index],
            index=index,
            turned=np.concatenate(flags),
        )

    def plan(self, T_world_obj: np.ndarray, model: ObjectModel, instance_id: int) -> PlanResult:
        """The best grasp on `instance_id` given its estimated pose, or why there is none. IK is checked
        from the ready pose, where every pick starts."""
        if len(model.grasps) == 0:
            return PlanResult(None).fail(f"object '{model.name}' has no grasp the hand can make")
        found = self.candidates(T_world_obj, model)
        poses, quality, widths, index, turned = (
            found.poses,
            found.quality,
            found.widths,
            found.index,
            found.turned,
        )
        down = -poses[:, 2, 2]  # approach z-axis . (0, 0, -1)
        in_cone = down >= np.cos(np.radians(self.config.approach_cone_deg))
        # Prefer the finger orientation whose hand x-axis points away from the robot base (wrist comfort).
        comfort = poses[:, :3, 0] @ np.array([0.0, -1.0, 0.0])
        result = PlanResult(None, candidates=len(poses), in_cone=int(in_cone.sum()))
        if not in_cone.any():
            return result.fail("no grasp approaches from above within the cone")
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
                        + self.config.comfort_weight * comfort[k]
                    )
                    ranked.append((score, k, gap))
            finally:
                self._park_proxy()
        result.collision_free = len(ranked)
        if not ranked:
            return result.fail("every grasp in the cone collides with the bin or other objects")
        ranked.sort(key=lambda item: -item[0])
        failed: list[np.ndarray] = []
        checks = 0
        for score, k, gap in ranked:
            if checks >= self.config.max_ik_checks:
                break
            if any(_near(poses[k], pose) for pose in failed):
                continue  # a depth or turn variant of a pose the arm could not reach
            checks += 1
            grasp = Grasp(
                poses[k],
                float(widths[k]),
                float(score),
                float(gap),
                int(index[k]),
                opening=self.opening(widths[k]),
                pregrasp_distance=self.config.pregrasp_distance,
            )
            q_pre, ok_pre = self.ik.solve(grasp.T_world_pregrasp, PANDA.ready)
            if ok_pre and self.ik.solve(poses[k], q_pre)[1]:
                result.grasp = grasp
                return result
            failed.append(poses[k])
        return result.fail(f"none of the {checks} best distinct collision-free grasps is reachable")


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
    return tuple((lo + hi) / 2 for lo, hi in hand_boxes(PANDA.hand, opening=opening)[:2])
