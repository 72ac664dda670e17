"""Grasping: plan a grasp from an estimated pose, solve IK, execute it with a gripper, name the outcome."""

from binpick.tasks.grasping.attempt import AttemptReport, PickAttempt
from binpick.tasks.grasping.controller import ControllerConfig, PickController
from binpick.tasks.grasping.gripper import Gripper, ParallelJaw
from binpick.tasks.grasping.ik import ArmIK
from binpick.tasks.grasping.outcome import Outcome, Reason
from binpick.tasks.grasping.planner import Grasp, GraspCandidates, GraspPlanner, PlannerConfig, PlanResult
from binpick.tasks.grasping.policy import highest_first

__all__ = [
    "ArmIK",
    "AttemptReport",
    "ControllerConfig",
    "Grasp",
    "GraspCandidates",
    "GraspPlanner",
    "Gripper",
    "Outcome",
    "ParallelJaw",
    "PickAttempt",
    "PickController",
    "PlanResult",
    "PlannerConfig",
    "Reason",
    "highest_first",
]
