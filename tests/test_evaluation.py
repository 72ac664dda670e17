"""Ground truth scores an attempt after it, never steers it: the judge of a motion's result, and an
attempt whose frame refuses every ground-truth read until the evaluation."""

from __future__ import annotations

import pytest

from binpick.sim.observation import Capture
from binpick.tasks.grasping.evaluation import judge
from binpick.tasks.grasping.motion import ControllerConfig
from binpick.tasks.grasping.outcome import Execution, Outcome, Reason

CONFIG = ControllerConfig()
UP = CONFIG.success_lift + 0.01


@pytest.mark.parametrize(
    ("execution", "target", "reason", "words"),
    [
        (Execution(lifts={1: UP, 2: 0.0}, held=frozenset({1})), 1, Reason.SUCCESS, ""),
        (Execution(lifts={1: 0.0, 2: UP}, held=frozenset({2})), 1, Reason.WRONG_OBJECT, "instance 2"),
        (Execution(lifts={1: UP}, held=frozenset({1})), None, Reason.WRONG_OBJECT, "instance 1"),
        (Execution(lifts={1: 0.002}, dropped="the moment exceeded"), 1, Reason.DROPPED, "moment"),
        (Execution(lifts={1: 0.002}, held=frozenset({1})), 1, Reason.SLIPPED, "lifted 2 mm"),
        (Execution(lifts={1: 0.0}), 1, Reason.MISSED, "lifted 0 mm"),
        (Execution(seals={1: "an edge", 3: "a rib"}), 3, Reason.NO_SEAL, "a rib; instance 1: an edge"),
        (Execution(failure=Outcome(Reason.COLLISION, detail="the palm")), 1, Reason.COLLISION, "palm"),
    ],
)
def test_the_judge_says_what_a_motion_did_to_the_target(execution, target, reason, words):
    outcome = judge(execution, target, CONFIG)
    assert outcome.reason is reason and words in outcome.detail
    if reason is Reason.SUCCESS:
        assert outcome.lifted_instance == target and outcome.target_contact


class _Guarded:
    """A frame's ground truth that fails the test when read while the robot acts."""

    def __init__(self, truth, allowed: list[bool]) -> None:
        self._truth, self._allowed = truth, allowed

    def __getattr__(self, name):
        if not self._allowed[0]:
            pytest.fail(f"the attempt read the ground truth ({name}) before the action was over")
        return getattr(self._truth, name)


def test_an_attempt_reads_the_ground_truth_only_in_its_evaluation(monkeypatch):
    """Estimate, plan (passing over, pushing) and motion run with the frame's truth refusing every read;
    the evaluation after the action reads it and fills the report's evaluation fields."""
    from binpick.tasks.cell import PickCell
    from binpick.tasks.grasping.attempt import PickAttempt
    from binpick.tasks.settings import PickSettings

    cell = PickCell()
    settings = PickSettings(objects=3, segmenter="gt", depth_noise=False)
    cell.reset(settings, 11, cell.estimator("fpfh"), cell.segmenter("gt"))
    allowed = [False]
    seen = cell.last_observation
    cell.last_observation = Capture(seen.observation, _Guarded(seen.truth, allowed))
    evaluate = PickAttempt._evaluate

    def evaluation(self, planned, obs):
        allowed[0] = True
        try:
            evaluate(self, planned, obs)
        finally:
            allowed[0] = False

    monkeypatch.setattr(PickAttempt, "_evaluate", evaluation)
    step = cell.act(0)
    cell.close()
    report = step.report
    assert report is not None and report.instance_id > 0 and report.object_name
    assert report.grasp is None or report.grasp_outcome  # a grasp was judged
    assert report.pose_errors or not report.identity_correct
