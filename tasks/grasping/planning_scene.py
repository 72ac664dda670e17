"""The robot's own world model for planning, kept apart from the physics (as MoveIt's planning scene is
from a real cell): a MuJoCo model of its own built from the workcell (table, bin, the arm's links), the
planner's collision proxy of the tool, and the catalogue's CAD models, each a mocap body of its collision
parts parked out of the way until a planner puts the *identified* model at the *estimated* pose.

Every planner (jaw, suction, push, the arm check) queries only this scene; what the camera sees is the
`sensed` obstacle model (`tasks.grasping.sensed`) beside it. Nothing here reads the simulation: its
state is where the robot believes things are. The `privileged` mode adds one body per object in the bin
(`known`), filled from the true poses by `tasks.grasping.privileged` alone, a ground-truth upper bound
that every report marks."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from binpick.objects.model import ObjectModel
from binpick.sim import assets
from binpick.sim.builder import (
    OBJECT_COLLISION_GROUP,
    STATIC_GEOMS,
    TABLE_CENTER_X,
    TABLE_SIZE,
    add_bin,
    add_collision_mesh_assets,
)
from binpick.sim.config import BinConfig, SceneConfig
from binpick.sim.panda import PANDA, hand_boxes

PARKED = np.array([0.0, 0.0, -10.0])  # where a body the robot does not believe in waits
PROXY_GROUP = 5


def add_tool_proxy(spec: mujoco.MjSpec) -> None:
    """A mocap body with box geoms of the open hand (and its approach sweep), named by
    `PANDA.proxy_geoms`: the planners resize them per query (finger opening, pre-grasp distance, the
    suction tool's lip, shaft and hand)."""
    body = spec.worldbody.add_body(name=PANDA.proxy_body, mocap=True, pos=PARKED.tolist())
    for name, (lo, hi) in zip(
        PANDA.proxy_geoms, hand_boxes(PANDA.hand, sweep=PANDA.pregrasp_distance), strict=True
    ):
        body.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=((np.asarray(hi) - lo) / 2).tolist(),
            pos=((np.asarray(lo) + hi) / 2).tolist(),
            contype=0,
            conaffinity=0,
            group=PROXY_GROUP,
            rgba=[1, 0, 0, 0.3],
        )


def _mat_quat(rotation: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, dtype=float).ravel())
    return quat


