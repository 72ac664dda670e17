"""One pick attempt end to end: a detected segment, its pose estimate, the pose error measured against
the object the segment covers, the plan, the motion."""

from __future__ import annotations

import time
from collections.abc import Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field

import numpy as np

from binpick.objects.model import ObjectModel
from binpick.perception.estimator import PoseEstimator
from binpick.perception.fit import depth_fit
from binpick.perception.metrics import ErrorContext, pose_errors
from binpick.perception.runner import estimate_target, uses_ground_truth
from binpick.perception.segmentation.identify import colour_likeness
from binpick.perception.segmentation.types import Detection
from binpick.perception.types import PoseEstimate, Target
from binpick.sim.observation import Capture, sensor_view
from binpick.sim.scene import BinScene
from binpick.tasks.grasping.controller import PickController
from binpick.tasks.grasping.evaluation import judge
from binpick.tasks.grasping.limits import AttemptTimeout, phase
from binpick.tasks.grasping.outcome import Execution, Reason
from binpick.tasks.grasping.planner import GraspPlanner, PlanResult
from binpick.tasks.grasping.policy import FailedGrasp, PastPush
from binpick.tasks.grasping.privileged import sync_to_frame
from binpick.tasks.grasping.push import Push, PushPlanner
from binpick.tasks.grasping.stir import StirPlanner
from binpick.tasks.grasping.suction_planner import SuctionPlanner
from binpick.tasks.grasping.tools import Tool, ToolRack
from binpick.tasks.settings import DEFAULT_ATTEMPT_TIMEOUT


@dataclass
class AttemptReport:
    """Everything measured about one attempt (the Gymnasium `info` and campaign rows come from here).

    The evaluation fields (`instance_id` / `object_name`: the true object the segment covers most, 0
    and "" for a segment on no object; `identity_correct`, `mask_iou`, `pose_errors`, the judged
    `reason` and `grasp_outcome`, `lift_height`) are filled after the action (`PickAttempt._evaluate`);
    `identified` is what the segmenter said it is; `believed_picked`, `sensed_failure` and
    `vacuum_lost` are what the robot's own sensors told it, which is all it learns from."""

    estimator: str
    reason: Reason
    instance_id: int = 0
    object_name: str = ""
    detail: str = ""
    identified: str = ""
    identity_correct: bool = True
    detection_score: float = 1.0
    identity_score: float = 1.0
    # an uncertain identity's candidates, each estimated: how well its estimate fits the segment's depth
    identity_fits: dict[str, float] = field(default_factory=dict)
    mask_iou: float = 0.0  # of the segment with the true object's visible mask
    estimator_runtime: float = 0.0
    pose_errors: dict[str, float | bool] = field(default_factory=dict)
    grasp: dict | None = None
    push: dict | None = None  # the push made instead of a pick, when no grasp reached the target
    grasp_outcome: str = ""  # what the motion did (success = lifted and held), even under wrong_identity
    bin_unchanged: bool = False  # the attempt ended before the fingers closed (whatever the reason says)
    timings: dict[str, float] = field(default_factory=dict)
    lift_height: float = 0.0
    tool: str = ""  # the tool that acted ("parallel", "suction", "suction10", ...; "" before any did)
    hold_margin: float | None = None  # suction: the smallest margin the vacuum held the part by
    # the robot's belief, from its own sensors (Outcome.senses_hold): it took the part it identified
    believed_picked: bool = False
    # the hand reached the part and its sensors then said it held nothing (a grasp not worth repeating)
    sensed_failure: bool = False
    vacuum_lost: bool = False  # suction: the vacuum engaged, then let go
    wall_time: float = 0.0
    T_cam_obj_est: np.ndarray | None = None
    uses_ground_truth: bool = False  # the estimator was given the true pose (an oracle)
    detection: Detection | None = None  # the detection acted on (the target, or the one picked instead)
    # detections planned for and left: no grasp reached them (see PickAttempt.run); their rows' entries
    passed_over: list[dict] = field(default_factory=list)
    passed_over_detections: list[Detection] = field(default_factory=list)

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
            "identified": self.identified,
            "identity_correct": self.identity_correct,
            "detection_score": self.detection_score,
            "identity_score": self.identity_score,
            **({"identity_fits": dict(self.identity_fits)} if self.identity_fits else {}),
            "mask_iou": self.mask_iou,
            "estimator": self.estimator,
            "uses_ground_truth": self.uses_ground_truth,
            "estimator_runtime": self.estimator_runtime,
            "pose_errors": dict(self.pose_errors),
            "grasp": self.grasp,
            "push": self.push,
            "grasp_outcome": self.grasp_outcome,
            "bin_unchanged": self.bin_unchanged,
            "timings": dict(self.timings),
            "lift_height": self.lift_height,
            **({"tool": self.tool} if self.tool else {}),
            **({} if self.hold_margin is None else {"hold_margin": self.hold_margin}),
            "believed_picked": self.believed_picked,
            "sensed_failure": self.sensed_failure,
            "wall_time": self.wall_time,
            "passed_over": [dict(entry) for entry in self.passed_over],
        }


