"""Grasping: plan a grasp from an estimated pose, solve IK, execute it with a gripper, name the outcome."""

from tasks.grasping.attempt import AttemptReport, PickAttempt
from tasks.grasping.controller import ControllerConfig, PickController
from tasks.grasping.gripper import Gripper, ParallelJaw
from tasks.grasping.ik import ArmIK
from tasks.grasping.outcome import Outcome, Reason
from tasks.grasping.planner import Grasp, GraspCandidates, GraspPlanner, PlannerConfig, PlanResult
from tasks.grasping.policy import highest_first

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
