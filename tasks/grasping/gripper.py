"""The gripper interface the controller drives, and the Panda's parallel jaw that implements it.

A gripper turns an opening into an actuator command, says how far it is open, which objects it
touches and whether it holds one; `update` runs after every control tick (the suction cup checks its
vacuum's limits there). `SuctionCup` is the suction tool of `SceneConfig(gripper="suction")`.
"""

from __future__ import annotations

from typing import Protocol

import mujoco
import numpy as np

from binpick.sim.panda import PANDA, SUCTION, SuctionCupSpec, tool_cup
from binpick.sim.scene import BinScene


class Gripper(Protocol):
    """What the pick controller needs from an end effector."""

    name: str
    open_command: float
    closed_command: float
    bodies: set[int]  # the gripping bodies (fingers, cup): their contact with the bin is a collision

    def command(self, opening: float) -> float:
        """The actuator control for an opening (metres)."""
        ...

    def gap(self) -> float:
        """How far open the gripper is now (metres)."""
        ...

    def contacts(self) -> dict[int, set[int]]:
        """For each gripping body (finger, cup), the instance ids it touches."""
        ...

    def holds(self, instance_id: int) -> bool:
        """Whether the gripper holds this instance (every gripping body touches it)."""
        ...

    def update(self) -> None:
        """After each control tick (a no-op for the parallel jaw)."""
        ...


class ParallelJaw:
    """The Franka hand: two fingers on one position actuator, linear in the opening."""

    name = "parallel"
    open_command = PANDA.gripper_open
    closed_command = PANDA.gripper_closed

    def __init__(self, scene: BinScene) -> None:
        model = scene.model
        self.scene = scene
        self.bodies = {model.body(n).id for n in PANDA.finger_bodies}
        self._finger_qpos = [int(model.jnt_qposadr[model.joint(n).id]) for n in PANDA.finger_joints]

    def command(self, opening: float) -> float:
        return PANDA.gripper_command(opening)

    def gap(self) -> float:
        return float(sum(self.scene.data.qpos[a] for a in self._finger_qpos))

    def contacts(self) -> dict[int, set[int]]:
        data, model = self.scene.data, self.scene.model
        touched: dict[int, set[int]] = {b: set() for b in self.bodies}
        for contact in data.contact[: data.ncon]:
            b1, b2 = model.geom_bodyid[contact.geom1], model.geom_bodyid[contact.geom2]
            for finger in (b1, b2):
                if finger in touched:
                    instance = int(self.scene.geom_instance[contact.geom2 if finger == b1 else contact.geom1])
                    if instance:
                        touched[finger].add(instance)
        return touched

    def holds(self, instance_id: int) -> bool:
        """Both fingers touch the instance."""
        return all(instance_id in touched for touched in self.contacts().values())

    def update(self) -> None:
        pass


WELD_TORQUE_ROWS_SCALE = 2.0


