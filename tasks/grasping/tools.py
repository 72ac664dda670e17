"""The tools of a cell: one per end effector it can mount, each with its gripper, IK and planner, and
which one is on the flange. A one-tool cell (`gripper="parallel"` or `"suction"`) never changes; an
ambidextrous one (`"parallel+suction"`, Dex-Net 4.0's idea with a tool changer instead of a second arm)
or one with several cups (`"suction+suction10"`: a 22 and a 10 mm cup) plans with the mounted tool
first and changes tools when only another one reaches a part; each change costs TOOL_CHANGE_TIME of
the cycle, a cup change CUP_CHANGE_TIME (the rack is beside the cell: that motion is not simulated, its
time counts in picks per hour)."""

from __future__ import annotations

from dataclasses import dataclass

from binpick.objects.model import ObjectModel
from binpick.sim.config import gripper_tools
from binpick.sim.panda import PANDA, tool_cup
from binpick.sim.scene import BinScene
from binpick.sim.tools import ToolChanger
from binpick.tasks.grasping.controller import PickController
from binpick.tasks.grasping.gripper import Gripper, make_gripper
from binpick.tasks.grasping.ik import ArmIK
from binpick.tasks.grasping.planner import GraspPlanner, PlannerConfig
from binpick.tasks.grasping.planning_scene import PlanningScene
from binpick.tasks.grasping.suction_planner import SuctionPlanner

# s to go to the rack, swap the tool and come back: a pneumatic tool changer's lock is ~1 s; the
# moves to a rack beside the cell and back about 3 s at the Panda's speeds.
TOOL_CHANGE_TIME = 4.0
CUP_CHANGE_TIME = 2.0  # s from one suction cup to another on the same shaft (a quick-change cup)


@dataclass
class Tool:
    """One end effector of the cell."""

    name: str  # "parallel", "suction" (the 22 mm cup) or "suction10" ... (sim.panda.CUP_DIAMETERS_MM)
    gripper: Gripper
    ik: ArmIK
    planner: GraspPlanner | SuctionPlanner


class ToolRack:
    """The cell's tools, and the one mounted (the first of `sim.config.gripper_tools` at the start).

    Args:
        scene: the physics scene (each tool's gripper acts in it; the tool changer swaps geometry there).
        planning: the robot's planning scene, which every tool's planner queries.
        config: the planners' settings.
    """

    def __init__(self, scene: BinScene, planning: PlanningScene, config: PlannerConfig) -> None:
        names = gripper_tools(scene.config.gripper)
        self.planning = planning
        self.tools: dict[str, Tool] = {}
        for name in names:  # grippers first: they read the model as built, every tool's geometry on
            ik = ArmIK(PANDA.ready, gripper=name)
            cup = tool_cup(name)
            planner = (
                SuctionPlanner(planning, ik, config, cup=cup, tool=name)
                if cup is not None
                else GraspPlanner(planning, ik, config)
            )
            self.tools[name] = Tool(name, make_gripper(scene, name), ik, planner)
        self._changer = ToolChanger(scene.model) if len(names) > 1 else None
        self.mounted = names[0]
        if self._changer is not None:
            self._changer.mount(self.mounted)

    @property
    def names(self) -> list[str]:
        return list(self.tools)

    @property
    def current(self) -> Tool:
        return self.tools[self.mounted]

    def holds(self, model: ObjectModel) -> bool:
        """Whether some tool of the cell has a grasp on this model, wherever it lies."""
        return any(tool.planner.holds(model) for tool in self.tools.values())

    def order(self) -> list[Tool]:
        """The tools to plan with, the mounted one first."""
        return [self.current] + [tool for name, tool in self.tools.items() if name != self.mounted]

    def mount(self, name: str, controller: PickController) -> float:
        """Mount tool `name` and hand the controller its gripper and IK: the seconds it took (0 when
        it was on already)."""
        if name == self.mounted:
            return 0.0
        if self._changer is None:
            raise ValueError(f"this cell has only the {self.mounted} tool; it cannot mount '{name}'")
        cups = tool_cup(name) is not None and tool_cup(self.mounted) is not None
        self._changer.mount(name)
        self.mounted = name
        tool = self.current
        controller.use(tool.gripper, tool.ik)
        return CUP_CHANGE_TIME if cups else TOOL_CHANGE_TIME
