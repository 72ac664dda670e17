"""The Franka Panda as this testbed uses it: the one home of the robot's facts.

Every module that needs the robot (scene builder, IK, controller, planner, grasp annotation, outcome
checks) reads them from `PANDA` here: the TCP, joint and body names, the observe and ready poses, the
gripper's command scale, the hand geometry that grasps and the planner's collision proxy are built from,
and the pre-grasp distance. The MJCF itself is MuJoCo Menagerie's (`sim.assets.panda_mjcf()`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class HandGeometry:
    """Box proxy of the Franka hand in the TCP frame (metres). Each finger is a core box (its body and
    pad: what must not touch a part) and boxes that bound the Menagerie finger's convex hull (14-16 mm
    thick beyond the pad at the tip, 26 mm at the root), which must not touch the workcell; then the palm."""

    max_width: float = 0.08  # full opening of the fingers
    min_width: float = 0.004
    finger_width: float = 0.022  # along x
    finger_thickness: float = 0.012  # along y, outside the opening: the finger's core
    finger_length: float = 0.046  # along z, from the fingertip back to the palm (37 mm behind the TCP)
    tip_beyond_tcp: float = 0.009  # fingertips reach this far past the TCP along z (Menagerie pads: 8 mm)
    # The pads reach this far past the TCP along z (Menagerie: 36-53 mm along the finger, TCP at 45 mm).
    pad_tip_beyond_tcp: float = 0.008
    # The finger's hull outside the opening: this thick along its whole length, and `knuckle_thickness`
    # from the palm to `knuckle_front` behind the TCP (it widens from 16 mm 10 mm behind the TCP to 26 mm
    # 25 mm behind it).
    hull_thickness: float = 0.016
    knuckle_thickness: float = 0.0265
    knuckle_front: float = 0.010
    palm_size: tuple[float, float, float] = (0.065, 0.21, 0.07)  # x, y, z extents behind the fingers
    friction: float = 0.4  # Coulomb coefficient used for the friction cone


# Which of `hand_boxes` (and of `PandaSpec.proxy_geoms`) are the fingers' (they move with the opening),
# which is the palm, and which bound the fingers' hull: those are checked against the workcell only
# (touching the bin ends an attempt; the hull's outer bevels brushing a part does not fail a pick, and
# checking them against the parts refused one pick in ten on validation bins), the cores and the palm
# against everything.
FINGER_BOXES: tuple[int, ...] = (0, 1, 3, 4, 5, 6)
PALM_BOX = 2
HULL_BOXES: tuple[int, ...] = (3, 4, 5, 6)


def hand_boxes(
    hand: HandGeometry, sweep: float = 0.0, opening: float | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Axis-aligned boxes (lo, hi) of the hand in the TCP frame, in `PandaSpec.proxy_geoms` order: the
    two fingers' cores (the -y one first) with the given finger gap (default: fully open), the palm, the
    two fingers' hulls, the two fingers' knuckles. `sweep` extends the palm back along -z to cover the
    straight approach from a pre-grasp that far back (the fingers' sweep lies inside it)."""
    half_open = (hand.max_width if opening is None else min(opening, hand.max_width)) / 2
    z_tip = hand.tip_beyond_tcp
    z_root = z_tip - hand.finger_length
    fx = hand.finger_width / 2

    def finger(sign: float, thickness: float, z_front: float) -> tuple[np.ndarray, np.ndarray]:
        y_in, y_out = sign * half_open, sign * (half_open + thickness)
        return np.array([-fx, min(y_in, y_out), z_root]), np.array([fx, max(y_in, y_out), z_front])

    px, py, pz = hand.palm_size
    palm = (np.array([-px / 2, -py / 2, z_root - pz - sweep]), np.array([px / 2, py / 2, z_root]))
    return [
        *(finger(sign, hand.finger_thickness, z_tip) for sign in (-1.0, 1.0)),
        palm,
        *(finger(sign, hand.hull_thickness, z_tip) for sign in (-1.0, 1.0)),
        *(finger(sign, hand.knuckle_thickness, -hand.knuckle_front) for sign in (-1.0, 1.0)),
    ]


