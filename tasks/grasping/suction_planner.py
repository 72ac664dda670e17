"""Suction grasp planning from an estimated object pose: the object's annotated suction grasps
(`objects.suction`: points where the 22 mm cup seals and the vacuum holds the part) moved by the
estimate, kept within an approach cone from above, each turned to a few angles about its approach, and
checked like the parallel jaw's: a proxy of the tool (lip, shaft, hand, each swept along the straight
approach) against the tray and table with MuJoCo distance queries and against what the depth image shows
(`sensed`) or the other objects' true geometry (`privileged`), then IK from the ready pose. Ranked by seal
quality, hold margin, clearance and verticality. The planner never sees the target's true pose."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from binpick.objects.model import ObjectModel
from binpick.objects.suction import centre_of_mass, object_suction_grasps, worst_margins
from binpick.sim.observation import Observation
from binpick.sim.panda import PANDA, SUCTION, SuctionCupSpec
from binpick.sim.scene import BinScene
from binpick.tasks.grasping.ik import ArmIK
from binpick.tasks.grasping.planner import (
    Grasp,
    GraspPlanner,
    PlannerConfig,
    PlanResult,
    _near,
    at_estimate,
    lowest_z,
    reachable,
    sensed_obstacles,
    set_proxy_boxes,
)
from binpick.tasks.grasping.policy import FailedGrasp, failed_indices
from binpick.tasks.grasping.sensed import NoSensorData, SensedObstacles

HAND_DEPTH = 0.066  # m: the hand's body from its flange to the fingers' base, along its z
LIP_MARGIN = 0.004  # m around the lip in the proxy (room for pose error)
# The lip's last millimetres meet the target (left out of the sensed obstacles only within a margin of
# its estimated surface): the proxy's lip stops this far short of the contact.
LIP_CONTACT = 0.006


@dataclass(frozen=True)
class SuctionPlannerConfig:
    approach_cone_deg: float = 45.0  # max angle between the approach and straight down
    turns: int = 4  # angles about the approach tried per grasp (the hand is not round)
    max_grasps: int = 80  # best annotated grasps considered per attempt
    quality_weight: float = 1.0
    margin_weight: float = 0.05  # per unit of hold margin, up to margin_cap
    margin_cap: float = 5.0
    clearance_weight: float = 0.5
    verticality_weight: float = 0.5
    # Robust grasps (a lip SEAL_MARGIN wider seals too: objects.suction) first: this outweighs every
    # other term together (at most 2.25), so a patch on the edge of a face is the fallback.
    robust_weight: float = 3.0
    max_ik_checks: int = 12


_CENTRES: dict[str, np.ndarray] = {}


def centre_of_mass_cached(model: ObjectModel) -> np.ndarray:
    """`objects.suction.centre_of_mass` of a model, once per mesh."""
    if model.mesh_hash not in _CENTRES:
        _CENTRES[model.mesh_hash] = centre_of_mass(model)
    return _CENTRES[model.mesh_hash]


# After a drop the next grasp on that part must hold this much more than the dropped one was planned to:
# a patch nearer the centre of mass, a cup more upright (learning within the episode).
DROP_MARGIN_STEP = 1.25


def required_margin(avoid: Sequence[FailedGrasp], model: str, cup: SuctionCupSpec = SUCTION) -> float:
    """The hold margin a grasp on this segment needs: SUCTION.safety_factor, raised past every grasp
    planned on it that dropped the part (by DROP_MARGIN_STEP)."""
    dropped = [g.dropped_at for g in avoid if g.model == model and g.dropped_at is not None]
    return max([cup.safety_factor, *(DROP_MARGIN_STEP * m for m in dropped)])


def tool_boxes(sweep: float, cup: SuctionCupSpec = SUCTION) -> list[tuple[np.ndarray, np.ndarray]]:
    """Axis-aligned boxes (lo, hi) of the suction tool in the TCP frame (z = approach, TCP at the lip):
    the lip (short of the contact by LIP_CONTACT), the shaft and the hand, each swept `sweep` back along -z
    (the straight approach)."""
    r = cup.cup_radius + LIP_MARGIN
    s = SUCTION.shaft_radius
    px, py, _ = PANDA.hand.palm_size
    hand_front = -(SUCTION.tcp_offset - HAND_DEPTH)
    return [
        (np.array([-r, -r, -SUCTION.cup_height - sweep]), np.array([r, r, -LIP_CONTACT])),
        (np.array([-s, -s, hand_front - sweep]), np.array([s, s, -SUCTION.cup_height])),
        (np.array([-px / 2, -py / 2, -SUCTION.tcp_offset - sweep]), np.array([px / 2, py / 2, hand_front])),
    ]


@lru_cache(maxsize=16)
def _surface_points(sweep: float, spacing: float, cup: SuctionCupSpec = SUCTION) -> np.ndarray:
    """Points on the faces of the tool proxy's boxes, at most `spacing` apart (TCP frame)."""
    points = []
    for lo, hi in tool_boxes(sweep, cup):
        n = np.maximum(2, np.ceil((hi - lo) / spacing).astype(int) + 1)
        axes = [np.linspace(lo[d], hi[d], n[d]) for d in range(3)]
        for d in range(3):
            u, v = (e for e in range(3) if e != d)
            gu, gv = np.meshgrid(axes[u], axes[v], indexing="ij")
            for value in (lo[d], hi[d]):
                face = np.empty((gu.size, 3))
                face[:, d], face[:, u], face[:, v] = value, gu.ravel(), gv.ravel()
                points.append(face)
    return np.concatenate(points)