# A part whose top is covered beyond this (SensedObstacles.covered: another part lies on it) is picked
# only when no other detection a grasp reaches is free: lifted, it brings the other along (validation
# tote bins: a flat box under a carton dropped three times in a row from the cup). 10 % let parts with a
# neighbour leaning on an edge through: a dense tray bin of example parts (seed 9400, three cups) dropped
# t_blocks and a hex spacer 6 times with 3-7 % covered, the neighbour's weight tipping the cup, and
# none at up to 2 %; on seed 7100's (2 bins each: tray + three cups, tote + four tools) 2 % gave 4 drops
# in 110 suction actions where 10 % gave 7 in 109, and 60 picks against 59.
COVER_LIMIT = 0.02


# A detection whose identity is uncertain (a runner-up scored within IDENTITY_MARGIN of it by
# `perception.segmentation.identify`) is estimated as each such candidate too, at most
# IDENTITY_CANDIDATES of them, and is taken for the one whose estimate fits the segment's depth best
# (`perception.fit.depth_fit`), by more than IDENTITY_FIT_MARGIN: plain parts of one colour differ only
# in shape. Tuned on 2 tray bins of 12 grey example parts (seeds 41001-41002, learned segmenter): the
# true identity was within 0.2 of the chosen one's score in 7 of the 9 wrong ones, and the true model
# at the true pose fit 0.79-0.99 where every wrong one fit under 0.51.
IDENTITY_MARGIN = 0.25
IDENTITY_CANDIDATES = 3
IDENTITY_FIT_MARGIN = 0.1
# An identity is doubted when its own estimate fits the depth under IDENTITY_FIT_FLOOR (the true model at
# the true pose fit 0.79 or better there) and it is uncertain or weak (scored under IDENTITY_DOUBT_SCORE).
# Then the catalogue's parts that only the depth can tell from it (another mesh, and alike in colour:
# `identify.colour_likeness` at least IDENTITY_COLOUR_LIKENESS, or the segment's own colour matching them
# at least as well as the part named, `Detection.colour_scores`), runner-ups first, then the
# parts the segmenter was not offered (the robot's belief of what is left can be wrong), at most
# IDENTITY_DOUBT_CANDIDATES, are estimated, and the best fit is believed as above if it fits at least
# IDENTITY_FIT_FLOOR itself. On 2 tray bins of 20 grey example parts (seed 41300, oracle, learned
# segmenter) the wrong names scored -2.1 to 0.68, most with no runner-up near: segments of touching plain
# parts that took in a neighbour's pixels look larger than the right part can. Right names of groceries
# score from 0.35 (the README headline's bins), so colour, not the score, keeps them from doubt: a poor
# estimate of the right can is no reason to believe a can of another label whose estimate fit.
IDENTITY_FIT_FLOOR = 0.6
IDENTITY_DOUBT_CANDIDATES = 4
IDENTITY_DOUBT_SCORE = 0.5
IDENTITY_COLOUR_LIKENESS = 0.9


def _clear(planned: _Planned) -> bool:
    """A grasp reaches the part and nothing the camera sees lies on it."""
    return planned.ended is None and planned.plan.grasp is not None and planned.plan.covered <= COVER_LIMIT


def _good(planned: _Planned) -> bool:
    """Clear, and the grasp holds with room for error (PlanResult.robust)."""
    return _clear(planned) and planned.plan.robust


