"""One pick attempt end to end: capture, estimate, measure the pose error, plan, execute."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from perception.estimator import PoseEstimator
from perception.metrics import ErrorContext, pose_errors
from perception.runner import estimate_target, uses_ground_truth
from perception.types import Target
from sim.observation import Capture
from sim.scene import BinScene
from tasks.grasping.controller import PickController
from tasks.grasping.limits import DEFAULT_ATTEMPT_TIMEOUT, AttemptTimeout, phase
from tasks.grasping.outcome import Outcome, Reason
from tasks.grasping.planner import GraspPlanner


@dataclass
class AttemptReport:
    """Everything measured about one attempt (the Gymnasium `info` and campaign rows come from here)."""

    instance_id: int
    object_name: str
    estimator: str
    reason: Reason
    detail: str = ""
    estimator_runtime: float = 0.0
    pose_errors: dict[str, float | bool] = field(default_factory=dict)
    grasp: dict | None = None
    timings: dict[str, float] = field(default_factory=dict)
    lift_height: float = 0.0
    wall_time: float = 0.0
    T_cam_obj_est: np.ndarray | None = None
    uses_ground_truth: bool = False  # the estimator was given the true pose (an oracle)

    @property
    def is_success(self) -> bool:
        return self.reason.is_success

    def as_info(self) -> dict:
        return {
            "is_success": self.is_success,
            "reason": str(self.reason),
            "detail": self.detail,
            "instance_id": self.instance_id,
            "object": self.object_name,
            "estimator": self.estimator,
            "uses_ground_truth": self.uses_ground_truth,
            "estimator_runtime": self.estimator_runtime,
            "pose_errors": dict(self.pose_errors),
            "grasp": self.grasp,
            "timings": dict(self.timings),
            "lift_height": self.lift_height,
            "wall_time": self.wall_time,
        }


class PickAttempt:
    """Runs attempts on one scene with one estimator; the planner only ever sees the estimate.
    Estimation and planning each get `timeout` seconds (0: no limit); past it the attempt ends as
    `timeout`, naming the phase."""

    def __init__(
        self,
        scene: BinScene,
        estimator: PoseEstimator,
        planner: GraspPlanner,
        controller: PickController,
        timeout: float = DEFAULT_ATTEMPT_TIMEOUT,
    ) -> None:
        self.timeout = float(timeout)
        self.scene = scene
        self.estimator = estimator
        self.planner = planner
        self.controller = controller
        self._contexts: dict[str, ErrorContext] = {}

    def _context(self, instance_id: int) -> ErrorContext:
        model = self.scene.object_models[instance_id - 1]
        if model.name not in self._contexts:
            self._contexts[model.name] = ErrorContext.for_model(model)
        return self._contexts[model.name]

    def run(self, instance_id: int, obs: Capture) -> AttemptReport:
        start = time.perf_counter()
        model = self.scene.object_models[instance_id - 1]
        T_cam_world = np.linalg.inv(obs.T_world_cam)
        T_cam_obj_true = T_cam_world @ self.scene.object_pose(instance_id)
        uses_truth = uses_ground_truth(self.estimator)
        # estimate_target hands the true pose to oracles only
        target = Target(instance_id, obs.mask == instance_id, model, T_cam_obj_true=T_cam_obj_true)
        try:
            with phase("estimate", self.timeout):
                estimate, elapsed, why = estimate_target(self.estimator, obs, target)
        except AttemptTimeout as timeout:
            return AttemptReport(
                instance_id,
                model.name,
                self.estimator.name,
                Reason.TIMEOUT,
                str(timeout),
                estimator_runtime=time.perf_counter() - start,
                uses_ground_truth=uses_truth,
                wall_time=time.perf_counter() - start,
            )
        report = AttemptReport(
            instance_id,
            model.name,
            self.estimator.name,
            Reason.NO_ESTIMATE,
            why or "",
            estimator_runtime=elapsed,
            uses_ground_truth=uses_truth,
        )
        if estimate is None:
            report.wall_time = time.perf_counter() - start
            return report
        report.estimator_runtime = float(estimate.runtime)
        report.T_cam_obj_est = estimate.T_cam_obj
        errors = pose_errors(estimate.T_cam_obj, T_cam_obj_true, self._context(instance_id), obs.K, obs.depth)
        report.pose_errors = errors.as_dict()
        T_world_obj_est = obs.T_world_cam @ estimate.T_cam_obj
        try:
            with phase("plan", self.timeout):
                plan = self.planner.plan(
                    T_world_obj_est, model, instance_id, observation=obs.observation, target_mask=target.mask
                )
        except AttemptTimeout as timeout:
            report.reason, report.detail = Reason.TIMEOUT, str(timeout)
            report.wall_time = time.perf_counter() - start
            return report
        if plan.grasp is None:
            report.reason, report.detail = Reason.NO_REACHABLE_GRASP, plan.detail
            report.wall_time = time.perf_counter() - start
            return report
        grasp = plan.grasp
        report.grasp = grasp.as_dict()
        with phase("execute", 0):  # simulated: bounded by the controller's phase time limits
            outcome: Outcome = self.controller.execute(grasp, instance_id)
        report.reason, report.detail = outcome.reason, outcome.detail
        report.timings, report.lift_height = outcome.timings, outcome.lift_height
        if outcome.success:
            self.scene.remove_object(instance_id)
        self.controller.go_home()
        report.wall_time = time.perf_counter() - start
        return report
