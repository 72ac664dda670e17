"""Suction grasp planning from an estimated object pose: the object's annotated suction grasps
(`tasks.grasping.suction_grasps`: points where the 22 mm cup seals and the vacuum holds the part) moved by the
estimate, kept within an approach cone from above, each turned to a few angles about its approach, and
checked like the parallel jaw's: a proxy of the tool (lip, shaft, hand, each swept along the straight
approach) against the tray and table with MuJoCo distance queries in the planning scene and against what
the depth image shows (`sensed`) or the other objects' true geometry (`privileged`), then IK from the
ready pose. Ranked by seal quality, hold margin, clearance and verticality, with the jaw's search
(`tasks.grasping.search`). The planner never sees the simulation."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from binpick.objects.model import ObjectModel
from binpick.sim.observation import Observation
from binpick.sim.panda import PANDA, SUCTION, SuctionCupSpec
from binpick.tasks.grasping.ik import ArmIK
from binpick.tasks.grasping.motion import ArmDryRun
from binpick.tasks.grasping.planner import (
    Grasp,
    PlannerConfig,
    PlanResult,
    lowest_z,
    reachable,
    sensed_obstacles,
)
from binpick.tasks.grasping.planning_scene import PlanningScene
from binpick.tasks.grasping.policy import FailedGrasp, failed_indices
from binpick.tasks.grasping.search import Ranking, first_reachable, refusal
from binpick.tasks.grasping.sensed import NoSensorData, SensedObstacles
from binpick.tasks.grasping.suction_grasps import (
    SuctionSet,
    centre_of_mass,
    object_suction_grasps,
    worst_margins,
)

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
    """`tasks.grasping.suction_grasps.centre_of_mass` of a model, once per mesh."""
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
    """Chooses a suction grasp for one detection from its estimated T_world_obj, in a planning scene;
    the same `plan` contract as `GraspPlanner`.

    Args:
        planning: the robot's world model (shared with the cell's other planners).
        ik: the IK of the arm with this cup's TCP.
        cup: the cup (`sim.panda.tool_cup`); `tool` its name in the tool rack.
    """

    def __init__(
        self,
        planning: PlanningScene,
        ik: ArmIK,
        config: PlannerConfig | None = None,
        suction: SuctionPlannerConfig | None = None,
        cup: SuctionCupSpec = SUCTION,
        tool: str = "suction",
    ) -> None:
        self.planning, self.ik, self.cup, self.tool = planning, ik, cup, tool
        self.config = config or PlannerConfig()
        self.suction = suction or SuctionPlannerConfig()
        self.arm = ArmDryRun(ik, planning.timestep)  # the way in, run on the arm alone
        ik.reset(PANDA.ready)
        self._x_ready = ik.tcp_pose()[:3, 0]
        self._tool_boxes = tool_boxes(self.config.pregrasp_distance, self.cup)
        # the proxy's first boxes, resized to the tool (the others are never queried here)
        self._tool_geoms = planning.proxy_geoms[: len(self._tool_boxes)]
        self.use_proxy()

    def holds(self, model: ObjectModel) -> bool:
        """Whether this cup has any patch on this model that it seals on and holds it by, wherever it
        lies."""
        return len(object_suction_grasps(model, self.cup)) > 0

    def arm_clear(self, q_arm: np.ndarray) -> bool:
        """Whether the arm's links clear the bin (by min_clearance) at this joint configuration."""
        return self.planning.arm_clear(q_arm, self.config.min_clearance)

    def use_proxy(self) -> None:
        """Shape the planning scene's proxy as the suction tool (see GraspPlanner.use_proxy)."""
        self.planning.set_proxy_boxes(self._tool_geoms, self._tool_boxes)

    def clearance(self, T_world_tcp: np.ndarray, obstacles: list[int], cap: float) -> float:
        """Smallest distance (capped) from the tool proxy at this pose to the obstacles (MuJoCo)."""
        planning = self.planning
        planning.place_proxy(T_world_tcp)
        best = cap
        for proxy in self._tool_geoms:
            for geom in obstacles:
                distance = planning.distance(proxy, geom, cap)
                if distance < self.config.min_clearance:
                    return distance
                if geom not in planning.support_geoms:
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
        observation: Observation | None = None,
        target_mask: np.ndarray | None = None,
        avoid: Sequence[FailedGrasp] = (),
        sensed: SensedObstacles | None = None,
    ) -> PlanResult:
        """The best suction grasp on the identified `model` at its estimated pose, or why there is none;
        grasps near a pose in `avoid` (ones that already failed on this segment: the same patch of the
        same model, or a pose near one) are not chosen again. `sensed`: the obstacles already built for
        this target (where a push would leave it), instead of building them from the observation."""
        c, s = self.config, self.suction
        self.use_proxy()
        grasps = object_suction_grasps(model, self.cup)
        if len(grasps) == 0:
            why = f"object '{model.name}' has no flat patch the {self.cup.cup_radius * 2000:.0f} mm cup seals on"
            return PlanResult(None).fail(f"{why} (or none where the vacuum holds its weight)")
        try:
            if sensed is None or c.mode != "sensed":
                sensed = sensed_obstacles(self.planning, c, observation, target_mask, model, T_world_obj)
        except NoSensorData as why:
            return PlanResult(None).fail(str(why))
        R, t = T_world_obj[:3, :3], T_world_obj[:3, 3]
        points, approaches = grasps.points @ R.T + t, grasps.approaches @ R.T
        in_cone = np.nonzero(-approaches[:, 2] >= np.cos(np.radians(s.approach_cone_deg)))[0]
        result = PlanResult(None, candidates=len(points), in_cone=len(in_cone))
        result.covered = sensed.covered(model, T_world_obj, c.sensed) if sensed is not None else 0.0
        if len(in_cone) == 0:
            return result.fail("no sealing patch faces up within the approach cone")
        margins, need = self._margins(model, T_world_obj, points, approaches, in_cone, avoid)
        held = in_cone[margins[in_cone] >= need]
        if len(held) == 0:
            best = f"{model.mass:.2f} kg; x{need:.2f}, the best holds x{margins[in_cone].max():.2f}"
            return result.fail(
                f"no sealing patch in the cone holds '{model.name}' with the planning margin ({best})"
            )
        ranking, owner = self._ranking(grasps, points, approaches, margins, held, t, sensed)
        poses = ranking.poses
        avoid = [g for g in avoid if g.tool in ("", self.tool)]  # this cup's own failures
        failed_index = failed_indices(avoid, model.name, self.tool)
        hang = np.maximum(0.0, poses[:, 2, 3] - lowest_z(model, T_world_obj))  # the part below the TCP
        try:
            checks = first_reachable(
                result,
                ranking,
                lambda k, total, gap: self._grasp(
                    poses[k], int(owner[k]), total, gap, hang[k], margins[owner[k]]
                ),
                lambda grasp: reachable(self.arm, grasp, self.arm_clear),
                lambda k: int(owner[k]) in failed_index,
                [np.asarray(grasp.T_world_tcp) for grasp in avoid],
                s.max_ik_checks,
            )
        finally:
            self.planning.park_proxy()
        if result.ok:
            result.robust = bool(grasps.robust[result.grasp.index])
            return result
        collides = "every sealing patch in the cone puts the tool into the bin or"
        return refusal(result, checks, collides, "suction grasps", sensed is not None)

    def _grasp(
        self, pose: np.ndarray, patch: int, total: float, gap: float, hang: float, margin: float
    ) -> Grasp:
        """A suction grasp at `pose` on annotated `patch`, scored `total`, with its clearance, hang and
        planned hold margin."""
        pregrasp = self.config.pregrasp_distance
        return Grasp(pose, 0.0, total, gap, patch, 0.0, pregrasp, float(hang), float(margin))

    def _margins(
        self,
        model: ObjectModel,
        T_world_obj: np.ndarray,
        points: np.ndarray,
        approaches: np.ndarray,
        in_cone: np.ndarray,
        avoid: Sequence[FailedGrasp],
    ) -> tuple[np.ndarray, float]:
        """How many times over the vacuum holds the part at each patch in the cone (0 elsewhere), at the
        grasp's own tilt with the execution's model of a hold (`tasks.grasping.suction_grasps`; the annotation assumed
        the cup straight above the patch), and the margin a grasp needs here (`required_margin`)."""
        R, t = T_world_obj[:3, :3], T_world_obj[:3, 3]
        margins = np.zeros(len(points))
        com = R @ centre_of_mass_cached(model) + t
        margins[in_cone] = worst_margins(model.mass, com - points[in_cone], approaches[in_cone], cup=self.cup)
        return margins, required_margin(avoid, model.name, self.cup)

    def _ranking(
        self,
        grasps: SuctionSet,
        points: np.ndarray,
        approaches: np.ndarray,
        margins: np.ndarray,
        held: np.ndarray,
        centre: np.ndarray,
        sensed: SensedObstacles | None,
    ) -> tuple[Ranking, np.ndarray]:
        """The search over tool poses at the best `held` patches (each turned about its approach; the
        patch of each pose is returned beside the ranking): full clearance bounds each score from above;
        the clearance is to the workcell (and, privileged, the known objects) and to what the camera
        sees."""
        c, s = self.config, self.suction
        base = s.quality_weight * grasps.quality + s.margin_weight * np.minimum(margins, s.margin_cap)
        base = base + s.verticality_weight * -approaches[:, 2] + s.robust_weight * grasps.robust
        chosen = held[np.argsort(-base[held], kind="stable")[: s.max_grasps]]
        poses = _frames(points[chosen], approaches[chosen], s.turns, self._x_ready)
        owner = np.repeat(chosen, s.turns)
        base = base[owner]
        # the workcell (and, privileged, the known objects near the part's centre at its estimate)
        obstacles = self.planning.obstacles(centre, c.neighbour_reach)

        def gaps(ks: list[int]) -> list[float]:
            values = []
            for k in ks:
                gap = self.clearance(poses[k], obstacles, c.clearance_cap)
                if gap >= c.min_clearance and sensed is not None:
                    gap = min(gap, self.sensed_clearance(sensed, poses[k]))
                values.append(gap)
            return values

        def score(k: int, gap: float) -> float:
            return float(base[k] + c.clearance_weight * gap / c.clearance_cap)

        upper = base + c.clearance_weight
        order = sorted(range(len(poses)), key=lambda k: -upper[k])
        return Ranking(poses, upper, order, gaps, score, c.min_clearance), owner