def _frames(points: np.ndarray, approaches: np.ndarray, turns: int, x_ready: np.ndarray) -> np.ndarray:
    """(N * turns, 4, 4) TCP poses at each point with z along its approach, x as near the ready pose's
    hand x as the approach allows (the wrist's comfortable turn), then turned about the approach by
    +-45 deg steps (the tool is symmetric under a half turn but the hand, a box, is not round)."""
    out = []
    offsets = [0.0, *[sign * np.pi * k / turns for k in range(1, turns) for sign in (1, -1)][: turns - 1]]
    for point, z in zip(points, approaches, strict=True):
        helper = x_ready if abs(x_ready @ z) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = helper - (helper @ z) * z
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        for a in offsets:
            pose = np.eye(4)
            pose[:3, 0] = np.cos(a) * x + np.sin(a) * y
            pose[:3, 1] = np.cross(z, pose[:3, 0])
            pose[:3, 2] = z
            pose[:3, 3] = point
            out.append(pose)
    return np.array(out).reshape(-1, 4, 4)


class SuctionPlanner:
    """Chooses a suction grasp for one target of a BinScene (built with `gripper="suction"`) from an
    estimated T_world_obj; the same `plan` contract as `GraspPlanner`."""

    def __init__(
        self,
        scene: BinScene,
        ik: ArmIK,
        config: PlannerConfig | None = None,
        suction: SuctionPlannerConfig | None = None,
        cup: SuctionCupSpec = SUCTION,
        tool: str = "suction",
    ) -> None:
        self.scene, self.ik, self.cup, self.tool = scene, ik, cup, tool
        self.config = config or PlannerConfig()
        self.suction = suction or SuctionPlannerConfig()
        self._jaw = GraspPlanner(scene, ik, self.config)  # its MuJoCo proxy and obstacle lists
        ik.reset(PANDA.ready)
        self._x_ready = ik.tcp_pose()[:3, 0]
        self._tool_boxes = tool_boxes(self.config.pregrasp_distance, self.cup)
        # the jaw's first proxy boxes, resized to the tool (the others are never queried here)
        self._tool_geoms = self._jaw._proxy_geoms[: len(self._tool_boxes)]
        self.use_proxy()

    def use_proxy(self) -> None:
        """Shape the shared collision proxy as the suction tool (see GraspPlanner.use_proxy)."""
        set_proxy_boxes(self.scene.model, self._tool_geoms, self._tool_boxes)

    def clearance(self, T_world_tcp: np.ndarray, obstacles: list[int], cap: float) -> float:
        """Smallest distance (capped) from the tool proxy at this pose to the obstacles (MuJoCo)."""
        model, data = self.scene.model, self.scene.data
        self._jaw.place_proxy(T_world_tcp)
        fromto = np.zeros(6)
        best = cap
        for proxy in self._tool_geoms:
            for geom in obstacles:
                distance = mujoco.mj_geomDistance(model, data, int(proxy), int(geom), cap, fromto)
                if distance < self.config.min_clearance:
                    return distance
                if geom not in self._jaw._support_geoms:
                    best = min(best, distance)
        return best

    def sensed_clearance(self, sensed: SensedObstacles, pose: np.ndarray) -> float:
        points = _surface_points(self.config.pregrasp_distance, sensed.cell, self.cup)
        return float(
            min(self.config.clearance_cap, sensed.clearance(points @ pose[:3, :3].T + pose[:3, 3]).min())
        )

    def plan(
        self,
        T_world_obj: np.ndarray,
        model: ObjectModel,
        instance_id: int | None,
        observation: Observation | None = None,
        target_mask: np.ndarray | None = None,
        avoid: Sequence[FailedGrasp] = (),
    ) -> PlanResult:
        """The best suction grasp given the estimated pose, or why there is none; grasps near a pose in
        `avoid` (ones that already failed on this segment: the same patch of the same model, or a pose
        near one) are not chosen again."""
        c, s = self.config, self.suction
        self.use_proxy()
        grasps = object_suction_grasps(model, self.cup)
        if len(grasps) == 0:
            return PlanResult(None).fail(
                f"object '{model.name}' has no flat patch the {self.cup.cup_radius * 2000:.0f} mm cup seals on "
                "(or none where the vacuum holds its weight)"
            )
        try:
            sensed = sensed_obstacles(self.scene, c, observation, target_mask, model, T_world_obj)
        except NoSensorData as why:
            return PlanResult(None).fail(str(why))
        R, t = T_world_obj[:3, :3], T_world_obj[:3, 3]
        points = grasps.points @ R.T + t
        approaches = grasps.approaches @ R.T
        down = -approaches[:, 2]
        in_cone = np.nonzero(down >= np.cos(np.radians(s.approach_cone_deg)))[0]
        result = PlanResult(None, candidates=len(points), in_cone=len(in_cone))
        result.covered = sensed.covered(model, T_world_obj, c.sensed) if sensed is not None else 0.0
        if len(in_cone) == 0:
            return result.fail("no sealing patch faces up within the approach cone")
        # The hold at the grasp's own tilt, with the execution's model of it (objects.suction): the
        # annotation assumed the cup straight above the patch.
        com = R @ centre_of_mass_cached(model) + t
        margins = np.zeros(len(points))
        margins[in_cone] = worst_margins(model.mass, com - points[in_cone], approaches[in_cone], cup=self.cup)
        need = required_margin(avoid, model.name, self.cup)
        held = in_cone[margins[in_cone] >= need]
        if len(held) == 0:
            return result.fail(
                f"no sealing patch in the cone holds '{model.name}' ({model.mass:.2f} kg) with the planning "
                f"margin (x{need:.2f}; the best holds x{margins[in_cone].max():.2f})"
            )
        base = s.quality_weight * grasps.quality + s.margin_weight * np.minimum(margins, s.margin_cap)
        base = base + s.verticality_weight * down + s.robust_weight * grasps.robust
        chosen = held[np.argsort(-base[held], kind="stable")[: s.max_grasps]]
        poses = _frames(points[chosen], approaches[chosen], s.turns, self._x_ready)
        owner = np.repeat(chosen, s.turns)
        obstacles = (
            list(self._jaw.static_geoms) if sensed is not None else self._jaw.obstacles(instance_id, t)
        )
        scored = []
        avoid = [g for g in avoid if g.tool in ("", self.tool)]  # this cup's own failures
        failed = [np.asarray(grasp.T_world_tcp) for grasp in avoid]  # grasps that already failed here
        failed_index = failed_indices(avoid, model.name, self.tool)
        bottom = lowest_z(model, T_world_obj)  # the part's lowest point, for each grasp's hang
        checks = 0
        with at_estimate(self.scene, instance_id, T_world_obj):
            try:
                for k, pose in enumerate(poses):
                    gap = self.clearance(pose, obstacles, c.clearance_cap)
                    if gap >= c.min_clearance and sensed is not None:
                        gap = min(gap, self.sensed_clearance(sensed, pose))
                    if gap >= c.min_clearance:
                        scored.append((base[owner[k]] + c.clearance_weight * gap / c.clearance_cap, k, gap))
                result.collision_free = len(scored)
                for total, k, gap in sorted(scored, key=lambda x: (-x[0], x[1])):
                    if checks >= s.max_ik_checks:
                        break
                    if int(owner[k]) in failed_index or any(_near(poses[k], p) for p in failed):
                        continue
                    checks += 1
                    grasp = Grasp(
                        poses[k],
                        0.0,
                        float(total),
                        float(gap),
                        int(owner[k]),
                        opening=0.0,
                        pregrasp_distance=c.pregrasp_distance,
                        hang=max(0.0, float(poses[k][2, 3]) - bottom),
                        hold_margin=float(margins[owner[k]]),
                    )
                    if reachable(self._jaw.arm, grasp, self._jaw.arm_clear):
                        result.grasp, result.robust = grasp, bool(grasps.robust[owner[k]])
                        return result
                    failed.append(poses[k])
            finally:
                self._jaw.park_proxy()
        if result.collision_free == 0:
            what = "the objects the camera sees" if sensed is not None else "other objects"
            return result.fail(f"every sealing patch in the cone puts the tool into the bin or {what}")
        if checks == 0:  # the grasp memory ruled out every one
            return result.fail(
                f"the {result.collision_free} collision-free suction grasps are all like ones that already failed here"
            )
        return result.fail(f"none of the {checks} best distinct collision-free suction grasps is reachable")
