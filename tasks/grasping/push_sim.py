"""Where a push leaves the part, predicted by simulating it: the part alone (its CAD model's convex parts
at the estimated pose, its mass and friction) in the robot's own bin, pushed by the closed fingertips as a
kinematic box along the planned path. A robot knows its workcell and the part's model, not its neighbours
(the planner checks the part's simulated path against what the camera sees around it).

Simulating rather than translating the part is what makes off-centre pushes plannable: a part lying
along a wall, pushed on its end beside the centre line, turns about its far corner and its near end
leaves the wall, where the fingers then fit; a translation model can only slide it along the wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from binpick.objects.model import ObjectModel
from binpick.sim.builder import (
    add_bin,
    add_collision_geoms,
    add_collision_mesh_assets,
    collision_part_masses,
    set_physics_options,
)
from binpick.sim.config import BinConfig
from binpick.sim.panda import PANDA
from binpick.tasks.grasping.search import poses_near

PUSHED = "pushed"
FINGERS = "fingers"
DRAG_TARGET = "drag_target"
DRAGGER = "dragger"
DRAGGER_MASS = 0.5  # kg of the welded fingertips (their weight presses on the part too)
REST_SHIFT = 0.005  # m and deg a part may settle from the estimate and still count as resting alone
REST_TURN_DEG = 5.0
MAX_OVERSHOOT = 0.03  # m a pushed part may slide beyond the hand's travel (a plausible prediction)
MAX_RISE = 0.03  # m it may rise (tipping onto a taller side)


@dataclass(frozen=True)
class PushPrediction:
    """The part's poses along a simulated push (world), the last where it comes to rest."""

    path: list[np.ndarray]  # T_world_obj every `sample_every` m of the hand's travel
    T_world_end: np.ndarray
    # whether the part, alone, stays where the estimate puts it before the push (a part leaning on a
    # neighbour falls over in a world without it: then the prediction says nothing)
    rests_alone: bool = True
    # whether the part went no farther than the hand and stayed on the floor: a part squeezed between
    # the kinematic fingers and a wall is launched, and then the prediction says nothing
    plausible: bool = True

    @property
    def moved(self) -> float:
        """m the part's origin moved."""
        return float(np.linalg.norm(self.T_world_end[:3, 3] - self.path[0][:3, 3]))


