"""Scoring an attempt after it has been made: which object the segment covered, whether it was
identified right, how far the estimate was from the true pose, and what the motion's result
(`Execution`) means for that object. Ground truth enters the attempt here, after the action, and only
for the report: nothing computed here is an input to the estimator, the planner or the motion."""

from __future__ import annotations

from binpick.tasks.grasping.motion import ControllerConfig
from binpick.tasks.grasping.outcome import Execution, Outcome, Reason


def judge(execution: Execution, target: int | None, config: ControllerConfig) -> Outcome:
    """What a grasp's motion did to `target` (the object the segment covered; None for a segment on no
    object, when whatever was lifted is the wrong object): SUCCESS when it rose by `success_lift` and
    was held at the end of the hold; else what was lifted instead, or how it failed."""

    def outcome(reason: Reason, detail: str = "", **fields) -> Outcome:
        return Outcome(
            reason,
            detail=detail,
            timings=execution.timings,
            wall_time=execution.wall_time,
            hold_margin=execution.hold_margin,
            senses_hold=execution.senses_hold,
            **fields,
        )

    if execution.failure is not None:
        failure = execution.failure
        return outcome(failure.reason, failure.detail, lift_height=failure.lift_height)
    if execution.seals:  # the report names the target's reason first
        reasons = [
            why if part == target else f"instance {part}: {why}"
            for part, why in sorted(execution.seals.items(), key=lambda item: item[0] != target)
        ]
        return outcome(Reason.NO_SEAL, "; ".join(reasons), target_contact=target in execution.seals)
    lift = execution.lifts.get(target, 0.0) if target is not None else 0.0
    held = target is not None and target in execution.held
    if lift >= config.success_lift and held:
        return outcome(Reason.SUCCESS, lift_height=lift, target_contact=True, lifted_instance=target)
    for other, rise in execution.lifts.items():
        if other != target and rise >= config.success_lift:
            return outcome(
                Reason.WRONG_OBJECT,
                f"instance {other} was lifted instead",
                lift_height=lift,
                lifted_instance=other,
            )
    if execution.dropped:
        return outcome(Reason.DROPPED, execution.dropped, lift_height=lift)
    return outcome(
        Reason.SLIPPED if lift > config.slip_lift or held else Reason.MISSED,
        f"target lifted {lift * 1000:.0f} mm",
        lift_height=lift,
        target_contact=held,
    )
