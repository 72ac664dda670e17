"""Grasp planning from an estimated object pose: the object's annotated grasps moved by the estimate,
filtered by an approach cone from above, by the clearance of a proxy of the hand (fingers opened to the
grasp's width plus a margin, palm with its approach sweep) to the known workcell (MuJoCo distance
queries in the robot's own planning scene, `tasks.grasping.planning_scene`, against the tray, the table and
the identified CAD model at its estimate) and to the other objects, and by IK reachability; ranked by
grasp quality and clearance. The planner never sees the simulation.

The other objects come from one of two modes: `sensed` (the default) checks the hand against what the
depth image shows (`tasks.grasping.sensed`), as a robot must; `privileged` against the other objects'
true collision geometry at their true poses (a planning scene filled by `tasks.grasping.privileged`), a
ground-truth upper bound that every report marks."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from binpick.objects.model import ObjectModel
from binpick.sim.observation import Observation
from binpick.sim.panda import FINGER_BOXES, HULL_BOXES, PALM_BOX, PANDA, hand_boxes
from binpick.tasks.errors import PlanningInputError
from binpick.tasks.grasping.ik import ArmIK
from binpick.tasks.grasping.jaw_grasps import faces_flat_toward_palm, grasp_slides, jaw_grasps
from binpick.tasks.grasping.motion import ArmDryRun
from binpick.tasks.grasping.outcome import Reason
from binpick.tasks.grasping.planning_scene import PlanningScene
from binpick.tasks.grasping.policy import FailedGrasp, failed_indices
from binpick.tasks.grasping.search import Ranking, first_reachable, refusal
from binpick.tasks.grasping.sensed import NoSensorData, SensedConfig, SensedObstacles
from binpick.tasks.settings import Planner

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
    hang: float = 0.0  # m the part reaches below the TCP at its estimate (the lift takes it past the rim)
    hold_margin: float | None = None  # suction: how many times over the vacuum holds it (as planned)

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
            **({} if self.hold_margin is None else {"hold_margin": round(self.hold_margin, 3)}),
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
    # m between the hand and what the parts rest on (the bin's floor, the table): the workcell is known
    # exactly, so a fingertip grasp of a part lying flat (a pin, a thin plate) may come this close; the
    # controller settles within a millimetre of its goal (a 3 mm rule refused every grasp of a 12 mm
    # pin lying in the tray).
    support_clearance: float = 0.0015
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
    # objects: a grasp moves back as far as its contacts stay on the object (GraspSet.slides).
    depth_offsets: tuple[float, ...] = (0.0, 0.004, 0.008, 0.012)
    # Each grasp also gets its fingertip variant: moved back just far enough that the fingertips clear
    # the floor by support_clearance plus this, where that is within the offsets above.
    fingertip_margin: float = 0.0005
    # A grasp's contacts need the object's surface to go on this far toward the palm (its slide): nearer
    # an edge the pads squeeze the edge and ride over it (a standing mug's rim, 2 mm below its top).
    min_slide: float = 0.004
    # A shallower variant keeps the contacts at least this far inside the pads' tip end (the Franka pads
    # reach 8 mm past the TCP), unless the faces under the pads stay flat toward the palm: a pad whose
    # end presses a curved surface past its widest line squeezes the part out (traced on a capsule).
    pad_margin: float = 0.003
    min_turn_deg: float = 5.0  # grasps closer than this to their most upright turn are not turned
    depth_penalty: float = 10.0  # score lost per metre of shallower grasp
    # What the hand is checked against besides the known workcell (tray, table): "sensed" = the depth
    # image (what a robot has), "privileged" = the other objects' true geometry at their true poses
    # (ground truth: an upper bound, marked as such in every report).
    mode: str = "sensed"
    sensed: SensedConfig = field(default_factory=SensedConfig)
    check_chunk: int = 16  # candidates checked together while ranking

    def __post_init__(self) -> None:
        if self.mode not in tuple(Planner):
            raise ValueError(
                f"unknown planner mode '{self.mode}'; expected one of {[str(p) for p in Planner]}"
            )


@dataclass
class PlanResult:
    """The chosen grasp, or the reason there is none (always `NO_REACHABLE_GRASP`) with a detail."""

    grasp: Grasp | None
    reason: Reason | None = None  # None when a grasp was found
    detail: str = ""
    candidates: int = 0
    in_cone: int = 0
    collision_free: int = 0
    # the fraction of the part's top that something the camera sees lies on (SensedObstacles.covered;
    # 0 in the privileged mode)
    covered: float = 0.0
    # the grasp holds with room for error (suction: a lip SEAL_MARGIN wider seals there too; the jaw's
    # always): a cell with several tools prefers another tool's robust grasp to a marginal one
    robust: bool = True

    @property
    def ok(self) -> bool:
        return self.grasp is not None

    def fail(self, detail: str) -> PlanResult:
        self.grasp, self.reason, self.detail = None, Reason.NO_REACHABLE_GRASP, detail
        return self


def lowest_z(model: ObjectModel, T_world_obj: np.ndarray) -> float:
    """The height of the part's lowest point at its estimated pose: a grasp's `hang` is its TCP's height
    above it (how high the lift must take the TCP above the bin's rim for the part to clear it)."""
    return float((model.vertices @ T_world_obj[2, :3]).min() + T_world_obj[2, 3])


def reachable(arm: ArmDryRun, grasp: Grasp, arm_clear: Callable[[np.ndarray], bool] | None = None) -> bool:
    """The controller's way in to the grasp gets there on the arm alone (`ArmDryRun.way_in`), the arm
    clear of the bin with `arm_clear`."""
    return arm.way_in(grasp.T_world_pregrasp, grasp.T_world_tcp, arm_clear) is not None


def sensed_obstacles(
    planning: PlanningScene,
    config: PlannerConfig,
    observation: Observation | None,
    target_mask: np.ndarray | None,
    model: ObjectModel,
    T_world_obj: np.ndarray,
) -> SensedObstacles | None:
    """The sensed obstacle model of the `sensed` mode (None in the `privileged` one); raises
    PlanningInputError without the observation or mask, NoSensorData when they hold nothing to plan from."""
    if config.mode != "sensed":
        return None
    if observation is None or target_mask is None:
        raise PlanningInputError(
            "the sensed planner needs the observation and the target's mask: "
            "plan(T_world_obj, model, observation=..., target_mask=...)"
        )
    return SensedObstacles.build(observation, target_mask, model, T_world_obj, planning.bin, config.sensed)


class GraspPlanner:
    """Chooses a parallel-jaw grasp for one detection from its estimated T_world_obj, in a planning scene.

    Args:
        planning: the robot's world model (workcell, proxy, catalogue); shared by a cell's planners.
        ik: the controller's IK (the way in is run on the arm alone with it).
        config: the planner's settings (its mode among them).
    """

    def __init__(self, planning: PlanningScene, ik: ArmIK, config: PlannerConfig | None = None) -> None:
        self.planning = planning
        self.ik = ik
        self.config = config or PlannerConfig()
        proxy = planning.proxy_geoms
        # the fingers' cores, hulls and knuckles (moved per opening) and the palm, in hand_boxes order
        self._finger_geoms = [proxy[k] for k in FINGER_BOXES]
        self._palm_geom = proxy[PALM_BOX]
        self._hull_geoms = {proxy[k] for k in HULL_BOXES}  # against the workcell only
        # The palm box sweeps this planner's own approach (its pre-grasp distance).
        self._proxy_boxes = hand_boxes(PANDA.hand, sweep=self.config.pregrasp_distance)
        self.use_proxy()
        self.arm = ArmDryRun(ik, planning.timestep)  # the way in, run on the arm alone

    def use_proxy(self) -> None:
        """Shape the planning scene's proxy as this planner's hand (a suction planner in the same scene
        reshapes it as its tool: each planner calls this before its queries)."""
        self.planning.set_proxy_boxes(self.planning.proxy_geoms, self._proxy_boxes)

    def obstacles(self, near: np.ndarray) -> list[int]:
        """What the hand is checked against in the planning scene: the workcell, and in the privileged
        mode the known objects near `near` (ground truth)."""
        return self.planning.obstacles(near, self.config.neighbour_reach)

    def holds(self, model: ObjectModel) -> bool:
        """Whether the hand has any grasp on this model, wherever it lies."""
        return len(jaw_grasps(model)) > 0

    def arm_clear(self, q_arm: np.ndarray) -> bool:
        """Whether the arm's links clear the bin (by min_clearance) at this joint configuration."""
        return self.planning.arm_clear(q_arm, self.config.min_clearance)

    def opening(self, width: float) -> float:
        """The finger gap to approach a grasp of this width with."""
        return float(min(PANDA.hand.max_width, width + 2 * self.config.finger_margin))

    def clearance(
        self,
        T_world_tcp: np.ndarray,
        obstacles: list[int],
        cap: float,
        opening: float | None = None,
        target: list[int] | tuple[int, ...] = (),
    ) -> float:
        """Smallest distance (capped) from the hand proxy at a TCP pose to the obstacles.

        The floor and table must be cleared by support_clearance but do not count toward the clearance;
        the target's geoms must not touch the fingers' cores or the palm and do not count either (a
        penetration returns its negative distance). The fingers' hull boxes are checked against the
        workcell only (sim.panda.HULL_BOXES).

        Args:
            T_world_tcp: (4, 4) the TCP pose.
            obstacles: the planning scene's geoms to clear.
            cap: the distance beyond which nothing is measured.
            opening: the finger gap (default: fully open).
            target: the target's geoms.
        """
        planning = self.planning
        for centre, geom in zip(_finger_centres(opening), self._finger_geoms, strict=True):
            planning.model.geom_pos[geom] = centre
        planning.place_proxy(T_world_tcp)
        for proxy in planning.proxy_geoms:
            for geom in () if proxy in self._hull_geoms else target:
                distance = planning.distance(proxy, geom, cap)
                if distance < 0:
                    return distance
        best = cap
        for proxy in planning.proxy_geoms:
            hull = proxy in self._hull_geoms
            for geom in obstacles:
                if hull and geom not in planning.workcell:
                    continue
                distance = planning.distance(proxy, geom, cap)
                if geom in planning.support_geoms:
                    if distance < self.config.support_clearance:
                        return min(distance, self.config.min_clearance - 1e-6)
                    continue
                if distance < self.config.min_clearance:
                    return distance
                best = min(best, distance)
        return best

    def candidates(self, T_world_obj: np.ndarray, model: ObjectModel) -> GraspCandidates:
        """Every grasp variant to consider, in the world frame: each annotation with both finger
        assignments, also turned about its closing axis to approach as straight down as it can (same
        contacts: on a flat object only near-vertical grasps keep the fingertips off the floor), each at
        the depth offsets it allows.

        Args:
            T_world_obj: (4, 4) the estimated pose of the target.
            model: the identified CAD model (its grasp annotations).
        """
        grasps = jaw_grasps(model)
        base = np.einsum("ij,njk->nik", T_world_obj, grasps.poses)
        base = np.concatenate([base, base @ FLIP_ABOUT_APPROACH])
        index = np.tile(np.arange(len(grasps)), 2)
        upright = _turned_towards_down(base)
        cos_turn = (np.einsum("nij,nij->n", upright[:, :3, :3], base[:, :3, :3]) - 1) / 2
        moved = cos_turn < np.cos(np.radians(self.config.min_turn_deg))
        turned = np.concatenate([np.zeros(len(base), dtype=bool), np.ones(int(moved.sum()), dtype=bool)])
        base = np.concatenate([base, upright[moved]])
        index = np.concatenate([index, index[moved]])
        slides, bulges = grasps.slides[index], grasps.bulges[index]
        if turned.any():  # slides along the new approach, measured on the mesh in the object frame
            T_obj_tcp = np.einsum("ij,njk->nik", np.linalg.inv(T_world_obj), base[turned])
            slides[turned] = grasp_slides(model, T_obj_tcp, grasps.widths[index[turned]], bulge_slope=0.0)
            bulges[turned] = grasp_slides(model, T_obj_tcp, grasps.widths[index[turned]])
        # A grasp is made where its contacts stay under the pads toward the palm, over a bulge too; the
        # shallower variants move back only along faces that stay flat, its fingertip variant over both.
        made = np.maximum(slides, bulges) >= self.config.min_slide - 1e-9
        reach = np.where(made, np.maximum(slides, 0.0) + 1e-9, -1.0)
        tip_reach = np.where(made, np.maximum(slides, bulges) + 1e-9, -1.0)
        tip_room = PANDA.hand.pad_tip_beyond_tcp - self.config.pad_margin
        T_obj_base = np.einsum("ij,njk->nik", np.linalg.inv(T_world_obj), base)
        variants, indices, flags, depths = [], [], [], []
        for offset in self.config.depth_offsets:
            keep = (offset <= reach) | ((offset == 0.0) & made)
            if offset > tip_room + 1e-9 and keep.any():  # contacts near the pads' tip: flat faces only
                kept = np.nonzero(keep)[0]
                flat = faces_flat_toward_palm(
                    model, T_obj_base[kept], grasps.widths[index[kept]], np.full(len(kept), offset - tip_room)
                )
                keep[kept[~flat]] = False
            shifted = base[keep].copy()
            shifted[:, :3, 3] -= shifted[:, :3, 2] * offset
            variants.append(shifted)
            indices.append(index[keep])
            flags.append(turned[keep])
            depths.append(np.full(int(keep.sum()), offset))
        lift = self._fingertip_offsets(base, grasps.widths[index])
        tip = (lift > 1e-4) & (lift <= tip_reach) & (lift <= max(self.config.depth_offsets) + 1e-9)
        tip &= np.min(np.abs(lift[:, None] - np.array(self.config.depth_offsets)[None]), axis=1) > 1e-4
        deep = np.nonzero(tip & (lift > tip_room + 1e-9))[0]
        if len(deep):  # contacts near the pads' tip: flat faces only
            flat = faces_flat_toward_palm(
                model, T_obj_base[deep], grasps.widths[index[deep]], lift[deep] - tip_room
            )
            tip[deep[~flat]] = False
        shifted = base[tip].copy()
        shifted[:, :3, 3] -= shifted[:, :3, 2] * lift[tip, None]
        variants.append(shifted)
        indices.append(index[tip])
        flags.append(turned[tip])
        depths.append(lift[tip])
        index, depth = np.concatenate(indices), np.concatenate(depths)
        return GraspCandidates(
            poses=np.concatenate(variants),
            quality=grasps.scores[index] - self.config.depth_penalty * depth,
            widths=grasps.widths[index],
            index=index,
            turned=np.concatenate(flags),
        )

    def _fingertip_offsets(self, poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
        """(N,) how far (m) back along its approach each grasp must move for its fingertips, opened for
        the grasp, to clear the floor by support_clearance plus fingertip_margin (0: they already do;
        inf: an approach too flat to lift them that way)."""
        half = np.array([self.opening(w) / 2 for w in widths])
        boxes = hand_boxes(PANDA.hand, opening=0.0)
        lowest = np.full(len(poses), np.inf)
        R_z = poses[:, 2, :3]  # the world z row of each rotation
        for k in FINGER_BOXES:
            lo, hi = boxes[k]
            sign = 1.0 if lo[1] + hi[1] > 0 else -1.0
            lo_n = np.tile(lo, (len(poses), 1))
            hi_n = np.tile(hi, (len(poses), 1))
            lo_n[:, 1] += sign * half
            hi_n[:, 1] += sign * half
            low = poses[:, 2, 3] + np.minimum(R_z * lo_n, R_z * hi_n).sum(axis=1)
            lowest = np.minimum(lowest, low)
        need = self.planning.floor_z + self.config.support_clearance + self.config.fingertip_margin - lowest
        down = -poses[:, 2, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(need <= 0, 0.0, np.where(down > 0.2, need / np.maximum(down, 1e-9), np.inf))

    def plan(
        self,
        T_world_obj: np.ndarray,
        model: ObjectModel,
        observation: Observation | None = None,
        target_mask: np.ndarray | None = None,
        avoid: Sequence[FailedGrasp] = (),
        sensed: SensedObstacles | None = None,
    ) -> PlanResult:
        """The best grasp on the identified `model` at its estimated pose, or why there is none.

        The `sensed` mode checks the hand against what the `observation` shows (less the target's
        pixels and what the estimate explains), the `privileged` mode against the planning scene's
        known objects; the hand never enters the model itself at the estimate. IK is checked from the
        ready pose, where every pick starts.

        Args:
            T_world_obj: (4, 4) the estimated pose of the target.
            model: the identified CAD model.
            observation: the frame the target was seen in (the sensed mode's obstacles).
            target_mask: (H, W) bool, the target's segment.
            avoid: grasps that already failed on this segment (the same annotation of the same model,
                or a pose near one), not chosen again.
            sensed: an obstacle model already built from this observation (e.g. to ask whether the
                target would be graspable somewhere else).

        Returns:
            The chosen grasp, or the reason (`NO_REACHABLE_GRASP`) and a detail.
        """
        if len(jaw_grasps(model)) == 0:
            return PlanResult(None).fail(f"object '{model.name}' has no grasp the hand can make")
        self.use_proxy()
        try:
            if sensed is None or self.config.mode != "sensed":
                sensed = sensed_obstacles(
                    self.planning, self.config, observation, target_mask, model, T_world_obj
                )
        except NoSensorData as why:
            return PlanResult(None).fail(str(why))
        found = self.candidates(T_world_obj, model)
        if len(found) == 0:
            return PlanResult(None).fail(
                f"every grasp of '{model.name}' holds it within {self.config.min_slide * 1000:.0f} mm of "
                "an edge (the pads would ride over it)"
            )
        c = self.config
        in_cone = -found.poses[:, 2, 2] >= np.cos(np.radians(c.approach_cone_deg))
        result = PlanResult(None, candidates=len(found), in_cone=int(in_cone.sum()))
        result.covered = sensed.covered(model, T_world_obj, c.sensed) if sensed is not None else 0.0
        if not in_cone.any():
            return result.fail("no grasp approaches from above within the cone")
        ranking = self._ranking(found, np.nonzero(in_cone)[0], model, T_world_obj, sensed)
        avoid = [g for g in avoid if g.tool in ("", "parallel")]  # the jaw's own failures
        failed_index = failed_indices(avoid, model.name, "parallel")
        bottom = lowest_z(model, T_world_obj)  # the part's lowest point, for each grasp's hang
        try:
            checks = first_reachable(
                result,
                ranking,
                lambda k, total, gap: self._grasp(found, k, total, gap, bottom),
                lambda grasp: reachable(self.arm, grasp, self.arm_clear),
                lambda k: int(found.index[k]) in failed_index,
                [np.asarray(grasp.T_world_tcp) for grasp in avoid],
                c.max_ik_checks,
            )
        finally:
            self.planning.park_proxy()
        collides = "every grasp in the cone collides with the bin or"
        return result if result.ok else refusal(result, checks, collides, "grasps", sensed is not None)

    def _grasp(self, found: GraspCandidates, k: int, total: float, gap: float, bottom: float) -> Grasp:
        """Candidate k as a grasp scored `total` with clearance `gap` (the part's lowest point at
        `bottom` gives its hang)."""
        pose, width = found.poses[k], float(found.widths[k])
        hang = max(0.0, float(pose[2, 3]) - bottom)
        opening, pregrasp = self.opening(width), self.config.pregrasp_distance
        return Grasp(pose, width, total, gap, int(found.index[k]), opening, pregrasp, hang)

    def _ranking(
        self,
        found: GraspCandidates,
        cone: np.ndarray,
        model: ObjectModel,
        T_world_obj: np.ndarray,
        sensed: SensedObstacles | None,
    ) -> Ranking:
        """The search over the candidates in the cone: scores with full clearance bound each one's from
        above (tighter with a cheap bound of the sensed clearance), and the clearance to the workcell,
        the target at its estimate and the obstacles."""
        c = self.config
        poses, widths = found.poses, found.widths
        down = -poses[:, 2, 2]  # approach z-axis . (0, 0, -1)
        # Prefer the finger orientation whose hand x-axis points away from the robot base (wrist comfort).
        comfort = poses[:, :3, 0] @ np.array([0.0, -1.0, 0.0])
        best_gap = np.full(len(poses), c.clearance_cap)
        if sensed is not None:
            best_gap[cone] = self.sensed_bounds(sensed, poses[cone], widths[cone])
            cone = cone[best_gap[cone] >= c.min_clearance]  # a point of the hand already touches

        def score(k: int | np.ndarray, gap: float | np.ndarray) -> float | np.ndarray:
            clear = c.clearance_weight * gap / c.clearance_cap
            return found.quality[k] + clear + c.verticality_weight * down[k] + c.comfort_weight * comfort[k]

        upper = score(np.arange(len(poses)), best_gap)
        obstacles = self.obstacles(T_world_obj[:3, 3])
        # The hand must not enter the identified model where the estimate puts it: its collision parts
        # (the CAD model's convex decomposition) fill concavities the annotation's fingers reach into
        # (the inside of a mug), and a turned grasp's palm was never checked against it.
        target = self.planning.place_target(model, T_world_obj)

        def gaps(ks: list[int]) -> list[float]:
            values = []
            for k in ks:
                gap = self.clearance(poses[k], obstacles, c.clearance_cap, self.opening(widths[k]), target)
                if sensed is not None and gap >= c.min_clearance:
                    gap = min(gap, self.sensed_clearance(sensed, poses[k], widths[k]))
                values.append(gap)
            return values

        return Ranking(
            poses,
            upper,
            sorted(cone, key=lambda k: -upper[k]),
            gaps,
            lambda k, gap: float(score(k, gap)),
            c.min_clearance,
            c.check_chunk,
        )

    def _sensed_opening(self, width: float) -> float:
        """The finger gap the sensed check uses: the grasp's opening rounded up to a millimetre (a
        wider gap puts the fingers nearer the neighbours: conservative), so proxies can be shared."""
        return float(np.ceil(self.opening(width) * 1000 - 1e-9) / 1000)

    def sensed_bounds(self, sensed: SensedObstacles, poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
        """An upper bound of each pose's sensed clearance (capped): the distances at the patch centres
        of the hand proxy's surface, which are points of it. Cheap: every candidate gets one.

        Args:
            sensed: the obstacles the depth image shows.
            poses: (N, 4, 4) TCP poses.
            widths: (N,) the grasps' widths (the fingers open past them).
        """
        out = np.empty(len(poses))
        openings = np.array([self._sensed_opening(w) for w in widths])
        for opening in np.unique(openings):
            chosen = np.nonzero(openings == opening)[0]
            proxy = _proxy_patches(float(opening), self.config.pregrasp_distance, sensed.cell)
            centres = proxy.points[proxy.centres].T.astype(np.float32)  # (3, G)
            rotations = poses[chosen, :3, :3].astype(np.float32)
            shifts = poses[chosen, None, :3, 3].astype(np.float32)
            world = (rotations @ centres).transpose(0, 2, 1) + shifts
            out[chosen] = sensed.clearance(world).min(axis=1)
        return np.minimum(out, self.config.clearance_cap)

    def sensed_clearance(
        self, sensed: SensedObstacles, pose: np.ndarray, width: float, opening: float | None = None
    ) -> float:
        """The capped clearance of the hand proxy at one pose to the sensed obstacles (below
        min_clearance: a collision). Patches of the proxy's surface whose centre is farther from every
        obstacle than the cap plus the patch radius are skipped (the distance field is 1-Lipschitz).

        Args:
            sensed: the obstacles the depth image shows.
            pose: (4, 4) the TCP pose.
            width: the grasp's width (the fingers open past it).
            opening: the finger gap instead.
        """
        cap = self.config.clearance_cap
        gap = self._sensed_opening(width) if opening is None else opening
        proxy = _proxy_patches(gap, self.config.pregrasp_distance, sensed.cell)
        R, t = pose[:3, :3], pose[:3, 3]
        at_centres = sensed.clearance(proxy.points[proxy.centres] @ R.T + t)
        near = at_centres - proxy.radii < cap
        if not near.any():
            return cap
        points = proxy.points[near[proxy.patch]]
        return float(min(cap, sensed.clearance(points @ R.T + t).min()))


@dataclass(frozen=True)
class _ProxyPatches:
    """Points on the faces of the hand proxy's boxes (TCP frame), grouped into square patches."""

    points: np.ndarray  # (P, 3), at most `spacing` apart on each face
    patch: np.ndarray  # (P,) patch of each point
    centres: np.ndarray  # (G,) index of each patch's centre point
    radii: np.ndarray  # (G,) distance from the centre to the patch's farthest point


@lru_cache(maxsize=128)
def _proxy_patches(opening: float, sweep: float, spacing: float, patch_size: int = 4) -> _ProxyPatches:
    """The hand proxy's surface for the sensed check, in patches of patch_size x patch_size points."""
    points, patches = [], []
    count = 0
    boxes = hand_boxes(PANDA.hand, sweep=sweep, opening=opening)
    for lo, hi in (box for k, box in enumerate(boxes) if k not in HULL_BOXES):  # workcell only
        n = np.maximum(2, np.ceil((hi - lo) / spacing).astype(int) + 1)
        axes = [np.linspace(lo[d], hi[d], n[d]) for d in range(3)]
        for d in range(3):
            u, v = (e for e in range(3) if e != d)
            iu, iv = np.meshgrid(np.arange(n[u]), np.arange(n[v]), indexing="ij")
            iu, iv = iu.ravel(), iv.ravel()
            label = (iu // patch_size) * (n[v] // patch_size + 1) + iv // patch_size
            _, label = np.unique(label, return_inverse=True)
            for value in (lo[d], hi[d]):
                face = np.empty((len(iu), 3))
                face[:, d], face[:, u], face[:, v] = value, axes[u][iu], axes[v][iv]
                points.append(face)
                patches.append(label + count)
                count += int(label.max()) + 1
    points_all, patch = np.concatenate(points), np.concatenate(patches)
    centres, radii = np.empty(count, dtype=np.int64), np.empty(count)
    order = np.argsort(patch, kind="stable")
    starts = np.searchsorted(patch[order], np.arange(count))
    for g, members in enumerate(np.split(order, starts[1:])):
        mean = points_all[members].mean(axis=0)
        centre = members[np.argmin(np.linalg.norm(points_all[members] - mean, axis=1))]
        centres[g] = centre
        radii[g] = np.linalg.norm(points_all[members] - points_all[centre], axis=1).max()
    return _ProxyPatches(points_all, patch, centres, radii)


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


@lru_cache(maxsize=256)
def _finger_centres(opening: float | None) -> list[np.ndarray]:
    """Centres of the finger boxes of `hand_boxes` (FINGER_BOXES) at this gap."""
    boxes = hand_boxes(PANDA.hand, opening=opening)
    return [(boxes[k][0] + boxes[k][1]) / 2 for k in FINGER_BOXES]
