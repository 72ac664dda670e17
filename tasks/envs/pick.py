"""Gymnasium environments: `binpick/BinPick-v0`, one step = one pick attempt on a chosen object."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from binpick.perception.segmentation import segmenter as segmenters
from binpick.perception.segmentation.types import Detection
from binpick.sim.builder import VIEWER
from binpick.sim.config import MAX_OBJECTS, SceneConfig
from binpick.sim.scene import BinScene
from binpick.tasks.cell import PickCell
from binpick.tasks.errors import SettingsError
from binpick.tasks.settings import NAMES as SETTING_NAMES
from binpick.tasks.settings import PickSettings, objects_follow_names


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
    empty bin are tried); truncated after `max_attempts` pick attempts (or as many pushes). `info` carries the
    attempt's metrics: is_success, reason, estimator and runtime, pose errors, grasp, timings (simulated
    seconds per phase). `wall_clock_metrics=True` adds the wall-clock figures (estimator_runtime,
    wall_time), which differ between identical runs (campaigns ask for them; replays and Gymnasium's
    env checker need them off, the default);
    `pickable_only=False` lets the test objects the hand cannot pick into the bins too. `estimator` is a
    registry name, an import path ('package.module:Class'), or an estimator object. `planner`: "sensed"
    (default: the hand is checked against what the depth image shows) or "privileged" (against the
    other objects' true geometry: ground truth, an upper bound); `info["planner"]` says which. `push`
    (parallel jaw): a target no grasp reaches is pushed into free space instead (`reason` "pushed",
    reward 0, `info["push"]` the push; pushes are bounded by `max_attempts` apart from picks); False:
    `no_reachable_grasp`.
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

    Args:
        estimator: a registry name, an import path ('package.module:Class') or an estimator object
            (default "oracle").
        estimator_options: the estimator's options (default none).
        settings: the pick settings (`tasks.settings.PickSettings`; default 5 objects); any of its fields
            may also be given by name (`**overrides`) and, except the three below, as a reset option.
        pickable_only: keep the test objects the hand cannot pick out of the bins (default True).
        wall_clock_metrics: add the wall-clock figures to `info` (default False).
        render_mode: None or "rgb_array".
        **overrides: PickSettings' fields by name: split ("test"), catalogue (None: the split), bin
            ("tray" or "tote"), gripper ("parallel", "suction" or "parallel+suction"), object_names
            (None: a seeded draw), num_objects (5), segmenter ("learned"), max_attempts (2 x
            num_objects), planner ("sensed"), push (True, parallel jaw only), pass_over (True),
            attempt_timeout (120 s, 0: none), depth_noise (True).

    Raises:
        ValueError: an unknown render mode or setting.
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
        self.cell = PickCell(pickable_only)  # the engine; this environment adapts it to Gymnasium
        self.cell.estimator(estimator, estimator_options or {})  # a bad name fails here, at gym.make
        self.cell.segmenter(self._segmenter_object or self.settings.segmenter)

    @property
    def scene(self) -> BinScene | None:
        """The cell's physics scene (for rendering and scoring)."""
        return self.cell.scene

    @property
    def detections(self) -> list[Detection]:
        """The segmenter's detections in the current frame, best first (action k picks detection k)."""
        return self.cell.detections

    @property
    def last_observation(self) -> Any:
        """The last capture (sensor data and, for scoring, the renderer's truth)."""
        return self.cell.last_observation

    @property
    def last_estimate(self) -> np.ndarray | None:
        """T_cam_obj the last attempt's grasp was planned from."""
        return self.cell.last_estimate

    def remaining(self) -> list[int]:
        """Instance ids still in the bin (ground truth: for scoring)."""
        return self.cell.remaining()

    def close(self) -> None:
        self.cell.close()

    def _observation(self) -> dict[str, np.ndarray]:
        obs = self.cell.last_observation
        return {"rgb": obs.rgb, "depth": obs.depth, "segmentation": self.cell.labels.copy()}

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
        seed_of_bin = int(self.np_random.integers(2**31 - 1))
        estimator = self.cell.estimator(estimator_name, estimator_options)
        segmenter = self.cell.segmenter(segmenter_object or settings.segmenter)
        self.cell.reset(settings, seed_of_bin, estimator, segmenter)
        info = {
            "scene_seed": seed_of_bin,
            "objects": {i.instance_id: i.name for i in self.scene.instances},
            "estimator": estimator.name,
            "segmenter": segmenter.name,
            "segmenter_uses_ground_truth": segmenters.uses_ground_truth(segmenter),
            "planner": settings.planner,
            "uses_ground_truth": bool(getattr(estimator, "uses_ground_truth", False)),
        }
        return self._observation(), info

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        if self.scene is None:
            raise RuntimeError("call reset() before step()")
        step = self.cell.act(int(action))
        info = step.as_row()
        # The episode ends when the robot sees nothing to try, not when the simulation's bin is empty: a
        # segmenter's false detections in an empty bin are tried as a cell would try them.
        terminated = not self.cell.detections
        truncated = not terminated and self.cell.budget_spent
        if step.report is not None and not self.wall_clock_metrics:
            for key in ("estimator_runtime", "wall_time", "segmenter_runtime"):
                info.pop(key)
            for entry in info["passed_over"]:
                entry.pop("estimator_runtime")
        return self._observation(), float(step.is_success), terminated, truncated, info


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
    try:
        return settings.with_(**objects_follow_names(changes)), segmenter
    except SettingsError as error:
        unknown = set(changes) - set(SETTING_NAMES)
        if unknown:  # the environment's words: its options are the settings plus the estimator
            raise SettingsError(
                f"unknown options {sorted(unknown)}; expected some of "
                f"{sorted({*SETTING_NAMES, 'num_objects', 'estimator', 'estimator_options'})}"
            ) from None
        raise error
