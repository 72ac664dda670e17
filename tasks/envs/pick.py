"""Gymnasium environments: `binpick/BinPick-v0`, one step = one pick attempt on a chosen object."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from binpick.perception.estimator import create
from binpick.perception.segmentation import segmenter as segmenters
from binpick.perception.segmentation.types import Detection, label_image
from binpick.sim.builder import VIEWER
from binpick.sim.config import MAX_OBJECTS, BinConfig, SceneConfig
from binpick.sim.scene import BinScene
from binpick.tasks.errors import SettingsError
from binpick.tasks.grasping.attempt import PickAttempt
from binpick.tasks.grasping.controller import PickController
from binpick.tasks.grasping.limits import phase, phase_limit
from binpick.tasks.grasping.outcome import Reason
from binpick.tasks.grasping.planner import PlannerConfig
from binpick.tasks.grasping.planning_scene import PlanningScene
from binpick.tasks.grasping.policy import FailedGrasp, GraspMemory, PastPush, PushMemory, highest_first
from binpick.tasks.grasping.privileged import ground_truth_planning_scene
from binpick.tasks.grasping.push import PushPlanner
from binpick.tasks.grasping.tools import ToolRack
from binpick.tasks.settings import NAMES as SETTING_NAMES
from binpick.tasks.settings import PickSettings


def camera_spaces() -> dict[str, spaces.Box]:
    """The overhead camera's part of both environments' observation spaces."""
    intr = SceneConfig().camera.intrinsics
    h, w = intr.height, intr.width
    return {
        "rgb": spaces.Box(0, 255, (h, w, 3), np.uint8),
        "depth": spaces.Box(0.0, 10.0, (h, w), np.float32),
        "segmentation": spaces.Box(0, MAX_OBJECTS, (h, w), np.int32),
    }


class SceneEnv(gym.Env):
    """What both binpick environments share: a BinScene, rendering from the viewer camera, closing."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 4}
    scene: BinScene | None = None
    render_mode: str | None = None

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array" or self.scene is None:
            return None
        return self.scene.renderer.rgb(self.scene.data, VIEWER)

    def close(self) -> None:
        if self.scene is not None:
            self.scene.close()
            self.scene = None