@dataclass(frozen=True)
class PandaSpec:
    """Names, poses and dimensions of the Panda with its parallel-jaw hand."""

    tcp_site: str = "tcp"
    tcp_offset: float = 0.1034  # m from the `hand` body along its z to between the finger pads
    arm_dof: int = 7
    arm_bodies: tuple[str, ...] = (
        "link1",
        "link2",
        "link3",
        "link4",
        "link5",
        "link6",
        "link7",
        "hand",
        "left_finger",
        "right_finger",
    )
    # Bodies whose contact with the bin or the table is a collision of the hand.
    hand_bodies: tuple[str, ...] = ("hand", "left_finger", "right_finger", "link7", "link6")
    finger_bodies: tuple[str, ...] = ("left_finger", "right_finger")
    finger_joints: tuple[str, ...] = ("finger_joint1", "finger_joint2")
    # "observe" pose: the Menagerie home keyframe turned -90 deg about joint 1, fingers open; it keeps
    # the whole arm out of the overhead camera's view of the bin (arm joints, then the two fingers).
    home_qpos: tuple[float, ...] = (-1.5708, 0.0, 0.0, -1.57079, 0.0, 1.57079, -0.7853, 0.04, 0.04)
    # "ready" pose: the Menagerie home keyframe, hand pointing down above the bin. Picks start from it
    # (joint space from the observe pose), the IK seeds from it and its posture task pulls toward it.
    ready_qpos: tuple[float, ...] = (0.0, 0.0, 0.0, -1.57079, 0.0, 1.57079, -0.7853)
    # The hand's actuator: 255 = fully open (hand.max_width between the fingers), 0 = closed, linear.
    gripper_open: float = 255.0
    gripper_closed: float = 0.0
    hand: HandGeometry = field(default_factory=HandGeometry)
    # How far back along the approach the pre-grasp pose sits: the planner's IK check, the proxy's palm
    # sweep and the controller's motion all use this unless a PlannerConfig says otherwise.
    pregrasp_distance: float = 0.10
    # How high above the pre-grasp the hand comes from the ready pose (the controller's transit, then
    # straight down to the pre-grasp); the planners check that the IK reaches it too.
    transit_height: float = 0.12
    # The planner's collision proxy: a mocap body with one box geom per `hand_boxes` entry, by name.
    proxy_body: str = "gripper_proxy"
    proxy_geoms: tuple[str, ...] = (
        "proxy_finger_neg",
        "proxy_finger_pos",
        "proxy_palm",
        "proxy_hull_neg",
        "proxy_hull_pos",
        "proxy_knuckle_neg",
        "proxy_knuckle_pos",
    )

    @property
    def home(self) -> np.ndarray:
        return np.array(self.home_qpos)

    @property
    def ready(self) -> np.ndarray:
        return np.array(self.ready_qpos)

    @property
    def home_ctrl(self) -> np.ndarray:
        """Actuator controls that hold the observe pose with the hand open."""
        return np.array([*self.home_qpos[: self.arm_dof], self.gripper_open])

    @property
    def full_opening(self) -> float:
        return self.hand.max_width

    def gripper_command(self, opening: float) -> float:
        """The hand actuator's control for a finger gap (metres)."""
        return float(np.clip(opening / self.full_opening, 0.0, 1.0) * self.gripper_open)


@dataclass(frozen=True)
class SuctionCupSpec:
    """The suction tool that replaces the Franka hand's fingers (`gripper="suction"`): a straight shaft on
    the hand's flange with one compliant cup at its tip. The seal model (`tasks.grasping.suction_grasps`) and the
    vacuum's holding limits read these."""

    # m from the `hand` body along its z to the cup's lip (the suction TCP): the hand's front is then
    # 0.234 m above the lip, so with the cup on a part on the floor of a 0.20 m tote the hand (a 0.21 m
    # box) stays above the rim, and parts near a wall keep their grasps
    tcp_offset: float = 0.30
    shaft_radius: float = 0.012
    shaft_start: float = 0.058  # m along the hand's z where the shaft leaves the hand (the fingers' base)
    cup_radius: float = 0.011  # radius of the lip (a 22 mm bellows cup, a common size for small parts)
    cup_height: float = 0.012
    # The lip deforms this far along the approach: rim points of the surface under it may deviate from
    # the plane through the centre point by at most this (planarity), as Dex-Net 3.0's cone model.
    compliance: float = 0.006  # a 1.5-fold bellows: a plane tilted up to atan(6 / 22) = 15 deg still seals
    rim_points: int = 16  # points on the lip that must all land on the object
    vacuum_pressure: float = 60_000.0  # Pa below ambient (a vacuum ejector's working point)
    # What is left of the vacuum's pull after the load's own pull clamps the lip onto the part: the lip
    # resists shear up to friction x that, and tips about its rim when the moment exceeds that x radius.
    friction: float = 0.8  # rubber lip on a part
    safety_factor: float = 1.5  # the planner wants this margin over the static load

    @property
    def vacuum_force(self) -> float:
        """N: the pull the sealed cup holds before it lets go."""
        return float(self.vacuum_pressure * np.pi * self.cup_radius**2)


PANDA = PandaSpec()
SUCTION = SuctionCupSpec()
CUP_DIAMETERS_MM = (10, 16, 22, 32, 40)  # the cups a suction tool may carry: "suction10" ... "suction40"


def cup_spec(diameter_mm: int) -> SuctionCupSpec:
    """The suction tool with a cup of this lip diameter: the bellows' travel scales with the cup (6 mm
    for the 22 mm one, at least 3 mm), the rest is the default tool's."""
    from dataclasses import replace

    if diameter_mm not in CUP_DIAMETERS_MM:
        raise ValueError(f"no {diameter_mm} mm cup; the cups are {list(CUP_DIAMETERS_MM)} mm")
    if diameter_mm == 22:
        return SUCTION
    compliance = max(0.003, SUCTION.compliance * diameter_mm / 22)
    return replace(SUCTION, cup_radius=diameter_mm / 2000, compliance=compliance)


def tool_cup(tool: str) -> SuctionCupSpec | None:
    """The cup of a suction tool name ("suction": the 22 mm cup, "suction10": a 10 mm one); None for
    the parallel jaw."""
    if not tool.startswith("suction"):
        return None
    return cup_spec(int(tool[len("suction") :]) if tool != "suction" else 22)


def tcp_offset(gripper: str = "parallel") -> float:
    """m from the `hand` body along its z to the TCP of this gripper or tool (between the pads, or at the
    lip of any cup); a tool changer's first tool's for a combination ("parallel+suction")."""
    first = gripper.split("+")[0]
    return SUCTION.tcp_offset if first.startswith("suction") else PANDA.tcp_offset


PANDA_HAND = PANDA.hand
