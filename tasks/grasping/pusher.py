"""A tool as a pusher: the closed jaw, or a suction cup with its vacuum off, moved sideways against the
parts (`tasks.grasping.push`, `tasks.grasping.stir`). Its proxy's clearances in the planning scene and
against what the camera sees, and where its lowest point is, for either kind of tool.

The suction tool pushes with its lip and the shaft above it (22-24 mm across, like the closed
fingertips' 22 x 24 mm), and its hand is 0.3 m above the lip, above a tote's rim: it reaches parts
along a deep tote's walls that the jaw's 0.21 m palm does not.
"""

from __future__ import annotations

import numpy as np

from binpick.sim.panda import PANDA, SUCTION
from binpick.tasks.grasping.planner import GraspPlanner
from binpick.tasks.grasping.sensed import SensedObstacles
from binpick.tasks.grasping.suction_planner import SuctionPlanner

ToolPlanner = GraspPlanner | SuctionPlanner


def below_tcp(planner: ToolPlanner) -> float:
    """m the tool's lowest point lies past its TCP along the approach (the jaw's fingertips; a cup's
    TCP is at its lip)."""
    return 0.0 if isinstance(planner, SuctionPlanner) else PANDA.hand.tip_beyond_tcp


def half_breadth(planner: ToolPlanner) -> tuple[float, float]:
    """(across, along) half extents of what meets the parts, for a push along the hand's x: the closed
    fingers (their thickness across, their width along), or the cup and shaft (round)."""
    if isinstance(planner, SuctionPlanner):
        radius = max(planner.cup.cup_radius, SUCTION.shaft_radius)
        return radius, radius
    return PANDA.hand.finger_thickness, PANDA.hand.finger_width / 2


def workcell_gap(planner: ToolPlanner, T_world_tcp: np.ndarray, obstacles: list[int]) -> float:
    """The tool proxy's clearance (capped) from the `obstacles` in the planning scene at this TCP pose,
    the jaw closed."""
    cap = planner.config.clearance_cap
    if isinstance(planner, SuctionPlanner):
        return planner.clearance(T_world_tcp, obstacles, cap)
    return planner.clearance(T_world_tcp, obstacles, cap, opening=0.0)


def sensed_gap(planner: ToolPlanner, sensed: SensedObstacles, T_world_tcp: np.ndarray) -> float:
    """The tool proxy's clearance (capped) from what the camera sees, coming down to this TCP pose."""
    if isinstance(planner, SuctionPlanner):
        return planner.sensed_clearance(sensed, T_world_tcp)
    return planner.sensed_clearance(sensed, T_world_tcp, width=0.0, opening=0.0)