class BinPickEnv(SceneEnv):
    """Pick objects out of a seeded bin with a pose estimator in the loop.

    Action: index of the detected object to pick: k picks the segment labelled k + 1 in this step's
    `segmentation` (the segmenter's detections, best first; they are found anew after every attempt).
    Observation: the overhead camera's `rgb`, `depth` (metres, 0 = no reading) and `segmentation` (the
    segmenter's labels, 0 = nothing found). `segmenter`: "learned" (default, the trained network and
    template identification: the camera only) or "gt" (the renderer's masks and identities: ground
    truth, an upper bound; `info["segmenter_uses_ground_truth"]` says so). The segmenter identifies
    each segment among the bin's manifest, the CAD models of the objects dropped in (as BOP lists the
    objects present), less those the robot believes it has picked (its sensors said it held something
    after the lift: `info["believed_picked"]`). Reward 1 for a successful pick. Terminated when the
    segmenter finds nothing (what the robot sees, not the simulation's count: false detections in an
    empty bin are tried); truncated after `max_attempts` attempts. `info` carries the
    attempt's metrics: is_success, reason, estimator and runtime, pose errors, grasp, timings (simulated
    seconds per phase). `wall_clock_metrics=True` adds the wall-clock figures (estimator_runtime,
    wall_time), which differ between identical runs (campaigns ask for them; replays and Gymnasium's
    env checker need them off, the default);
    `pickable_only=False` lets the test objects the hand cannot pick into the bins too. `estimator` is a
    registry name, an import path ('package.module:Class'), or an estimator object. `planner`: "sensed"
    (default: the hand is checked against what the depth image shows) or "privileged" (against the
    other objects' true geometry: ground truth, an upper bound); `info["planner"]` says which. `push`
    (parallel jaw): a target no grasp reaches is pushed into free space instead (`reason` "pushed",
    reward 0, `info["push"]` the push; it counts toward `max_attempts`); False: `no_reachable_grasp`.
    `pass_over`: when no grasp reaches the chosen detection, the other detections are planned for, highest
    first, and the first a grasp reaches is picked instead (a cell plans its parts before it moves);
    when none has one, the first of them all that a push helps is pushed; only then is the target
    refused. `info["detection_index"]` is the detection acted on, `info["passed_over"]` those planned
    for and left, with their pose errors (`info["passed_over_indices"]`: their indices). False: the chosen detection only.
    `attempt_timeout` limits estimation and planning of each attempt (then `reason` is `timeout`) and
    segmenting a frame; building a bin and the segmenter's templates get ten times the limit, at least
    30 s (past a limit there, `reset` or `step` raises `AttemptTimeout`, which a campaign records as the
    episode's error). In one process the limit is a SIGALRM timer, kept only when the environment steps
    in the main thread.

    | argument | default | reset option |
    |---|---|---|
    | split | "test" | yes |
    | catalogue | None (the split) | yes |
    | bin | "tray" (or "tote": 0.40 x 0.30 x 0.20 m inside) | yes |
    | gripper | "parallel" (the Franka hand), "suction" (a 22 mm cup) or "parallel+suction" (a tool changer) | yes |
    | object_names | None (a seeded draw) | yes |
    | num_objects | 5 | yes |
    | estimator, estimator_options | "oracle", {} | yes |
    | segmenter | "learned" | yes |
    | max_attempts | 2 x num_objects | yes |
    | planner | "sensed" | yes |
    | push | True (parallel jaw only) | yes |
    | pass_over | True | yes |
    | attempt_timeout | 120 s (0: none) | yes |
    | depth_noise | True | yes |
    | settings | None (`tasks.settings.PickSettings` with 5 objects) | no |
    | pickable_only | True | no |
    | wall_clock_metrics | False | no |
    | render_mode | None | no |
    """

    def __init__(
        self,
        estimator: str | Any = "oracle",
        estimator_options: dict | None = None,
        settings: PickSettings | None = None,
        pickable_only: bool = True,
        wall_clock_metrics: bool = False,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} not supported; use one of {self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        # The pick settings (tasks.settings): `settings`, any field of it given by name over them.
        self.settings, self._segmenter_object = _with_overrides(
            settings or PickSettings(objects=5), overrides
        )
        self.settings.check_catalogue()
        self._default_estimator = (estimator, estimator_options or {})
        # Test objects the hand cannot pick from a bin (bigger_milk: 81 mm thinnest side; a flat
        # macaroni_and_cheese box) would measure the hand, not the estimator: they stay out of the bins
        # unless asked for (objects/splits.json, test_not_pickable).
        self.pickable_only = pickable_only
        # Wall-clock figures (estimator runtime, attempt wall time) differ between identical runs: only
        # when asked for, so that the default environment replays exactly (gymnasium's env checker).
        self.wall_clock_metrics = wall_clock_metrics
        self.observation_space = spaces.Dict(camera_spaces())
        self.action_space = spaces.Discrete(MAX_OBJECTS)
        self.scene: BinScene | None = None
        self._estimators: dict[tuple, Any] = {}
        self._segmenters: dict[str, Any] = {}
        self.detections: list[Detection] = []
        self._attempts = 0
        self._grasp_memory = GraspMemory()
        self._push_memory = PushMemory()
        self._estimator(estimator, estimator_options or {})  # a bad name fails here, at gym.make
        self._segmenter(self._segmenter_object or self.settings.segmenter)

    def _estimator(self, name: str | Any, options: dict) -> Any:
        """A registry name or import path is created once per option set; an object with `estimate` is
        used as it is."""
        if not isinstance(name, str):
            return name
        key = (name, tuple(sorted(options.items())))
        if key not in self._estimators:
            self._estimators[key] = create(name, **options)
        return self._estimators[key]

    def _segmenter(self, spec: str | Any) -> Any:
        if not isinstance(spec, str):
            return segmenters.create(spec)
        if spec not in self._segmenters:
            self._segmenters[spec] = segmenters.create(spec)
        return self._segmenters[spec]

    def _catalogue(self) -> list:
        """The manifest less what the robot believes it has picked (all of it if that runs out)."""
        return self._believed or list(self._manifest)

    def _observe(self) -> dict[str, np.ndarray]:
        assert self.scene is not None
        # The full observation (intrinsics, camera pose) the next attempt will estimate from.
        self.last_observation = self.scene.capture(noise=self.episode_settings.depth_noise, visibility=False)
        obs = self.last_observation
        start = time.perf_counter()
        with phase("segment", self.episode_settings.attempt_timeout):
            found = segmenters.segment_frame(self._active_segmenter, obs, self._catalogue())
        self.segmenter_runtime = time.perf_counter() - start
        self.detections = found[:MAX_OBJECTS]
        self._labels = label_image(self.detections, obs.mask.shape)
        return {
            "rgb": obs.rgb,
            "depth": obs.depth,
            "segmentation": self._labels.copy(),  # the agent's own copy
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        options = dict(options or {})
        estimator_name, estimator_options = self._default_estimator
        estimator_name = options.pop("estimator", estimator_name)
        estimator_options = options.pop("estimator_options", estimator_options)
        settings, segmenter_object = _with_overrides(self.settings, options)  # this episode's
        segmenter_object = segmenter_object or (None if "segmenter" in options else self._segmenter_object)
        if settings.catalogue != self.settings.catalogue:
            settings.check_catalogue()
        self.episode_settings = settings
        if self.scene is not None:
            self.scene.close()
        scene_seed = int(self.np_random.integers(2**31 - 1))
        config = SceneConfig(
            num_objects=settings.objects,
            split=settings.split,
            catalogue=settings.catalogue,
            object_names=settings.object_names,
            bin=BinConfig.preset(settings.bin),
            gripper=settings.gripper,
            pickable_only=self.pickable_only,
        )
        if not settings.depth_noise:
            config = replace(config, depth_noise=None)
        with phase("reset", phase_limit("reset", settings.attempt_timeout)):
            self.scene = BinScene(config, seed=scene_seed)
        self._max_attempts = settings.attempts_per_episode
        estimator = self._estimator(estimator_name, estimator_options)
        self._active_segmenter = self._segmenter(segmenter_object or settings.segmenter)
        self._manifest = list(self.scene.object_models)
        self._believed = list(self._manifest)
        prepare = getattr(self._active_segmenter, "prepare", None)
        if prepare is not None:  # e.g. the templates of the bin's objects: once per object, cached
            with phase("templates", phase_limit("templates", settings.attempt_timeout)):
                prepare(self._manifest)
        self.planner_mode = settings.planner
        if self.planner_mode == "privileged":  # ground truth: the other objects' true geometry
            planning = ground_truth_planning_scene(self.scene, self._manifest)
        else:
            planning = PlanningScene(self.scene.config, self._manifest)
        rack = ToolRack(self.scene, planning, PlannerConfig(mode=self.planner_mode))
        jaw = rack.tools.get("parallel")
        pusher = PushPlanner(jaw.planner) if settings.push and jaw is not None else None
        tool = rack.current
        self._attempt = PickAttempt(
            self.scene,
            estimator,
            tool.planner,
            PickController(self.scene, tool.ik, gripper=tool.gripper),
            timeout=settings.attempt_timeout,
            pusher=pusher,
            rack=rack,
        )
        self._attempts = 0
        self._pass_over = settings.pass_over
        self._grasp_memory = GraspMemory()
        self._push_memory = PushMemory()
        self.last_estimate = None  # T_cam_obj the last attempt's grasp was planned from
        observation = self._observe()
        info = {
            "scene_seed": scene_seed,
            "objects": {i.instance_id: i.name for i in self.scene.instances},
            "estimator": estimator.name,
            "segmenter": self._active_segmenter.name,
            "segmenter_uses_ground_truth": segmenters.uses_ground_truth(self._active_segmenter),
            "planner": self.planner_mode,
            "uses_ground_truth": bool(getattr(estimator, "uses_ground_truth", False)),
        }
        return observation, info

    def _alternatives(self, index: int) -> list[tuple[Detection, list[FailedGrasp], list[PastPush]]]:
        """The other detections, highest first, each with the grasps that already failed on it and the
        pushes that did not move it."""
        others = [k + 1 for k in range(len(self.detections)) if k != index]
        order = [label - 1 for label in highest_first(self.last_observation.depth, self._labels, others)]
        return [
            (d, self._grasp_memory.avoid(d.mask), self._push_memory.still(d.mask))
            for d in (self.detections[k] for k in order)
        ]

    def remaining(self) -> list[int]:
        """Instance ids still in the bin."""
        assert self.scene is not None
        return [i.instance_id for i in self.scene.instances if self.scene.in_play(i.instance_id)]

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        if self.scene is None:
            raise RuntimeError("call reset() before step()")
        index = int(action)
        self._attempts += 1
        segmenter_info = {
            "segmenter": self._active_segmenter.name,
            "segmenter_uses_ground_truth": segmenters.uses_ground_truth(self._active_segmenter),
            "detections": len(self.detections),
        }
        if not 0 <= index < len(self.detections):
            if not self.detections:
                reason = Reason.NO_DETECTION
                detail = f"the segmenter found nothing; {len(self.remaining())} objects are in the bin"
            else:
                reason = Reason.INVALID_ACTION
                detail = f"no detection with index {index}; detected indices: 0..{len(self.detections) - 1}"
            info = {"is_success": False, "reason": str(reason), "detail": detail, "attempt": self._attempts}
            observation = self._observe()
            terminated = not self.detections  # the robot sees nothing to try
            truncated = not terminated and self._attempts >= self._max_attempts
            return observation, 0.0, terminated, truncated, {**info, **segmenter_info}
        target = self.detections[index]
        segmenter_runtime = self.segmenter_runtime
        report = self._attempt.run(
            target,
            self.last_observation,
            avoid=self._grasp_memory.avoid(target.mask),
            avoid_pushes=self._push_memory.still(target.mask),
            alternatives=self._alternatives(index) if self._pass_over else (),
        )
        detection = report.detection or target
        if report.push is not None:
            made = PastPush(tuple(report.push["direction"]), bool(report.push["on_top"]))
            self._push_memory.record(detection.mask, made)
        if (
            report.grasp is not None
            and report.grasp_outcome
            and Reason(report.grasp_outcome).failed_at_the_part
        ):
            failed = FailedGrasp(
                np.array(report.grasp["T_world_tcp"]),
                report.grasp.get("index"),
                detection.model.name,
                dropped_at=report.grasp.get("hold_margin")
                if report.grasp_outcome == str(Reason.DROPPED)
                else None,
                tool=report.tool,
            )
            self._grasp_memory.record(detection.mask, failed)
        if report.believed_picked:  # its sensors say it holds something: what it identified, it believes
            names = [m.name for m in self._believed]
            if detection.name in names:
                self._believed.pop(names.index(detection.name))
        self.last_estimate = report.T_cam_obj_est
        index_of = {id(d): k for k, d in enumerate(self.detections)}
        acted = index_of[id(detection)]
        left = [index_of[id(d)] for d in report.passed_over_detections]
        observation = self._observe()
        # The episode ends when the robot sees nothing to try, not when the simulation's bin is empty: a
        # segmenter's false detections in an empty bin are tried as a cell would try them.
        terminated = not self.detections
        truncated = not terminated and self._attempts >= self._max_attempts
        info = {
            **report.as_info(),
            **segmenter_info,
            "attempt": self._attempts,
            "planner": self.planner_mode,
            "bin": self.scene.config.bin.name,
            "gripper": self.scene.config.gripper,
            "detection_index": acted,  # the detection acted on (another than `action` when passed over)
            "passed_over_indices": left,  # the detections planned for and left
        }
        if self.wall_clock_metrics:
            info["segmenter_runtime"] = segmenter_runtime
        else:
            info.pop("estimator_runtime")
            info.pop("wall_time")
            for entry in info["passed_over"]:
                entry.pop("estimator_runtime")
        return observation, float(report.is_success), terminated, truncated, info


def _with_overrides(settings: PickSettings, overrides: dict[str, Any]) -> tuple[PickSettings, Any]:
    """`settings` with the named ones changed (`num_objects` is the environment's name of `objects`), and
    a segmenter object given instead of a name (None when a name or nothing was given)."""
    changes = dict(overrides)
    if "num_objects" in changes:
        changes["objects"] = changes.pop("num_objects")
    segmenter = changes.get("segmenter")
    if segmenter is not None and not isinstance(segmenter, str):
        changes["segmenter"] = str(getattr(segmenter, "name", type(segmenter).__name__))
    else:
        segmenter = None
    if changes.get("object_names"):
        changes["objects"] = len(changes["object_names"])
    try:
        return settings.with_(**changes), segmenter
    except SettingsError as error:
        unknown = set(changes) - set(SETTING_NAMES)
        if unknown:  # the environment's words: its options are the settings plus the estimator
            raise SettingsError(
                f"unknown options {sorted(unknown)}; expected some of "
                f"{sorted({*SETTING_NAMES, 'num_objects', 'estimator', 'estimator_options'})}"
            ) from None
        raise error
