"""Clips of pick attempts: the overhead camera beside the viewer camera (cropped to the bin), a few
frames a simulated second while the arm moves, the planned grasp drawn in both, saved as an animated
GIF (browsers play it in the report, no codec needed). Recording keeps the joint positions only;
rendering them afterwards puts the scene's state back as it was, so a recorded attempt is the same
attempt: the rows do not change (tested)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from binpick.tasks.campaign.atomic import write_atomically

if TYPE_CHECKING:
    from binpick.sim.scene import BinScene

FRAME_SIZE = (320, 240)  # pixels of each camera's panel in a saved frame
TICKS_PER_FRAME = 10  # control ticks (50 Hz) between frames: 5 frames a simulated second
FRAME_MS = 100  # ms a frame shows in the GIF: twice real time


@dataclass
class ClipRecorder:
    """Called after every control tick of a PickController (`PickController.observers`); keeps every
    `every`-th tick's joint positions while `recording` (a copy: cheap, so every attempt of the overlay
    episodes is recorded and only the failed ones are rendered, by `render_states`)."""

    scene: BinScene
    every: int = TICKS_PER_FRAME
    recording: bool = False
    states: list[np.ndarray] = field(default_factory=list)
    _ticks: int = 0

    def start(self) -> None:
        self.recording, self.states, self._ticks = True, [], 0

    def stop(self) -> list[np.ndarray]:
        self.recording = False
        states, self.states = self.states, []
        return states

    def __call__(self) -> None:
        if not self.recording:
            return
        if self._ticks % self.every == 0:
            self.states.append(self.scene.data.qpos.copy())
        self._ticks += 1


def render_states(scene: BinScene, states: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """(overhead, viewer) images of the scene at each recorded joint state, with a renderer of their
    own (no shadows: a fifth of the scene renderer's time); the scene's state is put back as it was,
    bit for bit (kinematics only, from the restored joint positions)."""
    import mujoco

    from binpick.sim.builder import OVERHEAD, VIEWER
    from binpick.sim.render import Renderer

    model, data = scene.model, scene.data
    saved = data.qpos.copy()
    renderer = Renderer(model, scene.renderer.width, scene.renderer.height, shadows=False)
    images = []
    try:
        for qpos in states:
            data.qpos[:] = qpos
            mujoco.mj_kinematics(model, data)
            images.append((renderer.rgb(data, OVERHEAD), renderer.rgb(data, VIEWER)))
    finally:
        renderer.close()
        data.qpos[:] = saved
        mujoco.mj_kinematics(model, data)
    return images


def camera_projection(scene: BinScene, camera: str) -> tuple[np.ndarray, np.ndarray]:
    """(K, T_cam_world) of one of the scene's cameras in the OpenCV convention, at the render size."""
    model, data = scene.model, scene.data
    index = model.camera(camera).id
    height, width = scene.renderer.height, scene.renderer.width
    focal = (height / 2) / np.tan(np.radians(model.cam_fovy[index]) / 2)
    K = np.array([[focal, 0, width / 2], [0, focal, height / 2], [0, 0, 1.0]])
    T_world_cam = np.eye(4)
    # MuJoCo cameras look along -z with y up; OpenCV's along +z with y down
    T_world_cam[:3, :3] = data.cam_xmat[index].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
    T_world_cam[:3, 3] = data.cam_xpos[index]
    return K, np.linalg.inv(T_world_cam)


def _project(points: np.ndarray, K: np.ndarray, T_cam_world: np.ndarray) -> np.ndarray | None:
    in_cam = points @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    if np.any(in_cam[:, 2] <= 0):
        return None
    return (in_cam @ K.T)[:, :2] / in_cam[:, 2:3]


def bin_crop(
    scene: BinScene, K: np.ndarray, T_cam_world: np.ndarray, margin: float = 0.12
) -> tuple[int, int, int, int]:
    """(left, top, right, bottom) pixels around the bin and `margin` m beyond it, at the panel's aspect."""
    bin_config = scene.config.bin
    (x, y), (sx, sy, _) = bin_config.center_xy, bin_config.inner_size
    corners = np.array(
        [
            [x + dx * (sx / 2 + margin), y + dy * (sy / 2 + margin), z]
            for dx in (-1, 1)
            for dy in (-1, 1)
            for z in (bin_config.floor_z, bin_config.rim_z + margin)
        ]
    )
    pixels = _project(corners, K, T_cam_world)
    height, width = scene.renderer.height, scene.renderer.width
    if pixels is None:
        return 0, 0, width, height
    (left, top), (right, bottom) = pixels.min(axis=0), pixels.max(axis=0)
    aspect = FRAME_SIZE[0] / FRAME_SIZE[1]
    cu, cv, w, h = (left + right) / 2, (top + bottom) / 2, right - left, bottom - top
    w, h = max(w, h * aspect), max(h, w / aspect)
    w, h = min(w, width), min(h, height)
    left, top = int(np.clip(cu - w / 2, 0, width - w)), int(np.clip(cv - h / 2, 0, height - h))
    return left, top, left + int(w), top + int(h)


def draw_grasp(frame: np.ndarray, K: np.ndarray, T_cam_world: np.ndarray, grasp: dict | None) -> np.ndarray:
    """The planned grasp on a frame: a ring at the TCP and a line back along the approach toward the
    pre-grasp (yellow)."""
    import cv2

    if not grasp or "T_world_tcp" not in grasp:
        return frame
    tcp = np.asarray(grasp["T_world_tcp"], dtype=np.float64)
    pixels = _project(np.array([tcp[:3, 3], tcp[:3, 3] - 0.1 * tcp[:3, 2]]), K, T_cam_world)
    if pixels is None:
        return frame
    out = np.ascontiguousarray(frame.copy())
    (u0, v0), (u1, v1) = np.round(pixels).astype(int)
    cv2.line(out, (u0, v0), (u1, v1), (255, 220, 0), 2)
    cv2.circle(out, (u0, v0), 8, (255, 220, 0), 2)
    return out


def compose(
    scene: BinScene, frames: list[tuple[np.ndarray, np.ndarray]], grasp: dict | None
) -> list[np.ndarray]:
    """Each (overhead, viewer) pair as one image: both panels at FRAME_SIZE, the viewer cropped to the
    bin, the planned grasp drawn in both."""
    import cv2

    from binpick.sim.builder import OVERHEAD, VIEWER

    overhead, viewer = camera_projection(scene, OVERHEAD), camera_projection(scene, VIEWER)
    left, top, right, bottom = bin_crop(scene, *viewer)
    composed = []
    for top_view, side_view in frames:
        a = cv2.resize(draw_grasp(top_view, *overhead, grasp), FRAME_SIZE, interpolation=cv2.INTER_AREA)
        b = draw_grasp(side_view, *viewer, grasp)[top:bottom, left:right]
        composed.append(np.hstack([a, cv2.resize(b, FRAME_SIZE, interpolation=cv2.INTER_AREA)]))
    return composed


def save_clip(path: Path, frames: list[np.ndarray], caption: str = "") -> Path:
    """Write `frames` (H, W, 3 uint8) as an animated GIF, `caption` on every frame."""
    import cv2
    from PIL import Image

    if not frames:
        raise ValueError("no frames to save")
    images = []
    for frame in frames:
        image = np.ascontiguousarray(frame.copy())
        if caption:
            cv2.putText(
                image, caption, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA
            )
        images.append(Image.fromarray(image).quantize(colors=64, method=Image.Quantize.MEDIANCUT))
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: Path) -> None:
        images[0].save(tmp, save_all=True, append_images=images[1:], duration=FRAME_MS, loop=0, optimize=True)

    return write_atomically(path, write)