class PushSimulator:
    """A part-alone MuJoCo world per object model, compiled once and reused for every push on it."""

    def __init__(self, bin_config: BinConfig, timestep: float = 0.002) -> None:
        self.bin_config = bin_config
        self.timestep = timestep
        self._worlds: dict[tuple[str, str], tuple[mujoco.MjModel, mujoco.MjData]] = {}

    def _world(self, model: ObjectModel) -> tuple[mujoco.MjModel, mujoco.MjData]:
        key = (model.name, model.mesh_hash)
        if key not in self._worlds:
            spec = mujoco.MjSpec()
            spec.modelname = "push_prediction"
            set_physics_options(spec, self.timestep)
            add_bin(spec.worldbody, self.bin_config)
            parts = add_collision_mesh_assets(spec, model, "part")
            body = spec.worldbody.add_body(name=PUSHED)
            body.add_freejoint()
            add_collision_geoms(body, model, parts, collision_part_masses(model))
            _add_closed_fingers(spec.worldbody.add_body(name=FINGERS, mocap=True, pos=[0, 0, -1]))
            # for pushes from the top: the same fingertips on a body welded to a second mocap body. A
            # mocap body has no velocity, so its contacts push but never drag by friction; the welded
            # body moves with a velocity, and presses with its weight and the weld's (soft) stiffness,
            # about 9 N (the arm presses harder: 66 N commanded 3 mm into the floor; measured).
            spec.worldbody.add_body(name=DRAG_TARGET, mocap=True, pos=[0, 0, -2])
            dragger = spec.worldbody.add_body(name=DRAGGER, pos=[0, 0, -2])
            dragger.add_freejoint()
            _add_closed_fingers(dragger, mass=DRAGGER_MASS)
            weld = spec.add_equality()
            weld.type, weld.objtype = mujoco.mjtEq.mjEQ_WELD, mujoco.mjtObj.mjOBJ_BODY
            weld.name1, weld.name2 = DRAGGER, DRAG_TARGET
            # anchor at the dragger's origin, the two bodies' frames coincident, full torque: MjSpec's
            # default data (a zero quaternion, data[1] = 1) anchored the weld 1 m along the dragger's y,
            # where the fingertips hung from it as from a pendulum and fell on the part instead of pressing
            data = np.zeros(len(weld.data))
            data[6] = data[10] = 1.0  # relative quaternion (1, 0, 0, 0), torque scale 1
            weld.data = data
            compiled = spec.compile()
            self._worlds[key] = (compiled, mujoco.MjData(compiled))
        return self._worlds[key]

    def predict(
        self,
        model: ObjectModel,
        T_world_obj: np.ndarray,
        T_world_start: np.ndarray,
        direction: np.ndarray,
        length: float,
        speed: float,
        sample_every: float = 0.01,
        settle_s: float = 0.25,
        on_top: bool = False,
        descend: float = 0.03,
    ) -> PushPrediction:
        """Settle the part at its estimated pose, move the fingertips (TCP pose `T_world_start`, fingers
        down) `length` m along `direction` at `speed`, let the part come to rest; the part's poses. With
        `on_top` the fingertips come down onto the part from `descend` m above its top (a push from the
        top: they press and drag it by friction)."""
        world, data = self._world(model)
        mujoco.mj_resetData(world, data)
        data.qpos[:3] = T_world_obj[:3, 3]
        mujoco.mju_mat2Quat(data.qpos[3:7], np.ascontiguousarray(T_world_obj[:3, :3]).ravel())
        # which mocap body moves the fingertips; where the welded fingertips' free joint is
        hand = int(world.body_mocapid[world.body(DRAG_TARGET if on_top else FINGERS).id])
        qpos = int(world.jnt_qposadr[world.body(DRAGGER).jntadr[0]])
        qvel = int(world.jnt_dofadr[world.body(DRAGGER).jntadr[0]])
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T_world_start[:3, :3]).ravel())
        data.mocap_quat[hand] = quat
        # the fingers wait above until the part has settled where the estimate puts it
        data.mocap_pos[hand] = T_world_start[:3, 3] + [0.0, 0.0, 0.2]
        if on_top:
            data.qpos[qpos : qpos + 3], data.qpos[qpos + 3 : qpos + 7] = data.mocap_pos[hand], quat
        _run(world, data, settle_s)
        rests_alone = poses_near(_pose(data), T_world_obj, REST_SHIFT, REST_TURN_DEG)
        if on_top:  # straight down onto the part's top
            down = max(int(np.ceil(descend / (speed * world.opt.timestep))), 1)
            data.qpos[qpos : qpos + 3] = T_world_start[:3, 3] + [0.0, 0.0, descend]
            data.qvel[qvel : qvel + 6] = 0.0
            for k in range(down + 1):
                data.mocap_pos[hand] = T_world_start[:3, 3] + [0.0, 0.0, descend * (1 - k / down)]
                mujoco.mj_step(world, data)
        else:
            data.mocap_pos[hand] = T_world_start[:3, 3]
            mujoco.mj_forward(world, data)
        path = [_pose(data)]
        steps = max(int(np.ceil(length / (speed * world.opt.timestep))), 1)
        per_sample = max(round(sample_every / (speed * world.opt.timestep)), 1)
        for k in range(1, steps + 1):
            data.mocap_pos[hand] = T_world_start[:3, 3] + direction * length * k / steps
            mujoco.mj_step(world, data)
            if k % per_sample == 0:
                path.append(_pose(data))
        data.mocap_pos[hand, 2] += 0.2  # the hand rises; the part comes to rest
        _run(world, data, settle_s)
        end = _pose(data)
        path.append(end)
        start = path[0][:3, 3]
        plausible = all(
            np.linalg.norm(T[:2, 3] - start[:2]) <= length + MAX_OVERSHOOT and T[2, 3] - start[2] <= MAX_RISE
            for T in path
        )
        return PushPrediction(path, end, rests_alone, plausible)


def _add_closed_fingers(body: mujoco.MjsBody, mass: float | None = None) -> None:
    """The two closed fingers side by side as one box: finger_width along the push, two thicknesses
    across, from the fingertips (tip_beyond_tcp past the TCP along the approach, +z) back to the palm."""
    hand = PANDA.hand
    geom = body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[hand.finger_width / 2, hand.finger_thickness, hand.finger_length / 2],
        pos=[0, 0, hand.tip_beyond_tcp - hand.finger_length / 2],
    )
    if mass is not None:
        geom.mass = mass


def translated(T_world_obj: np.ndarray, direction: np.ndarray, travel: float, step: float) -> PushPrediction:
    """The prediction of a part that slides with the hand (where the simulation says nothing)."""
    path = []
    for s in np.append(np.arange(0.0, travel, step), travel):
        T = T_world_obj.copy()
        T[:3, 3] += direction * s
        path.append(T)
    return PushPrediction(path, path[-1])


def _run(world: mujoco.MjModel, data: mujoco.MjData, seconds: float) -> None:
    for _ in range(int(seconds / world.opt.timestep)):
        mujoco.mj_step(world, data)


def _pose(data: mujoco.MjData) -> np.ndarray:
    T = np.eye(4)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, data.qpos[3:7])
    T[:3, :3] = mat.reshape(3, 3)
    T[:3, 3] = data.qpos[:3]
    return T
