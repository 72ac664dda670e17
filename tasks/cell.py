"""`PickCell`: the one pick engine. It resets a seeded bin, captures and segments it, and acts on a
detection (estimate, plan in the robot's planning scene, pick or push), remembering within a bin what
failed where and what the robot believes it picked; every step is a typed `CellStep`. `BinPick-v0` is
a Gymnasium adapter over it; campaigns drive it directly. Ground truth (which object a segment covers,
its true pose, the pose errors) is in each report's evaluation fields, computed after the action and
never an input to it."""

from __future__ import annotations

import time
from collections.abc import Collection
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from binpick.perception.estimator import create as create_estimator
from binpick.perception.segmentation import segmenter as segmenters
from binpick.perception.segmentation.types import Detection, label_image
from binpick.sim.config import MAX_OBJECTS, BinConfig, SceneConfig
from binpick.sim.observation import Capture
from binpick.sim.scene import BinScene
from binpick.tasks.grasping.attempt import AttemptReport, PickAttempt
from binpick.tasks.grasping.controller import PickController
from binpick.tasks.grasping.limits import phase, phase_limit
from binpick.tasks.grasping.outcome import Reason
from binpick.tasks.grasping.planner import PlannerConfig
from binpick.tasks.grasping.planning_scene import PlanningScene
from binpick.tasks.grasping.policy import FailedGrasp, GraspMemory, PastPush, PushMemory, highest_first
from binpick.tasks.grasping.privileged import ground_truth_planning_scene
from binpick.tasks.grasping.push import PushConfig, PushPlanner
from binpick.tasks.grasping.sensed import covers_part
from binpick.tasks.grasping.stir import StirPlanner
from binpick.tasks.grasping.tools import ToolRack
from binpick.tasks.settings import PickSettings


def scene_config(settings: PickSettings, pickable_only: bool = True) -> SceneConfig:
    """The physics scene's configuration for these settings."""
    config = SceneConfig(
        num_objects=settings.objects,
        split=settings.split,
        catalogue=settings.catalogue,
        object_names=settings.object_names,
        bin=BinConfig.preset(settings.bin),
        gripper=settings.gripper,
        pickable_only=pickable_only,
    )
    return config if settings.depth_noise else replace(config, depth_noise=None)


def scene_seed(seed: int | None) -> int:
    """The bin's seed for an episode seed: what `BinPick-v0.reset(seed=...)` draws from Gymnasium's
    seeded generator, so a campaign driving the cell builds the very same bins."""
    generator, _ = seeding.np_random(seed)
    return int(generator.integers(2**31 - 1))


@dataclass
class CellStep:
    """One step of the cell: the attempt's report (None when there was no detection to act on, then
    `reason` and `detail` say why) and where it stood in the episode."""

    attempt: int
    segmenter: str
    segmenter_uses_ground_truth: bool
    detections: int  # how many the segmenter found in the frame acted on
    report: AttemptReport | None = None
    reason: Reason | None = None
    detail: str = ""
    planner: str = ""
    bin: str = ""
    gripper: str = ""
    detection_index: int | None = None  # the detection acted on (another when the target was passed over)
    passed_over_indices: list[int] = field(default_factory=list)  # the detections planned for and left
    segmenter_runtime: float = 0.0  # s to segment the frame acted on (wall clock)

    @property
    def is_success(self) -> bool:
        return self.report is not None and self.report.is_success

    def as_row(self) -> dict:
        """The step as one flat record (Gymnasium's `info`, a campaign's row before its own fields)."""
        context = {
            "segmenter": self.segmenter,
            "segmenter_uses_ground_truth": self.segmenter_uses_ground_truth,
            "detections": self.detections,
        }
        if self.report is None:
            return {
                "is_success": False,
                "reason": str(self.reason),
                "detail": self.detail,
                "attempt": self.attempt,
                **context,
            }
        return {
            **self.report.as_info(),
            **context,
            "attempt": self.attempt,
            "planner": self.planner,
            "bin": self.bin,
            "gripper": self.gripper,
            "detection_index": self.detection_index,
            "passed_over_indices": list(self.passed_over_indices),
            "segmenter_runtime": self.segmenter_runtime,
        }


def pushers(rack: ToolRack) -> list[PushPlanner]:
    """The cell's pushes: the closed jaw's first, then one cup's (the smallest: it fits nearest a wall),
    each made only where some tool of the cell then has a grasp on the part."""

    def graspable(T_world_obj: np.ndarray, model: Any, sensed: Any) -> bool:
        return any(tool.planner.plan(T_world_obj, model, sensed=sensed).ok for tool in rack.tools.values())

    jaw = rack.tools.get("parallel")
    cups = sorted(
        (tool for tool in rack.tools.values() if tool.name != "parallel"),
        key=lambda tool: tool.planner.cup.cup_radius,
    )
    return [
        PushPlanner(
            tool.planner,
            PushConfig(room_pushes=tool is jaw),
            graspable=graspable,
            tool=tool.name,
            holds=rack.holds,
        )
        for tool in [jaw, *cups[:1]]
        if tool
    ]