@dataclass
class _Planned:
    """A detection estimated and planned for, before anything moves: its report so far, the estimate
    and the plan, or (`ended`) the report of an attempt that ended before a plan (timeout, no estimate);
    after a grasp, what its motion did (`execution`), judged in the evaluation."""

    detection: Detection
    report: AttemptReport
    start: float  # perf_counter when the attempt began
    T_world_obj_est: np.ndarray | None = None
    plan: PlanResult | None = None
    ended: AttemptReport | None = None
    avoid_pushes: Sequence[PastPush] = ()  # pushes that did not move this part
    avoid: Sequence[FailedGrasp] = ()  # grasps that already failed on this part
    tool: str = ""  # the tool `plan` is for
    execution: Execution | None = None

    def finish(self, reason: Reason, detail: str) -> AttemptReport:
        """The attempt's reason as the robot knows it (the evaluation may restate it)."""
        report = self.report
        report.bin_unchanged = reason.leaves_bin_unchanged
        report.reason, report.detail = reason, detail
        report.wall_time = time.perf_counter() - self.start
        return report

    def end(self, reason: Reason, detail: str) -> _Planned:
        self.ended = self.finish(reason, detail)
        return self

    def passed_over_entry(self) -> dict:
        """What a campaign row records of a detection planned for and left for another."""
        report = self.report
        if self.ended is not None:
            reason, detail = str(self.ended.reason), self.ended.detail
        elif self.plan is not None and self.plan.grasp is not None:  # reachable, but another lies on it
            reason = "covered"
            detail = f"{self.plan.covered:.0%} of its top lies under what the camera sees above it"
        else:
            reason, detail = str(Reason.NO_REACHABLE_GRASP), self.plan.detail if self.plan else ""
        return {
            "instance_id": report.instance_id,
            "object": report.object_name,
            "identified": report.identified,
            "reason": reason,
            "detail": detail,
            "pose_errors": dict(report.pose_errors),
            "estimator_runtime": report.estimator_runtime,
        }