class PlanningScene:
    """The workcell, the tool's proxy and the catalogue's models, for distance queries only.

    Args:
        workcell: the cell's layout (its bin and timestep; objects and cameras are not read).
        catalogue: the models a detection may be identified as (more are added when first placed).
        known: privileged mode only: one body per object in the bin, in instance order (ground truth,
            placed by `tasks.grasping.privileged.sync_ground_truth`).
    """

    def __init__(
        self, workcell: SceneConfig, catalogue: Sequence[ObjectModel] = (), known: Sequence[ObjectModel] = ()
    ) -> None:
        self.bin: BinConfig = workcell.bin
        self.timestep = float(workcell.timestep)
        self.known_models: list[ObjectModel] = list(known)
        self._catalogue: dict[str, ObjectModel] = {}
        for model in catalogue:
            self._catalogue.setdefault(model.name, model)
        self._target: str | None = None  # the catalogue model placed at an estimate
        self._fromto = np.zeros(6)  # mj_geomDistance's output segment (unused), allocated once
        self._compile()

    @property
    def ground_truth(self) -> bool:
        """Whether this scene holds the bin's true objects (the privileged mode's)."""
        return bool(self.known_models)

    # ---- the model ------------------------------------------------------------------------------
    def _compile(self) -> None:
        """(Re)build the MuJoCo model: the workcell and proxy first, so their ids never change."""
        spec = mujoco.MjSpec.from_file(str(assets.panda_mjcf()))
        spec.modelname = "planning_scene"
        for light in list(spec.lights):
            spec.delete(light)
        spec.worldbody.add_geom(
            name="table",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(TABLE_SIZE),
            pos=[TABLE_CENTER_X, 0, -TABLE_SIZE[2]],
        )
        add_bin(spec.worldbody, self.bin)
        add_tool_proxy(spec)
        meshes: dict[str, list[str]] = {}

        def add_body(name: str, model: ObjectModel) -> None:
            if model.name not in meshes:
                meshes[model.name] = add_collision_mesh_assets(spec, model, f"mesh{len(meshes)}")
            body = spec.worldbody.add_body(name=name, mocap=True, pos=PARKED.tolist())
            for k, part in enumerate(meshes[model.name]):
                body.add_geom(
                    name=f"{name}_part{k}",
                    type=mujoco.mjtGeom.mjGEOM_MESH,
                    meshname=part,
                    contype=0,
                    conaffinity=0,
                    group=OBJECT_COLLISION_GROUP,
                )

        for index, model in enumerate(self.known_models):
            add_body(f"known{index}", model)
        names = list(self._catalogue)
        for index, name in enumerate(names):
            add_body(f"catalogue{index}", self._catalogue[name])
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.static_geoms = [m.geom(n).id for n in STATIC_GEOMS]
        self.workcell = frozenset(self.static_geoms)
        self.support_geoms = {m.geom(n).id for n in ("table", "bin_floor")}
        self.bin_geoms = [g for g in self.static_geoms if m.geom(g).name != "table"]
        self.proxy_geoms = [m.geom(name).id for name in PANDA.proxy_geoms]
        self._mocap = int(m.body_mocapid[m.body(PANDA.proxy_body).id])
        # The arm's links beyond the shoulder, checked against the bin (the hand is the proxy's).
        arm = {m.body(name).id for name in PANDA.arm_bodies[2 : PANDA.arm_dof]}
        self.arm_geoms = [
            g
            for g in range(m.ngeom)
            if m.geom_bodyid[g] in arm and (m.geom_contype[g] or m.geom_conaffinity[g])
        ]
        self._bodies = {f"known{i}": m.body(f"known{i}").id for i in range(len(self.known_models))}
        self._bodies.update({name: m.body(f"catalogue{i}").id for i, name in enumerate(names)})
        self._geoms = {
            key: [int(g) for g in np.nonzero(m.geom_bodyid == body)[0]] for key, body in self._bodies.items()
        }
        self._placed: dict[str, bool] = dict.fromkeys(self._bodies, False)
        self.data.qpos[: PANDA.arm_dof] = PANDA.ready
        mujoco.mj_kinematics(m, self.data)
        floor = m.geom("bin_floor").id
        self.floor_z = float(self.data.geom_xpos[floor][2] + m.geom_size[floor][2])
        self._target = None

    def _place(self, key: str, T_world: np.ndarray | None) -> None:
        mocap = int(self.model.body_mocapid[self._bodies[key]])
        if T_world is None:
            self.data.mocap_pos[mocap] = PARKED
            self.data.mocap_quat[mocap] = [1.0, 0.0, 0.0, 0.0]
        else:
            self.data.mocap_pos[mocap] = T_world[:3, 3]
            self.data.mocap_quat[mocap] = _mat_quat(T_world[:3, :3])
        self._placed[key] = T_world is not None

    # ---- what the robot believes ----------------------------------------------------------------
    def place_target(self, model: ObjectModel, T_world_obj: np.ndarray) -> list[int]:
        """Put the identified model's collision parts at its estimated pose (the one target the robot
        plans for: the last one placed is parked); returns their geoms."""
        if model.name not in self._catalogue or self._catalogue[model.name].mesh_hash != model.mesh_hash:
            self._catalogue[model.name] = model
            self._compile()
        if self._target is not None and self._target != model.name:
            self._place(self._target, None)
        self._place(model.name, T_world_obj)
        self._target = model.name
        mujoco.mj_kinematics(self.model, self.data)
        return list(self._geoms[model.name])

    def place_known(self, poses: Sequence[np.ndarray | None]) -> None:
        """Privileged mode: each known object's pose (None: not there), in instance order."""
        if len(poses) != len(self.known_models):
            raise ValueError(f"{len(poses)} poses for {len(self.known_models)} known objects")
        for index, pose in enumerate(poses):
            self._place(f"known{index}", None if pose is None else np.asarray(pose))
        mujoco.mj_kinematics(self.model, self.data)

    def known_near(self, point: np.ndarray, reach: float) -> list[int]:
        """Geoms of the known objects (privileged mode) whose centre is within their radius plus `reach`
        of `point`."""
        geoms: list[int] = []
        for index, model in enumerate(self.known_models):
            key = f"known{index}"
            if not self._placed[key]:
                continue
            centre = self.data.xpos[self._bodies[key]]
            if np.linalg.norm(centre - point) <= model.diameter / 2 + reach:
                geoms += self._geoms[key]
        return geoms

    def obstacles(self, near: np.ndarray, reach: float) -> list[int]:
        """What a tool is checked against here: the workcell's geoms, and the known objects (privileged
        mode only: ground truth) whose centre is within their radius plus `reach` of `near`."""
        return [*self.static_geoms, *self.known_near(near, reach)]

    # ---- queries --------------------------------------------------------------------------------
    def set_proxy_boxes(self, geoms: Sequence[int], boxes: Sequence[tuple[np.ndarray, np.ndarray]]) -> None:
        """Resize proxy box geoms to axis-aligned boxes (lo, hi) in the TCP frame, broad phase included."""
        model = self.model
        for geom, (lo, hi) in zip(geoms, boxes, strict=True):
            half = (np.asarray(hi) - lo) / 2
            model.geom_size[geom] = half
            model.geom_pos[geom] = (np.asarray(hi) + lo) / 2
            model.geom_rbound[geom] = float(np.linalg.norm(half))  # the broad phase's sphere
            model.geom_aabb[geom] = np.concatenate([np.zeros(3), half])

    def place_proxy(self, T_world_tcp: np.ndarray) -> None:
        """Put the tool's collision proxy at this TCP pose."""
        self.data.mocap_pos[self._mocap] = T_world_tcp[:3, 3]
        self.data.mocap_quat[self._mocap] = _mat_quat(T_world_tcp[:3, :3])
        mujoco.mj_kinematics(self.model, self.data)

    def park_proxy(self) -> None:
        self.data.mocap_pos[self._mocap] = PARKED
        mujoco.mj_kinematics(self.model, self.data)

    def distance(self, geom: int, other: int, cap: float) -> float:
        """MuJoCo's signed distance between two geoms (capped at `cap`; negative: penetration)."""
        return float(mujoco.mj_geomDistance(self.model, self.data, int(geom), int(other), cap, self._fromto))

    def arm_clear(self, q_arm: np.ndarray, clearance: float) -> bool:
        """Whether the arm's links clear the bin by `clearance` at this joint configuration."""
        self.data.qpos[: PANDA.arm_dof] = q_arm[: PANDA.arm_dof]
        mujoco.mj_kinematics(self.model, self.data)
        return all(self.distance(g, s, 0.05) >= clearance for g in self.arm_geoms for s in self.bin_geoms)