class SuctionCup:
    """The suction tool: a cup whose vacuum is a weld to the part, engaged only when the seal model
    (`tasks.grasping.suction_grasps.seals`, on the part's true surface where the lip actually is) says the lip seals,
    and released when the force or moment the weld carries exceeds what the vacuum holds
    (`SUCTION.vacuum_force`; the shear the lip's friction resists and the moment it tips at, both from
    the pull left after the load's own): the part is then `dropped`."""

    name = "suction"
    open_command = PANDA.gripper_closed  # the finger joints stay closed; they carry no geometry
    closed_command = PANDA.gripper_closed

    def __init__(self, scene: BinScene, cup: SuctionCupSpec = SUCTION) -> None:
        from binpick.sim.builder import SUCTION_CUP_BODY, SUCTION_LIP_GEOM, SUCTION_WELD_PREFIX

        self.cup = cup

        model = scene.model
        self.scene = scene
        self._cup = model.body(SUCTION_CUP_BODY).id
        self.bodies = {self._cup}
        self._lip = model.geom(SUCTION_LIP_GEOM).id
        self._lip_collision = (int(model.geom_contype[self._lip]), int(model.geom_conaffinity[self._lip]))
        self._tcp = model.site(PANDA.tcp_site).id
        self._welds = {
            i.instance_id: model.equality(
                SUCTION_WELD_PREFIX + model.body(scene.body_id(i.instance_id)).name
            ).id
            for i in scene.instances
        }
        self._raycasters: dict[str, object] = {}
        self.engaged: int | None = None  # the instance the vacuum holds
        self.dropped: str = ""  # why the vacuum let go, when it did
        self.lowest_margin = float("inf")  # the smallest hold margin since the vacuum engaged

    def command(self, opening: float) -> float:
        return self.closed_command

    def gap(self) -> float:
        return 0.0

    def contacts(self) -> dict[int, set[int]]:
        data, model = self.scene.data, self.scene.model
        touched: set[int] = set()
        for contact in data.contact[: data.ncon]:
            b1, b2 = model.geom_bodyid[contact.geom1], model.geom_bodyid[contact.geom2]
            if self._cup in (b1, b2):
                instance = int(self.scene.geom_instance[contact.geom2 if b1 == self._cup else contact.geom1])
                if instance:
                    touched.add(instance)
        return {self._cup: touched}

    def touching(self) -> set[int]:
        """The instances the lip touches now."""
        return self.contacts()[self._cup]

    def holds(self, instance_id: int) -> bool:
        return self.engaged == instance_id

    def seal(self, instance_id: int):
        """The seal the lip makes on this instance where the TCP is now (the part's true surface)."""
        from binpick.tasks.grasping.suction_grasps import raycaster, seals

        model = self.scene.object_models[instance_id - 1]
        if model.name not in self._raycasters:
            self._raycasters[model.name] = raycaster(model.vertices, model.faces)
        T_obj_world = np.linalg.inv(self.scene.object_pose(instance_id))
        data = self.scene.data
        tcp, approach = data.site_xpos[self._tcp], data.site_xmat[self._tcp].reshape(3, 3)[:, 2]
        point = T_obj_world[:3, :3] @ tcp + T_obj_world[:3, 3]
        return seals(
            self._raycasters[model.name], point[None], (T_obj_world[:3, :3] @ approach)[None], self.cup
        )[0]

    def engage(self, instance_id: int) -> None:
        """Switch the vacuum on: weld the part to the cup in their relative pose of this instant."""
        model, data = self.scene.model, self.scene.data
        weld = self._welds[instance_id]
        T_world_cup = np.eye(4)
        T_world_cup[:3, :3] = data.xmat[self._cup].reshape(3, 3)
        T_world_cup[:3, 3] = data.xpos[self._cup]
        T_cup_obj = np.linalg.inv(T_world_cup) @ self.scene.object_pose(instance_id)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T_cup_obj[:3, :3]).ravel())
        # The weld point is the lip's centre (in the part's frame), so that the weld's force acts there
        # and its torque is the moment about the lip (what tears a seal).
        T_obj_world = np.linalg.inv(self.scene.object_pose(instance_id))
        lip = data.site_xpos[self._tcp]
        model.eq_data[weld, :3] = T_obj_world[:3, :3] @ lip + T_obj_world[:3, 3]  # on the part
        model.eq_data[weld, 3:6] = T_world_cup[:3, :3].T @ (lip - T_world_cup[:3, 3])  # on the cup
        model.eq_data[weld, 6:10] = quat
        model.eq_data[weld, 10] = 1.0
        data.eq_active[weld] = 1
        # Sealed, the lip is part of the part: its contact would push against the weld that pulls (the two
        # fighting inflate the load the vacuum sees); it collides again once released.
        model.geom_contype[self._lip] = model.geom_conaffinity[self._lip] = 0
        self.engaged, self.dropped = instance_id, ""
        self.lowest_margin = float("inf")

    def release(self) -> None:
        for weld in self._welds.values():
            self.scene.data.eq_active[weld] = 0
        self.scene.model.geom_contype[self._lip], self.scene.model.geom_conaffinity[self._lip] = (
            self._lip_collision
        )
        self.engaged = None

    def load(self) -> tuple[float, float, float]:
        """(pull along the cup's axis, shear, moment) the weld carries now: N, N, N m. The pull is the
        tension only (the weld's force along the approach away from the part; a push is the lip pressing
        on the part, which no vacuum has to hold)."""
        data = self.scene.data
        weld = self._welds[self.engaged]
        rows = np.nonzero(
            (data.efc_type[: data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
            & (data.efc_id[: data.nefc] == weld)
        )[0]
        if len(rows) < 6:
            return 0.0, 0.0, 0.0
        force = data.efc_force[rows[:3]]
        # A weld's rotational rows act through half the body's angular velocity (the quaternion error's
        # Jacobian), so their forces are twice the torque they apply: measured on a 0.5 kg box hanging
        # 20 and 50 mm off the weld, 0.195 and 0.488 against m g x lever = 0.098 and 0.245 N m.
        moment = data.efc_force[rows[3:6]] / WELD_TORQUE_ROWS_SCALE
        axis = data.xmat[self._cup].reshape(3, 3)[:, 2]
        pull = float(max(force @ axis, 0.0))
        shear = float(np.linalg.norm(force - (force @ axis) * axis))
        return pull, shear, float(np.linalg.norm(moment))

    def update(self) -> None:
        """Let go when the load exceeds what the vacuum holds: `tasks.grasping.suction_grasps.hold_margin` below 1, the
        planner's own model of a hold (pull, shear against the lip's friction, moment about the lip).
        `lowest_margin` keeps the smallest margin since the vacuum engaged."""
        from binpick.tasks.grasping.suction_grasps import CupLoad, hold_margin

        if self.engaged is None:
            return
        load = CupLoad(*self.load())
        margin, binding = hold_margin(load, self.cup)
        self.lowest_margin = min(self.lowest_margin, margin)
        if margin < 1.0:
            value = getattr(load, binding)
            limit = value * margin
            unit = "N m" if binding == "moment" else "N"
            self.dropped = (
                f"the {binding} on the cup ({value:.2f} {unit}) exceeded what the vacuum holds with this "
                f"load ({limit:.2f} {unit})"
            )
            self.release()


def make_gripper(scene: BinScene, tool: str | None = None) -> Gripper:
    """The gripper the scene was built with (`tool`: one of a tool changer's, "parallel" or "suction";
    default the scene's gripper, or the one a tool changer mounts first)."""
    from binpick.sim.config import gripper_tools

    tool = tool or gripper_tools(scene.config.gripper)[0]
    cup = tool_cup(tool)
    return SuctionCup(scene, cup) if cup is not None else ParallelJaw(scene)