class PickAttempt:
    """Runs attempts on one scene with one estimator; the planner only ever sees the estimate and the
    observation. The estimates and plans of one attempt (every detection it plans for, the other tools
    it plans with, the push it plans) share `timeout` seconds (0: no limit); past it the attempt ends as
    `timeout`, naming the phase it was in, and detections not planned for yet are left. The motion is
    simulated, bounded by the controller's own limits. With `pushers` (one per tool that pushes, in the
    order to try them), a target no grasp reaches is pushed into free space instead (`pushed`: not a pick;
    the next attempt sees it where it went)."""

    def __init__(
        self,
        scene: BinScene,
        estimator: PoseEstimator,
        planner: GraspPlanner,
        controller: PickController,
        timeout: float = DEFAULT_ATTEMPT_TIMEOUT,
        pushers: Sequence[PushPlanner] = (),
        rack: ToolRack | None = None,
        catalogue: Sequence[ObjectModel] = (),
    ) -> None:
        self.pushers = list(pushers)
        self.models = {model.name: model for model in catalogue}  # an uncertain identity's candidates
        self.timeout = float(timeout)
        self.scene = scene
        self.estimator = estimator
        self._planner = planner
        self.controller = controller
        self.rack = rack
        self._contexts: dict[str, ErrorContext] = {}
        self._deadline: float | None = None  # perf_counter when this attempt's time limit runs out

    def _phase(self, name: str) -> AbstractContextManager[None]:
        """Phase `name` of the attempt, limited to what is left of the attempt's time limit; raises
        AttemptTimeout at once when nothing is."""
        if self._deadline is None:
            return phase(name, 0)
        left = self._deadline - time.perf_counter()
        if left <= 0:
            raise AttemptTimeout(name, self.timeout)
        return phase(name, left, self.timeout)

    @property
    def planner(self) -> GraspPlanner | SuctionPlanner:
        """The mounted tool's planner."""
        return self.rack.current.planner if self.rack is not None else self._planner

    def _context(self, model: ObjectModel) -> ErrorContext:
        if model.name not in self._contexts:
            self._contexts[model.name] = ErrorContext.for_model(model, geometric=True)
        return self._contexts[model.name]

    def run(
        self,
        detection: Detection,
        obs: Capture,
        avoid: Sequence[FailedGrasp] = (),
        avoid_pushes: Sequence[PastPush] = (),
        alternatives: Sequence[tuple[Detection, Sequence[FailedGrasp], Sequence[PastPush]]] = (),
    ) -> AttemptReport:
        """One attempt on `detection` in the frame `obs`; `avoid` holds grasps that already failed on
        this segment and `avoid_pushes` pushes that did not move it, which are not chosen again.
        `alternatives` (other detections, each with its `avoid` and `avoid_pushes`, in the order to try
        them): when no grasp reaches `detection`, or another part lies on it (COVER_LIMIT), the first of
        them a grasp reaches and nothing covers is picked instead, as a cell plans its parts before it
        moves (a covered part is still picked when no free one has a grasp). A cell with several tools
        (`rack`) plans with the other tools when the mounted one has no such grasp, or only marginal
        ones (PlanResult.robust). When no grasp reaches any, the first of them all that a push helps is
        pushed; only then is `detection` refused. `AttemptReport.passed_over` lists the detections
        planned for and left."""
        start = time.perf_counter()
        self._deadline = start + self.timeout if self.timeout > 0 else None
        first = self._plan(detection, obs, avoid, start)
        if first.ended is not None:
            self._evaluate(first, obs)
            return first.ended
        first.avoid_pushes = avoid_pushes
        planned = [first]
        several = self.rack is not None and len(self.rack.tools) > 1
        good = _good if several else _clear  # a marginal grasp waits for the other tools'
        if not good(first):
            for other, other_avoid, other_pushes in alternatives:
                candidate = self._plan(other, obs, other_avoid, start)
                candidate.avoid_pushes = other_pushes
                planned.append(candidate)
                if good(candidate) or (candidate.ended and candidate.ended.reason == Reason.TIMEOUT):
                    break  # a pick, or the attempt's time is spent
        for tool in self.rack.order() if several and not any(good(p) for p in planned) else ():
            for candidate in planned:  # only another tool reaches any well: a tool change
                if candidate.tool != tool.name and not good(candidate):
                    self._replan(candidate, tool, obs, good)
            if any(good(p) for p in planned):
                break
        graspable = [p for p in planned if p.ended is None and p.plan.grasp is not None]
        if graspable:  # the first good one (free, robust), else the first free, else the first
            acted = next((p for p in graspable if good(p)), None) or next(
                (p for p in graspable if _clear(p)), graspable[0]
            )
            report = self._execute(acted)
        else:  # no grasp reaches any of them
            acted, report = self._push_or_refuse(
                [p for p in planned if p.ended is None], obs, len(planned) - 1
            )
        report.detection = acted.detection
        left = [p for p in planned if p is not acted]
        for candidate in planned:  # the action is over: now the ground truth, for the report only
            self._evaluate(candidate, obs)
        report.passed_over = [p.passed_over_entry() for p in left]
        report.passed_over_detections = [p.detection for p in left]
        report.wall_time = time.perf_counter() - start
        return report

    def _plan(
        self, detection: Detection, obs: Capture, avoid: Sequence[FailedGrasp], start: float
    ) -> _Planned:
        """Estimate the pose of `detection` and plan a grasp on it (nothing moves yet)."""
        model = detection.model
        report = AttemptReport(
            self.estimator.name,
            Reason.NO_ESTIMATE,
            identified=model.name,
            detection_score=float(detection.score),
            identity_score=float(detection.identity_score),
            uses_ground_truth=uses_ground_truth(self.estimator),
        )
        planned = _Planned(detection, report, start, avoid=avoid)
        tool = self._first_tool(avoid)
        planned.tool = tool.name if tool is not None else ""
        planner = tool.planner if tool is not None else self.planner
        target = Target(detection.mask, model)  # estimate_target adds the true pose for oracles only
        try:
            with self._phase("estimate"):
                estimate, elapsed, why = estimate_target(self.estimator, obs, target)
        except AttemptTimeout as timeout:
            report.estimator_runtime = time.perf_counter() - start
            return planned.end(Reason.TIMEOUT, str(timeout))
        report.estimator_runtime = elapsed
        if estimate is None:
            return planned.end(Reason.NO_ESTIMATE, why or "")
        report.estimator_runtime = float(estimate.runtime)
        try:
            estimate = self._check_identity(planned, obs, estimate)
        except AttemptTimeout as timeout:
            return planned.end(Reason.TIMEOUT, str(timeout))
        report.T_cam_obj_est = estimate.T_cam_obj
        planned.T_world_obj_est = obs.T_world_cam @ estimate.T_cam_obj
        try:
            planned.plan = self._grasp_plan(planned, planner, obs)
        except AttemptTimeout as timeout:
            return planned.end(Reason.TIMEOUT, str(timeout))
        return planned

    def _check_identity(self, planned: _Planned, obs: Capture, estimate: PoseEstimate) -> PoseEstimate:
        """Estimate an uncertain detection as its close runner-ups too (IDENTITY_MARGIN), and a doubted
        one (uncertain or weak, its estimate fitting its depth under IDENTITY_FIT_FLOOR) as the
        catalogue's parts of its colour too, and take it for the candidate whose estimate fits its depth
        best: the detection's model, identity score and runner-ups change to that candidate's (the
        robot's belief), and its estimate is returned; the fits are reported (`identity_fits`). A sure
        detection that fits is returned as it is."""
        detection, report = planned.detection, planned.report
        chosen = detection.model.name
        ranked = [name for name, _ in detection.runner_up if name in self.models and name != chosen]
        ranked += [name for name in self.models if name not in ranked and name != chosen]
        floor = detection.identity_score - IDENTITY_MARGIN
        close = [name for name, score in detection.runner_up if score >= floor and name in ranked]
        rivals = close = close[:IDENTITY_CANDIDATES]
        if not close and detection.identity_score >= IDENTITY_DOUBT_SCORE:
            return estimate  # sure: no fit needed
        view = sensor_view(obs)
        fit = depth_fit(view, detection.mask, detection.model, estimate.T_cam_obj)
        if fit.score < IDENTITY_FIT_FLOOR:
            alike = [
                n for n in ranked if n not in close and self._told_apart_by_shape(detection, self.models[n])
            ]
            rivals = (close + alike)[: max(len(close), IDENTITY_DOUBT_CANDIDATES)]
        if not rivals:
            return estimate
        candidates = {chosen: (fit, estimate)}
        for name in rivals:
            with self._phase("estimate"):
                other, _, _ = estimate_target(self.estimator, obs, Target(detection.mask, self.models[name]))
            if other is not None:
                fit = depth_fit(view, detection.mask, self.models[name], other.T_cam_obj)
                candidates[name] = (fit, other)
                report.estimator_runtime += float(other.runtime)
        report.identity_fits = {name: round(fit.score, 3) for name, (fit, _) in candidates.items()}
        best = max(candidates, key=lambda name: candidates[name][0].score)
        best_fit = candidates[best][0].score
        if best_fit <= candidates[chosen][0].score + IDENTITY_FIT_MARGIN:
            return estimate
        if best not in close and best_fit < IDENTITY_FIT_FLOOR:
            return estimate  # a doubted name's far rival must fit well to be believed instead
        scores = {name: 0.0 for name in candidates}  # a part the segmenter was not offered: no score
        scores |= {chosen: detection.identity_score, **dict(detection.runner_up)}
        detection.model, detection.identity_score = self.models[best], scores[best]
        others = [(name, score) for name, score in detection.runner_up if name != best]
        detection.runner_up = tuple(sorted([*others, (chosen, scores[chosen])], key=lambda entry: -entry[1]))
        report.identified, report.identity_score = best, float(scores[best])
        return candidates[best][1]

    @staticmethod
    def _told_apart_by_shape(detection: Detection, other: ObjectModel) -> bool:
        """Whether only the depth can tell the detection's part from `other`: another mesh (texture
        variants of one mesh fit the depth alike, and colour names them), and colour does not speak
        for the part named: the two alike in colour (their templates), or the segment's own colour
        matching `other` at least as well (a segment that took in a neighbour's pixels can be named
        after the neighbour)."""
        model = detection.model
        if model.mesh_hash == other.mesh_hash:
            return False
        if colour_likeness(model, other) >= IDENTITY_COLOUR_LIKENESS:
            return True
        scores = detection.colour_scores
        return model.name in scores and scores.get(other.name, 0.0) >= scores[model.name]

    def _grasp_plan(
        self, planned: _Planned, planner: GraspPlanner | SuctionPlanner, obs: Capture
    ) -> PlanResult:
        """Plan a grasp on an estimated detection with `planner`, within the plan phase's time limit."""
        with self._phase("plan"):
            self._sync_ground_truth(planned, obs)
            return planner.plan(
                planned.T_world_obj_est,
                planned.detection.model,
                observation=obs.observation,
                target_mask=planned.detection.mask,
                avoid=planned.avoid,
            )

    def _sync_ground_truth(self, planned: _Planned, obs: Capture) -> None:
        """The privileged mode only: the planning scene's known objects at their true poses, all but the
        one the detection covers (ground truth, marked in every report; the sensed mode learns nothing
        from the simulation)."""
        planning = self.planner.planning
        if planning.ground_truth:
            sync_to_frame(planning, obs.truth, planned.detection)

    def _first_tool(self, avoid: Sequence[FailedGrasp]) -> Tool | None:
        """The tool to plan a part with first: the mounted one, unless a grasp of it already failed on
        the part and another tool's has not (learning within the episode); None without a rack."""
        if self.rack is None:
            return None
        failures = {tool.name: sum(g.tool == tool.name for g in avoid) for tool in self.rack.order()}
        return min(self.rack.order(), key=lambda tool: failures[tool.name])  # stable: mounted on a tie

    def _replan(self, planned: _Planned, tool: Tool, obs: Capture, good=_clear) -> None:
        """Plan an estimated detection again with another tool: its plan replaces the one there when
        that had no grasp, or when it is `good` and the one there is not (a failure's detail joins the
        first's)."""
        if planned.ended is not None:
            return
        old_plan, old_tool, old_good = planned.plan, planned.tool, good(planned)
        try:
            plan = self._grasp_plan(planned, tool.planner, obs)
        except AttemptTimeout as timeout:
            planned.end(Reason.TIMEOUT, str(timeout))
            return
        if plan.grasp is None:
            if old_plan is None:
                planned.plan = plan
            elif old_plan.grasp is None:
                old_plan.detail = f"{old_plan.detail}; with the {tool.name} tool: {plan.detail}"
            return
        planned.plan, planned.tool = plan, tool.name
        if old_plan is not None and old_plan.grasp is not None and (old_good or not good(planned)):
            planned.plan, planned.tool = old_plan, old_tool  # the first tool's grasp was as good

    def _mount(self, tool: str) -> float:
        """Mount the tool an action needs (a tool change's seconds; 0 without a rack or when it is on)."""
        return self.rack.mount(tool, self.controller) if self.rack is not None and tool else 0.0

    def _execute(self, planned: _Planned) -> AttemptReport:
        """Execute the planned grasp (after a tool change when it was planned for the other tool)."""
        report, grasp = planned.report, planned.plan.grasp
        report.grasp = grasp.as_dict()
        change = self._mount(planned.tool)
        report.tool = planned.tool
        with phase("execute", 0):  # simulated: bounded by the controller's phase time limits
            execution = self.controller.execute(grasp)
        if change:
            execution.timings = {"tool_change": change, **execution.timings}
        self.controller.place(execution)
        planned.execution = execution
        report.timings = execution.timings
        report.hold_margin = execution.hold_margin
        report.believed_picked = execution.senses_hold
        report.sensed_failure = execution.reached_the_part and not execution.senses_hold
        report.vacuum_lost = bool(execution.dropped)
        self.controller.go_home()
        if execution.failure is not None:
            return planned.finish(execution.failure.reason, execution.failure.detail)
        # the robot's own account until the evaluation judges it: it holds something, or it does not
        held = "the gripper holds a part" if execution.senses_hold else "the gripper holds nothing"
        return planned.finish(Reason.SUCCESS if execution.senses_hold else Reason.MISSED, held)

    def _push_or_refuse(
        self, planned: list[_Planned], obs: Capture, others: int
    ) -> tuple[_Planned, AttemptReport]:
        """Push the first of `planned` (the target first, then the alternatives planned, none of which a
        grasp reaches) that a push helps; or refuse the target, saying why."""
        target = planned[0]
        detail = target.plan.detail
        if others:
            detail += f"; no grasp reaches any of the {others} other detections either"
        if not self.pushers:
            return target, target.finish(Reason.NO_REACHABLE_GRASP, detail)
        why_not = ""
        for candidate in planned:
            for pusher in self.pushers:
                try:
                    with self._phase("plan"):
                        self._sync_ground_truth(candidate, obs)
                        pushed = pusher.plan(
                            candidate.T_world_obj_est,
                            candidate.detection.model,
                            obs.observation,
                            candidate.detection.mask,
                            avoid=candidate.avoid_pushes,
                        )
                except AttemptTimeout as timeout:
                    return candidate, candidate.finish(Reason.TIMEOUT, str(timeout))
                if pushed.ok:
                    return candidate, self._execute_push(candidate, pushed.push, pusher.tool)
                why_not = why_not or (
                    pushed.detail if len(self.pushers) == 1 else f"{pusher.tool}: {pushed.detail}"
                )
        return target, target.finish(Reason.NO_REACHABLE_GRASP, f"{detail}; no push either: {why_not}")

    def _execute_push(self, planned: _Planned, push: Push, tool: str = "parallel") -> AttemptReport:
        """Push the part into free space as planned, with the `tool` it was planned for."""
        report = planned.report
        change = self._mount(tool)
        report.tool = tool
        with phase("execute", 0):
            outcome = self.controller.push(push)
        if change:
            outcome.timings = {"tool_change": change, **outcome.timings}
        report.push = push.as_dict()
        report.timings = outcome.timings
        self.controller.go_home()
        return planned.finish(outcome.reason, outcome.detail)

    def stir(self, obs: Capture, stirrer: StirPlanner) -> AttemptReport:
        """At a dead end (nothing in view has a grasp or a push): sweep a tool through the pile, the
        mounted one first, another only when the mounted one has no sweep (`tasks.grasping.stir`).

        Returns:
            A PUSHED report with the sweep (`push`, kind "stir"); NO_REACHABLE_GRASP saying why when no
            tool has a sweep clear of the workcell that the arm reaches.
        """
        report = AttemptReport(self.estimator.name, Reason.NO_REACHABLE_GRASP, bin_unchanged=True)
        tools = self.rack.order() if self.rack is not None else []
        plans = [(tool.name, tool.planner) for tool in tools] or [("", self.planner)]
        why = []
        for name, planner in plans:
            with phase("plan", self.timeout):
                planned = stirrer.plan(planner, obs.observation)
            if not planned.ok:
                why.append(f"{name or 'the tool'}: {planned.detail}")
                continue
            change = self._mount(name)
            report.tool = name
            with phase("execute", 0):
                outcome = self.controller.push(planned.stir)
            if change:
                outcome.timings = {"tool_change": change, **outcome.timings}
            self.controller.go_home()
            report.reason, report.detail = outcome.reason, outcome.detail
            report.push, report.timings = planned.stir.as_dict(), outcome.timings
            report.bin_unchanged = False
            return report
        report.detail = "no stir: " + "; ".join(why)
        return report

    def _evaluate(self, planned: _Planned, obs: Capture) -> None:
        """Score a detection's attempt against the frame's ground truth, after the action: the object
        its segment covered, the identity, the pose error of its estimate, what the grasp did to that
        object (`evaluation.judge`), how far a push moved it. A wrong identity is named as the reason
        first, whatever happened after it."""
        report, detection = planned.report, planned.detection
        instance_id, iou = obs.truth.covered(detection.mask, detection.instance_id)
        report.instance_id = instance_id or 0
        report.object_name = obs.truth.names.get(instance_id, "") if instance_id else ""
        report.mask_iou = iou
        report.identity_correct = bool(instance_id) and report.object_name == detection.model.name
        if instance_id is not None and report.identity_correct and report.T_cam_obj_est is not None:
            T_cam_obj_true = np.linalg.inv(obs.T_world_cam) @ obs.truth.poses[instance_id]
            errors = pose_errors(
                report.T_cam_obj_est, T_cam_obj_true, self._context(detection.model), obs.K, obs.depth
            )
            report.pose_errors = errors.as_dict()
        reason, detail = report.reason, report.detail
        if planned.execution is not None:
            outcome = judge(planned.execution, instance_id, self.controller.config)
            report.grasp_outcome, report.lift_height = str(outcome.reason), outcome.lift_height
            reason, detail = outcome.reason, outcome.detail
        if report.push is not None and instance_id is not None and self.scene.in_play(instance_id):
            moved = self.scene.object_pose(instance_id)[:3, 3] - obs.truth.poses[instance_id][:3, 3]
            report.push["object_moved_mm"] = round(float(np.linalg.norm(moved[:2])) * 1000, 1)
        if instance_id is not None and not report.identity_correct:
            what = "lifted it" if reason.is_success else f"then {reason}" + (f": {detail}" if detail else "")
            reason, detail = (
                Reason.WRONG_IDENTITY,
                f"identified as {report.identified}, it is {report.object_name}; {what}",
            )
        report.reason, report.detail = reason, detail
