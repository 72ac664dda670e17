"""`binpick/BinPickEEF-v0`: the low-level variant for learning. Each step moves the end effector by a
small delta pose and commands the gripper, through the same mink controller; success is the same as in
BinPick-v0 (an object at least 0.10 m above its resting height, held by both fingers)."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from gymnasium import spaces
from scipy.spatial.transform import Rotation

from binpick.perception.segmentation import segmenter as segmenters
from binpick.sim.panda import PANDA
from binpick.sim.scene import BinScene
from binpick.tasks.cell import PickCell
from binpick.tasks.envs.pick import SceneEnv, camera_spaces
from binpick.tasks.grasping.controller import SimulationUnstable
from binpick.tasks.grasping.gripper import SuctionCup
from binpick.tasks.settings import PickSettings

MAX_STEP_TRANSLATION = 0.02  # m per step at |action| = 1
MAX_STEP_ROTATION = 0.15  # rad per step at |action| = 1
STEP_TIME = 0.1  # simulated seconds per step
READY_HEIGHT = 0.30  # TCP height above the bin floor at reset, pointing down
READY_SIDE_OFFSET = 0.15  # m beyond the bin's side wall at reset (out of the overhead camera's way)


class BinPickEEFEnv(SceneEnv):
    """Action: [dx, dy, dz, droll, dpitch, dyaw, gripper] in [-1, 1] (world-frame deltas; gripper > 0
    opens). Observation: the overhead camera's rgb and depth, the `segmentation` labels of the
    segmenter's detections (0 background, k + 1 where detection k is, as in `BinPick-v0`; `segmenter="gt"`
    gives the renderer's instance masks instead: ground truth, marked in `info["segmenter_uses_ground_truth"]`),
    the TCP pose and the finger gap. Reward 1 when an object is lifted and held; the episode then
    terminates. `split` or `catalogue` (a user's parts; also reset options) choose the objects, `bin`
    ("tray" or "tote"; also a reset option) the bin. With `gripper="suction"` the last action switches
    the vacuum (<= 0: on, engaging on a part the lip touches and seals on; > 0: off), `finger_gap` reads 0
    and "held" means held by the vacuum.

    Args:
        split: the objects' split ("test"; also a reset option).
        num_objects: objects per bin (5).
        max_steps: steps before the episode is truncated (200).
        catalogue: a user's parts instead of the split (also a reset option).
        bin: "tray" or "tote" (also a reset option).
        gripper: "parallel" (the Franka hand) or "suction".
        depth_noise: the sensor's depth noise on.
        render_mode: None or "rgb_array".
        segmenter: "learned" (the camera only) or "gt" (ground truth).

    Raises:
        ValueError: an unknown gripper or render mode.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        split: str = "test",
        num_objects: int = 5,
        max_steps: int = 200,
        catalogue: str | None = None,
        bin: str = "tray",
        gripper: str = "parallel",
        depth_noise: bool = True,
        render_mode: str | None = None,
        segmenter: str = segmenters.DEFAULT_SEGMENTER,
    ) -> None:
        if gripper not in ("parallel", "suction"):
            raise ValueError(
                f"unknown gripper '{gripper}' for BinPickEEF-v0, which drives one tool: 'parallel' or "
                "'suction' (a tool changer, 'parallel+suction', is BinPick-v0's and the campaigns')"
            )
        self.render_mode = render_mode
        self.segmenter = segmenters.create(segmenter) if isinstance(segmenter, str) else segmenter
        self.catalogue = catalogue
        self.bin = bin
        self.gripper = gripper
        self.split, self.num_objects, self.max_steps, self.depth_noise = (
            split,
            num_objects,
            max_steps,
            depth_noise,
        )
        self.observation_space = spaces.Dict(
            {
                **camera_spaces(),
                "tcp_pose": spaces.Box(-10.0, 10.0, (7,), np.float64),  # position, quaternion (w, x, y, z)
                "finger_gap": spaces.Box(0.0, 0.1, (1,), np.float64),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, (7,), np.float32)
        self.cell = PickCell(pickable_only=False)  # the engine: bins, capture, segmentation, the tool
        # checked as every pick setting is (tasks.settings), the catalogue loaded once
        PickSettings(
            objects=num_objects, split=split, catalogue=catalogue, bin=bin, gripper=gripper
        ).check_catalogue()
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")

    @property
    def scene(self) -> BinScene | None:
        """The cell's physics scene (for rendering and scoring)."""
        return self.cell.scene

    def close(self) -> None:
        self.cell.close()

    def _observe(self) -> dict[str, np.ndarray]:
        self.cell.capture()  # rendered and segmented by the engine, as BinPick-v0's frames are
        obs = self.cell.last_observation
        tcp = self.controller.tcp_pose()
        x, y, z, w = Rotation.from_matrix(tcp[:3, :3]).as_quat()
        gap = np.clip([self.controller.finger_gap()], 0.0, 0.1)
        return {
            "rgb": obs.rgb,
            "depth": obs.depth,
            "segmentation": self.cell.labels.copy(),
            "tcp_pose": np.array([*tcp[:3, 3], w, x, y, z]),
            "finger_gap": gap,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        options = options or {}
        settings = PickSettings(
            objects=int(options.get("num_objects", self.num_objects)),
            split=options.get("split", self.split),
            catalogue=options.get("catalogue", self.catalogue),
            bin=options.get("bin", self.bin),
            gripper=self.gripper,
            depth_noise=self.depth_noise,
            push=False,
        )
        # the engine builds the bin, the tool and its controller; the agent drives the controller itself
        self.cell.reset(settings, int(self.np_random.integers(2**31 - 1)), None, self.segmenter)
        self.controller = self.cell.pick_attempt.controller
        self.ik = self.controller.ik
        bin_config = self.scene.config.bin
        ready = np.eye(4)
        ready[:3, :3] = np.diag([1.0, -1.0, -1.0])
        # beside the bin, not between the overhead camera and it (there the hand filled the whole image)
        x, y = bin_config.center_xy
        ready[:3, 3] = [
            x,
            y + bin_config.inner_size[1] / 2 + READY_SIDE_OFFSET,
            bin_config.floor_z + READY_HEIGHT,
        ]
        self.controller.move(ready, 2.0, PANDA.gripper_open)
        self._target_pose = ready
        self._gripper = PANDA.gripper_open
        self._rest = {
            i.instance_id: float(self.scene.object_pose(i.instance_id)[2, 3]) for i in self.scene.instances
        }
        self._steps = 0
        info = {
            "objects": {i.instance_id: i.name for i in self.scene.instances},  # for scoring, not acting
            "segmenter": self.segmenter.name,
            "segmenter_uses_ground_truth": segmenters.uses_ground_truth(self.segmenter),
        }
        return self._observe(), info

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        if self.scene is None:
            raise RuntimeError("call reset() before step()")
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        target = self._target_pose.copy()
        target[:3, 3] += action[:3] * MAX_STEP_TRANSLATION
        target[:3, :3] = Rotation.from_rotvec(action[3:6] * MAX_STEP_ROTATION).as_matrix() @ target[:3, :3]
        self._target_pose = target
        self._gripper = PANDA.gripper_open if action[6] > 0 else PANDA.gripper_closed
        self._steps += 1
        unstable = False
        try:
            for _ in range(round(STEP_TIME / self.controller.config.control_dt)):
                self.controller.tick(self.ik.step(target), self._gripper)
        except SimulationUnstable:
            unstable = True
        contacts = self.controller.finger_contacts()
        gripper = self.controller.gripper
        if isinstance(gripper, SuctionCup):
            if action[6] > 0:
                gripper.release()
            elif gripper.engaged is None:
                for instance in sorted(set().union(*contacts.values())):
                    if gripper.seal(instance).ok:
                        gripper.engage(instance)
                        break
            held = {gripper.engaged} if gripper.engaged is not None else set()
        else:
            held = set.intersection(*contacts.values()) if contacts else set()
        lifted = {i: float(self.scene.object_pose(i)[2, 3]) - z for i, z in self._rest.items()}
        success = any(lifted[i] >= self.controller.config.success_lift for i in held)
        info = {"is_success": success, "held": sorted(held), "lift_heights": lifted, "sim_unstable": unstable}
        terminated = success or unstable
        truncated = not terminated and self._steps >= self.max_steps
        return self._observe(), float(success), terminated, truncated, info