class PickCell:
    """A pick cell over seeded bins: the physics scene, the robot's planning scene and tools, the
    estimator and segmenter, and the memories of one bin.

    Args:
        pickable_only: keep the test objects the hand cannot pick from a bin out of the bins.
    """

    def __init__(self, pickable_only: bool = True) -> None:
        self.pickable_only = pickable_only
        self.scene: BinScene | None = None
        self.detections: list[Detection] = []
        self.labels: np.ndarray | None = None
        self.last_observation: Capture | None = None
        self.last_estimate: np.ndarray | None = None  # T_cam_obj the last grasp was planned from
        self.segmenter_runtime = 0.0
        self.attempts = 0
        self._estimators: dict[tuple, Any] = {}
        self._segmenters: dict[str, Any] = {}

    # ---- plug-ins -------------------------------------------------------------------------------
    def estimator(self, name: str | Any, options: dict | None = None) -> Any:
        """A registry name or import path, created once per option set; an object with `estimate` is
        used as it is."""
        if not isinstance(name, str):
            return name
        key = (name, tuple(sorted((options or {}).items())))
        if key not in self._estimators:
            self._estimators[key] = create_estimator(name, **(options or {}))
        return self._estimators[key]

    def segmenter(self, spec: str | Any) -> Any:
        """A segmenter by name or import path (created once), or an object used as it is."""
        if not isinstance(spec, str):
            return segmenters.create(spec)
        if spec not in self._segmenters:
            self._segmenters[spec] = segmenters.create(spec)
        return self._segmenters[spec]

    # ---- a bin ----------------------------------------------------------------------------------
    def reset(self, settings: PickSettings, seed: int, estimator: Any, segmenter: Any) -> None:
        """A new bin of scene seed `seed` with these settings, estimator and segmenter, captured and
        segmented (`detections`). `estimator` None: no pick is made through the cell (`act`); a
        low-level agent (BinPickEEF-v0) drives the mounted tool's controller itself."""
        self.close()
        self.settings = settings
        self.scene_seed = int(seed)
        with phase("reset", phase_limit("reset", settings.attempt_timeout)):
            self.scene = BinScene(scene_config(settings, self.pickable_only), seed=self.scene_seed)
        self.active_estimator, self.active_segmenter = estimator, segmenter
        self.manifest = list(self.scene.object_models)
        self.believed = list(self.manifest)  # what the robot believes is still in the bin
        prepare = getattr(segmenter, "prepare", None)
        if prepare is not None:  # e.g. the templates of the bin's objects: once per object, cached
            with phase("templates", phase_limit("templates", settings.attempt_timeout)):
                prepare(self.manifest)
        if settings.planner == "privileged":  # ground truth: the other objects' true geometry
            planning = ground_truth_planning_scene(self.scene, self.manifest)
        else:
            planning = PlanningScene(self.scene.config, self.manifest)
        rack = ToolRack(self.scene, planning, PlannerConfig(mode=settings.planner))
        tool = rack.current
        self.pick_attempt = PickAttempt(  # estimate, plan, pick or push: one attempt end to end
            self.scene,
            estimator,
            tool.planner,
            PickController(self.scene, tool.ik, gripper=tool.gripper),
            timeout=settings.attempt_timeout,
            pushers=pushers(rack) if settings.push else (),
            rack=rack,
            catalogue=self.manifest,
        )
        self.attempts = 0  # every action: pick attempts, pushes and stirs
        self.other_actions = 0  # pushes and stirs
        self._grasp_memory = GraspMemory()
        self._push_memory = PushMemory()
        self._stirrer = StirPlanner()
        self.last_estimate = None
        self.capture()

    def capture(self) -> None:
        """Render the overhead camera and segment the frame among what the robot believes is in the bin
        (the manifest less what it believes it picked; all of it when that runs out); segments over the
        known workcell, not a part (`sensed.covers_part`), are left out."""
        assert self.scene is not None
        self.last_observation = self.scene.capture(noise=self.settings.depth_noise, visibility=False)
        start = time.perf_counter()
        with phase("segment", self.settings.attempt_timeout):
            found = segmenters.segment_frame(
                self.active_segmenter, self.last_observation, self.believed or list(self.manifest)
            )
        self.segmenter_runtime = time.perf_counter() - start
        # a segment over the table or the bare floor covers no part (the workcell is known)
        bin_config = self.scene.config.bin
        found = [d for d in found if covers_part(self.last_observation, d.mask, bin_config)]
        self.detections = found[:MAX_OBJECTS]
        self.labels = label_image(self.detections, self.last_observation.mask.shape)

    def remaining(self) -> list[int]:
        """Instance ids still in the bin (ground truth: for scoring, never for acting)."""
        assert self.scene is not None
        return [i.instance_id for i in self.scene.instances if self.scene.in_play(i.instance_id)]

    @property
    def max_attempts(self) -> int:
        return self.settings.attempts_per_episode

    @property
    def budget_spent(self) -> bool:
        """Whether the bin's budget is spent: `max_attempts` pick attempts, or as many other actions
        (pushes and stirs: they open the way to picks and are bounded apart from them)."""
        return max(self.attempts - self.other_actions, self.other_actions) >= self.max_attempts

    def act(self, index: int, set_aside: Collection[int] = ()) -> CellStep:
        """Act on detection `index` of the current frame (pick it, or another one a grasp reaches when
        passing over, or push), learn from what happened, and capture the bin again. Detections in
        `set_aside` (indices: parts the caller's policy left for the rest of the bin) are never picked
        or pushed instead."""
        if self.scene is None:
            raise RuntimeError("reset the cell before acting")
        if self.active_estimator is None:
            raise RuntimeError("the cell was reset without an estimator: it cannot pick a detection")
        self.attempts += 1
        step = self._step(self.attempts)
        if not 0 <= index < len(self.detections):
            if not self.detections:
                step.reason = Reason.NO_DETECTION
                step.detail = f"the segmenter found nothing; {len(self.remaining())} objects are in the bin"
            else:
                step.reason = Reason.INVALID_ACTION
                step.detail = (
                    f"no detection with index {index}; detected indices: 0..{len(self.detections) - 1}"
                )
            self.capture()
            return step
        target = self.detections[index]
        report = self.pick_attempt.run(
            target,
            self.last_observation,
            avoid=self._grasp_memory.avoid(target.mask),
            avoid_pushes=self._push_memory.still(target.mask),
            alternatives=self._alternatives(index, set_aside) if self.settings.pass_over else (),
        )
        self._learn(report, report.detection or target)
        self.other_actions += report.push is not None
        index_of = {id(d): k for k, d in enumerate(self.detections)}
        step.report = report
        step.detection_index = index_of[id(report.detection or target)]
        step.passed_over_indices = [index_of[id(d)] for d in report.passed_over_detections]
        return self._acted(step)

    def stir(self) -> CellStep:
        """At a dead end, sweep a tool through the pile (`PickAttempt.stir`) and capture the bin again;
        a step with no report (reason NO_REACHABLE_GRASP, `detail` why) when no tool has a sweep."""
        if self.scene is None:
            raise RuntimeError("reset the cell before acting")
        step = self._step(self.attempts + 1)
        rack = self.pick_attempt.rack
        if rack is not None and not any(rack.holds(d.model) for d in self.detections):
            step.reason = Reason.NO_REACHABLE_GRASP
            step.detail = "no stir: no tool of the cell has a grasp on any part in view, wherever it lies"
            return step
        report = self.pick_attempt.stir(self.last_observation, self._stirrer)
        if report.push is None:
            step.reason, step.detail = report.reason, report.detail
            return step
        self.attempts += 1
        self.other_actions += 1
        step.report = report
        return self._acted(step)

    def _step(self, attempt: int) -> CellStep:
        """A step of action number `attempt` on the current frame, before its report."""
        return CellStep(
            attempt,
            self.active_segmenter.name,
            segmenters.uses_ground_truth(self.active_segmenter),
            len(self.detections),
            segmenter_runtime=self.segmenter_runtime,
        )

    def _acted(self, step: CellStep) -> CellStep:
        """A step whose action was made: where it was made, and the bin captured again."""
        step.planner, step.bin, step.gripper = (
            self.settings.planner,
            self.scene.config.bin.name,
            self.scene.config.gripper,
        )
        self.capture()
        return step

    def _learn(self, report: AttemptReport, detection: Detection) -> None:
        """Remember a push that did not help and a grasp that failed at the part, on the segment acted
        on; believe the part picked when the gripper's sensors say it holds something. Only what the
        robot sensed counts, never the evaluation's verdict."""
        if report.push is not None:
            made = PastPush(tuple(report.push["direction"]), bool(report.push["on_top"]))
            self._push_memory.record(detection.mask, made)
        if report.grasp is not None and report.sensed_failure:  # its sensors say it holds nothing
            dropped = report.grasp.get("hold_margin") if report.vacuum_lost else None
            failed = FailedGrasp(
                np.array(report.grasp["T_world_tcp"]),
                report.grasp.get("index"),
                detection.model.name,
                dropped_at=dropped,
                tool=report.tool,
            )
            self._grasp_memory.record(detection.mask, failed)
        if report.believed_picked:  # what it identified, it believes it took
            names = [m.name for m in self.believed]
            if detection.name in names:
                self.believed.pop(names.index(detection.name))
        self.last_estimate = report.T_cam_obj_est

    def _alternatives(
        self, index: int, set_aside: Collection[int] = ()
    ) -> list[tuple[Detection, list[FailedGrasp], list[PastPush]]]:
        """The other detections but those `set_aside`, highest first, each with the grasps that already
        failed on it and the pushes that did not move it."""
        others = [k + 1 for k in range(len(self.detections)) if k != index and k not in set_aside]
        order = [label - 1 for label in highest_first(self.last_observation.depth, self.labels, others)]
        return [
            (d, self._grasp_memory.avoid(d.mask), self._push_memory.still(d.mask))
            for d in (self.detections[k] for k in order)
        ]

    def close(self) -> None:
        if self.scene is not None:
            self.scene.close()
            self.scene = None
