"""The gripper interface the controller drives, and the Panda's parallel jaw that implements it.

A gripper turns an opening into an actuator command, says how far it is open, and which objects it
touches. A suction tool can implement the same three things next to the parallel jaw.
"""

from __future__ import annotations

from typing import Protocol

from sim.panda import PANDA
from sim.scene import BinScene


class Gripper(Protocol):
    """What the pick controller needs from an end effector."""

    name: str
    open_command: float
    closed_command: float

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


class ParallelJaw:
    """The Franka hand: two fingers on one position actuator, linear in the opening."""

    name = "parallel"
    open_command = PANDA.gripper_open
    closed_command = PANDA.gripper_closed

    def __init__(self, scene: BinScene) -> None:
        model = scene.model
        self.scene = scene
        self._finger_bodies = {model.body(n).id for n in PANDA.finger_bodies}
        self._finger_qpos = [int(model.jnt_qposadr[model.joint(n).id]) for n in PANDA.finger_joints]

    def command(self, opening: float) -> float:
        return PANDA.gripper_command(opening)

    def gap(self) -> float:
        return float(sum(self.scene.data.qpos[a] for a in self._finger_qpos))

    def contacts(self) -> dict[int, set[int]]:
        data, model = self.scene.data, self.scene.model
        touched: dict[int, set[int]] = {b: set() for b in self._finger_bodies}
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
