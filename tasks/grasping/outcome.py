"""What a pick attempt ends with: one vocabulary of reasons for the planner, the controller, the
environments and the campaigns."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum


class Reason(StrEnum):
    """Why an attempt ended. Rows, summaries and `info["reason"]` carry these values."""

    SUCCESS = "success"
    NO_DETECTION = "no_detection"  # the segmenter found nothing while objects are in the bin
    WRONG_IDENTITY = "wrong_identity"  # the segment was identified as another catalogue object
    NO_ESTIMATE = "no_estimate"  # the estimator gave no usable pose
    NO_REACHABLE_GRASP = "no_reachable_grasp"  # no collision-free grasp the arm can reach
    IK_FAILED = "ik_failed"  # the arm could not follow the planned motion
    COLLISION = "collision"  # the hand touched the bin or the table on the way in
    MISSED = "missed"  # the fingers closed on nothing
    NO_SEAL = "no_seal"  # suction: the lip found no seal on the surface it touched (detail: why)
    DROPPED = "dropped"  # suction: the vacuum let go under the load (pull, shear or moment)
    # no grasp reached the target, so the closed hand pushed it into free space: not a pick (summaries
    # count pushes apart from pick attempts) and not a failure; the bin changed
    PUSHED = "pushed"
    SLIPPED = "slipped"  # the target was held but not lifted (or dropped)
    WRONG_OBJECT = "wrong_object"  # another object was lifted
    SIM_UNSTABLE = "sim_unstable"  # the physics diverged
    INVALID_ACTION = "invalid_action"  # the agent chose no object that is in the bin
    TIMEOUT = "timeout"  # estimation or planning ran past the attempt time limit (detail: which)
    EPISODE_ERROR = "episode_error"  # the episode itself failed (setup, a crash): recorded, not raised

    @property
    def leaves_bin_unchanged(self) -> bool:
        """The attempt ended before the fingers closed: trying the same object again before another
        pick changes the bin would only repeat it."""
        return self in _UNCHANGED_BIN

    @property
    def is_success(self) -> bool:
        """Whether the attempt picked its target."""
        return self is Reason.SUCCESS

    @property
    def failed_at_the_part(self) -> bool:
        """The hand reached the part and the grasp itself failed: that grasp is not worth repeating."""
        return self in _FAILED_AT_THE_PART


_UNCHANGED_BIN = frozenset(
    {
        Reason.NO_DETECTION,
        Reason.NO_ESTIMATE,
        Reason.NO_REACHABLE_GRASP,
        Reason.IK_FAILED,
        Reason.COLLISION,
        Reason.INVALID_ACTION,
        Reason.TIMEOUT,
    }
)


_FAILED_AT_THE_PART = frozenset({Reason.MISSED, Reason.SLIPPED, Reason.NO_SEAL, Reason.DROPPED})


@dataclass
class Execution:
    """What a grasp's motion did, before anyone judges it against the target (the controller knows no
    target; `tasks.grasping.evaluation.judge` says what it means for one).

    `failure` is set when the motion failed on its own terms (the arm, a collision, the fingers closing
    on nothing, the cup touching nothing, the physics); otherwise `lifts` and `held` describe the end of
    the hold, and `seals` the parts the lip touched when it sealed on none."""

    failure: Outcome | None = None
    lifts: dict[int, float] = field(default_factory=dict)  # m each object rose from its rest, at the hold
    held: frozenset[int] = frozenset()  # the objects the gripper held then
    seals: dict[int, str] = field(default_factory=dict)  # suction, no seal: why not, per part touched
    dropped: str = ""  # suction: why the vacuum let go, when it did
    timings: dict[str, float] = field(default_factory=dict)  # simulated seconds per phase
    wall_time: float = 0.0
    hold_margin: float | None = None  # suction: the smallest margin the vacuum held by
    senses_hold: bool = False  # the gripper's own sensors after the hold (see Outcome.senses_hold)

    @property
    def reached_the_part(self) -> bool:
        """The hand got to the part and closed or pressed there (whatever it then held)."""
        return self.failure is None or self.failure.reason in (Reason.MISSED, Reason.NO_SEAL)


@dataclass
class Outcome:
    """The result of executing one pick attempt."""

    reason: Reason
    lift_height: float = 0.0  # of the target above its resting height, metres
    target_contact: bool = False  # both fingers touched the target at the end
    lifted_instance: int | None = None
    timings: dict[str, float] = field(default_factory=dict)  # simulated seconds per phase
    wall_time: float = 0.0
    detail: str = ""
    # suction: the smallest margin the vacuum held the part by, from the seal on (tasks.grasping.suction_grasps)
    hold_margin: float | None = None
    # what the robot's own sensors say after the hold (the fingers stopped apart, the vacuum held): the
    # robot believes it took the part it identified when they say so, whatever was really lifted
    senses_hold: bool = False

    @property
    def success(self) -> bool:
        return self.reason.is_success
