"""A linear push, for a target no grasp reaches (Danielczuk et al., "Linear Push Policies to Increase
Grasp Access for Robot Bin Picking", CASE 2018): the closed hand, fingers down, or a suction cup with its
vacuum off (`tasks.grasping.pusher`) slides the object along the floor into free space where a grasp
reaches it (e.g. away from a neighbour or from the palm's reach of a wall). The tool does not fit behind
a part lying against a wall, so pushes are also tried along lines beside the part's centre: such a push
on the part's end, slanted away from the wall, turns it and moves it off the wall. A part lying along a
wall with no room behind it at all can be pushed from its top: the closed fingertips or the cup come
down on it, press and drag it away from the wall (a bottle rolls off it). Where a push leaves the part is
predicted by simulating it (`push_sim`: the part alone in the bin, at the estimated pose, pushed by the
fingertips), not by translating it.

Planned from the same inputs as a grasp: the estimated pose, the CAD model and the depth image (the
object's path is checked against the sensed neighbours and the bin's walls; the tool's against the
workcell with MuJoCo and against what the camera sees, or the other objects' true geometry in the
`privileged` planner mode). Pushes are ranked by the free space around the object where they leave it (the
paper's "free space" policy: the most room for the fingers on every side), and one is made only if a
grasp of the cell reaches the object there.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from binpick.objects.model import ObjectModel
from binpick.sim.observation import Observation
from binpick.sim.panda import PANDA
from binpick.tasks.grasping.planner import sensed_obstacles
from binpick.tasks.grasping.policy import PastPush
from binpick.tasks.grasping.push_sim import PushPrediction, PushSimulator, translated
from binpick.tasks.grasping.pusher import ToolPlanner, below_tcp, half_breadth, sensed_gap, workcell_gap
from binpick.tasks.grasping.search import Ranking, best_first
from binpick.tasks.grasping.sensed import NoSensorData, SensedObstacles, surface_samples


@dataclass(frozen=True)
class PushConfig:
    """How pushes are planned and made (lengths in metres)."""

    directions: int = 16  # horizontal directions tried, evenly spaced
    # lines the fingers push along: through the centre and beside it, as fractions of how far the
    # fingers can go to either side and still meet the part full-width
    lateral_fractions: tuple[float, ...] = (0.0, -0.5, 0.5, -1.0, 1.0)
    travels: tuple[float, ...] = (0.03, 0.05, 0.08)  # m the object is moved
    contact_gap: float = 0.006  # m between the fingers and the object's extent where the push starts
    tip_height: float = 0.012  # m of the fingertips above the floor (capped at half the object's height)
    min_tip_height: float = 0.008  # the fingertips never go lower (the floor's min clearance plus noise)
    path_step: float = 0.01  # m between the hand and object poses checked along the path
    # m the closed hand keeps from the bin and the table along a push (more than a grasp's 3 mm: the
    # part pushes back, and the fingers, pressed sideways, touched a wall 3 mm away)
    workcell_clearance: float = 0.008
    object_margin: float = 0.005  # m the pushed object keeps from the walls and the sensed neighbours
    # A push is made only if the grasp planner finds a reachable grasp on the object where the push
    # leaves it (against the same sensed obstacles); this many of the best clear pushes are asked.
    max_grasp_checks: int = 4
    # Otherwise the best clear push that gives the object at least this much more room is made (a part
    # against a wall comes off it a step at a time); one that gives it less is not worth the motion.
    min_room_gain: float = 0.005
    # ... only when this is on (the jaw's: its palm needs room); a cup needs room only where its lip and
    # shaft meet a neighbour, which the grasp check after the push already sees (traced: hex spacers on
    # their sides under the 22 mm cup were pushed for room 8 times in 21 actions, none then held)
    room_pushes: bool = True
    free_space_cap: float = 0.06  # m of room around the pushed object beyond which it earns nothing
    centre_weight: float = 0.2  # preference for pushes toward the bin's centre, per unit cosine
    # Pushes from the part's top: the closed fingertips come down on it, this far into its top surface,
    # and drag it along (a bottle lying along a wall rolls off it, where no finger fits behind it).
    top_pushes: bool = True
    # ... planned for a part with less room than this around it: the closed fingers (22 mm along the
    # push), the contact gap and the workcell clearance behind them get behind a part with more (with
    # 30 mm, the fingers alone, a part dragged 30-36 mm off a wall had neither push)
    top_push_room: float = PANDA.hand.finger_width + contact_gap + workcell_clearance
    press_depth: float = 0.003
    descend: float = 0.03  # m the simulated fingertips come down onto the part from
    speed: float = 0.08  # m/s of the hand along the push
    surface_points: int = 600  # points on the model checked along the object's path


@dataclass
class Push:
    """A planned push: the TCP poses where the fingers go down beside the object and where they stop."""

    T_world_start: np.ndarray
    T_world_end: np.ndarray
    direction: np.ndarray  # unit, horizontal (world)
    travel: float  # m the object is to move
    free_space: float  # m of room around the object at the end (capped)
    score: float
    speed: float = PushConfig.speed  # m/s of the hand along the push
    lateral: float = 0.0  # m the line pushed along passes beside the part's centre (left of the push > 0)
    on_top: bool = False  # the fingertips press on the part's top and drag it, rather than push its side
    T_world_obj_end: np.ndarray | None = None  # where the simulated push left the part (estimated frame)
    room_gain: float = 0.0  # m of room it gives the object (the room where it ends less the room now)
    back_off: float = 0.01  # m the hand backs off the part before it rises
    pregrasp_distance: float = PANDA.pregrasp_distance
    stir: bool = False  # a sweep through the pile at a dead end (`tasks.grasping.stir`), not one part's push

    def duration(self, length: float) -> float:
        """s the hand takes along a push path `length` m long (at the push's speed, at least 0.2 s)."""
        return max(length / self.speed, 0.2)

    @property
    def T_world_above(self) -> np.ndarray:
        """Where the closed hand comes down from: straight above the start."""
        above = self.T_world_start.copy()
        above[2, 3] += self.pregrasp_distance
        return above

    def as_dict(self) -> dict:
        return {
            "kind": "stir" if self.stir else "push",
            "direction": [round(float(v), 4) for v in self.direction[:2]],
            "travel": round(self.travel, 4),
            "lateral": round(float(self.lateral), 4),
            "on_top": self.on_top,
            "free_space": round(self.free_space, 4),
            "score": round(self.score, 4),
            "start": [round(float(v), 4) for v in self.T_world_start[:3, 3]],
        }


@dataclass(frozen=True)
class _Surroundings:
    """What a push of one part is planned against: its surface points at the estimate, the sensed
    obstacles, the hand's obstacles in the planning scene, its room now and the way to the bin's middle."""

    surface: np.ndarray  # (P, 3) world
    sensed: SensedObstacles
    hand_obstacles: list[int]
    room_now: float  # m
    to_middle: np.ndarray  # unit, horizontal


@dataclass
class PushPlan:
    push: Push | None
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.push is not None


class PushPlanner:
    """Plans pushes with one tool's planner (its proxy, workcell and obstacle model): the jaw's, closed,
    or a suction cup's, its vacuum off (`tasks.grasping.pusher`).

    Args:
        grasps: the pushing tool's planner.
        config: how pushes are planned.
        graspable: whether the cell has a grasp on the part where a push would leave it (a pose, the
            model and the sensed obstacles); by default the pushing tool's own planner is asked.
        tool: the pushing tool's name in the cell's rack.
        holds: whether the cell has a grasp on a model anywhere (a part it has none on is not pushed);
            by default the pushing tool's own.
    """

    def __init__(
        self,
        grasps: ToolPlanner,
        config: PushConfig | None = None,
        graspable: Callable[[np.ndarray, ObjectModel, SensedObstacles], bool] | None = None,
        tool: str = "parallel",
        holds: Callable[[ObjectModel], bool] | None = None,
    ) -> None:
        self.grasps = grasps
        self.config = config or PushConfig()
        self.tool = tool
        self.graspable = graspable or (lambda T, model, sensed: grasps.plan(T, model, sensed=sensed).ok)
        self.holds = holds or grasps.holds
        self.simulator = PushSimulator(grasps.planning.bin, grasps.planning.timestep)

    def _simulated(self, T_world_tcp: np.ndarray) -> np.ndarray:
        """The pose the simulated fingertips take for the tool at this TCP pose: its lowest point at
        theirs (the cup and shaft are simulated as the closed fingertips' block, of nearly their size)."""
        T = T_world_tcp.copy()
        T[2, 3] += PANDA.hand.tip_beyond_tcp - below_tcp(self.grasps)
        return T

    def plan(
        self,
        T_world_obj: np.ndarray,
        model: ObjectModel,
        observation: Observation,
        target_mask: np.ndarray,
        avoid: Sequence[PastPush] = (),
    ) -> PushPlan:
        """The push that leaves the object the most room, or why there is none. Pushes like one in
        `avoid` (made on this segment, which left the part where it was) are not made again."""
        if not self.holds(model):
            return PushPlan(None, f"no tool of the cell has a grasp on '{model.name}' wherever it lies")
        planner = self.grasps
        planner.use_proxy()
        try:
            sensed = sensed_obstacles(
                planner.planning, planner.config, observation, target_mask, model, T_world_obj
            )
            if sensed is None:  # privileged mode: the object's path is still checked against the camera
                sensed = SensedObstacles.build(
                    observation, target_mask, model, T_world_obj, planner.planning.bin, planner.config.sensed
                )
        except NoSensorData as why:
            return PushPlan(None, str(why))
        surface = (
            surface_samples(model, self.config.surface_points) @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]
        )
        bin_config = planner.planning.bin
        centre = T_world_obj[:3, 3]
        to_middle = np.array([*bin_config.center_xy, 0.0]) - np.array([centre[0], centre[1], 0.0])
        around = _Surroundings(
            surface,
            sensed,
            planner.planning.obstacles(centre, planner.config.neighbour_reach),
            _room_at(surface, sensed, bin_config),
            to_middle / max(float(np.linalg.norm(to_middle)), 1e-9),
        )
        options = self._options(model, T_world_obj, around)
        if not options:
            return PushPlan(None, "no push gives it room without meeting a wall or a neighbour on the way")
        fresh = [p for p in options if not any(past.same_as(p.direction, p.on_top) for past in avoid)]
        if not fresh:
            return PushPlan(None, f"the {len(options)} pushes left are like one that did not move it")
        return self._choose(sorted(fresh, key=lambda p: -p.score), T_world_obj, model, around)

    def _options(self, model: ObjectModel, T_world_obj: np.ndarray, around: _Surroundings) -> list[Push]:
        """Every push to rank: along each direction, on lines through and beside the part's centre, each
        travel its simulated path allows, from each clear wrist turn; and from the part's top."""
        c, bin_config, surface = self.config, self.grasps.planning.bin, around.surface
        height = float(surface[:, 2].max() - bin_config.floor_z)
        tip_z = bin_config.floor_z + max(c.min_tip_height, min(c.tip_height, height / 2))
        centre = T_world_obj[:3, 3]
        options: list[Push] = []
        half_across, half_along = half_breadth(self.grasps)  # what meets the part, across and along
        local = surface[:, :2] - centre[:2]
        for angle in np.arange(c.directions) * 2 * np.pi / c.directions:
            d = np.array([np.cos(angle), np.sin(angle), 0.0])
            across = local @ np.array([-d[1], d[0]])
            reach = max(0.0, min(-across.min(), across.max()) - half_across)
            # squeezed between the fingers and a wall, a part has nowhere to go
            travels = [t for t in c.travels if not _into_wall(surface, d, t, bin_config)]
            if not travels:
                continue
            for lateral in sorted({round(f * reach, 4) for f in c.lateral_fractions}, key=abs):
                side = np.array([-d[1], d[0], 0.0]) * lateral
                behind = _contact_offset(local - side[:2], d[:2], half_across)
                # the tool's front face (half its breadth ahead of the TCP) a gap behind the object
                offset = behind - c.contact_gap - half_along
                start = np.array([*(centre[:2] + side[:2] + d[:2] * offset), tip_z + below_tcp(self.grasps)])
                starts = [
                    T
                    for T in _hand_poses(d, start)
                    if self._hand_clear_at(T, around.hand_obstacles, around.sensed)
                ]
                if starts:
                    options += self._side_pushes(model, T_world_obj, d, lateral, starts, travels, around)
            if c.top_pushes and around.room_now < c.top_push_room:
                options += self._top_pushes(model, T_world_obj, d, travels, around)
        return options

    def _side_pushes(
        self,
        model: ObjectModel,
        T_world_obj: np.ndarray,
        d: np.ndarray,
        lateral: float,
        starts: list[np.ndarray],
        travels: list[float],
        around: _Surroundings,
    ) -> list[Push]:
        """The pushes along `d` on one line from its clear starts, one per travel the part's simulated
        path allows (held up by a neighbour: assumed to slide with the hand, on the centre line only)."""
        c, pushes = self.config, []
        for travel in travels:
            predicted = self.simulator.predict(
                model,
                T_world_obj,
                self._simulated(starts[0]),
                d,
                travel + c.contact_gap,
                c.speed,
                c.path_step,
            )
            if not predicted.plausible:
                continue
            if not predicted.rests_alone:
                if lateral:
                    continue
                predicted = translated(T_world_obj, d, travel, c.path_step)
            room = self._room(
                around.surface,
                T_world_obj,
                predicted.path,
                around.room_now,
                around.sensed,
                self.grasps.planning.bin,
            )
            if room is None:
                continue
            for T_start in starts:
                pushes.append(
                    self._push(
                        T_start, d, travel, travel + c.contact_gap, room, around, predicted, lateral=lateral
                    )
                )
        return pushes

    def _push(
        self,
        T_start: np.ndarray,
        d: np.ndarray,
        travel: float,
        length: float,
        room: float,
        around: _Surroundings,
        predicted: PushPrediction,
        **kind: Any,
    ) -> Push:
        """A push from `T_start` the hand makes `length` along `d`, moving the part `travel` to where it
        has `room`, scored by that room (capped) and by heading to the bin's middle; `kind`: the rest of
        Push's fields (lateral, on_top, back_off)."""
        c = self.config
        T_end = T_start.copy()
        T_end[:3, 3] += d * length
        room = min(room, c.free_space_cap)
        score = room / c.free_space_cap + c.centre_weight * float(d @ around.to_middle)
        return Push(
            T_start,
            T_end,
            d,
            travel,
            room,
            score,
            c.speed,
            T_world_obj_end=predicted.T_world_end,
            room_gain=room - around.room_now,
            **kind,
        )

    def _choose(
        self, options: list[Push], T_world_obj: np.ndarray, model: ObjectModel, around: _Surroundings
    ) -> PushPlan:
        """The first push, best first (the grasp planners' search, `search.best_first`, with the closed
        hand's margin along the push as its clearance), that is reachable and leaves the part where a
        grasp reaches it; else the first that gives it room enough; else why none."""
        c, planner = self.config, self.grasps
        graspable: dict[tuple, bool] = {}  # by where the object ends (either wrist turn gets there)
        ends = [_end(push) for push in options]

        def margins(ks: list[int]) -> list[float]:  # a push ending where no grasp reaches is not checked
            return [
                -np.inf if graspable.get(ends[k]) is False else self._hand_margin(options[k], around)
                for k in ks
            ]

        ranking = Ranking(
            poses=np.array([push.T_world_start for push in options]),
            upper=np.array([push.score for push in options]),
            order=np.argsort([-push.score for push in options], kind="stable"),
            gaps=margins,
            score=lambda k, margin: options[k].score,
            min_clearance=0.0,
            chunk=1,  # each check walks the whole path: one at a time, only as far as needed
        )
        progress: Push | None = None  # the best clear, reachable push that gives it room enough
        try:
            for _, k, _ in best_first(ranking):
                push, end = options[k], ends[k]
                if graspable.get(end) is False:
                    continue
                if len(graspable) >= c.max_grasp_checks and end not in graspable:
                    break
                if not self._reachable(push):
                    continue
                if progress is None and push.room_gain >= c.min_room_gain:
                    progress = push
                if end not in graspable:
                    graspable[end] = self._graspable_after(push, T_world_obj, model, around.sensed)
                if graspable[end]:
                    return PushPlan(push)
        finally:
            planner.planning.park_proxy()
        if progress is not None and c.room_pushes:  # no grasp there yet, but room enough for the next
            return PushPlan(progress)
        if not graspable:
            return PushPlan(None, f"none of {len(options)} pushes is clear and reachable for the closed hand")
        return PushPlan(
            None, f"no grasp reaches it where the {len(graspable)} best clear pushes would leave it"
        )

    def _top_pushes(
        self,
        model: ObjectModel,
        T_world_obj: np.ndarray,
        d: np.ndarray,
        travels: list[float],
        around: _Surroundings,
    ) -> list[Push]:
        """Pushes along `d` from the part's top: the closed fingertips `press_depth` into its highest
        surface under them, above its centre, dragging it `travel` (its motion simulated)."""
        c = self.config
        half_across, half_along = half_breadth(self.grasps)
        centre = T_world_obj[:3, 3]
        surface, sensed = around.surface, around.sensed
        local = surface[:, :2] - centre[:2]
        under = (np.abs(local @ d[:2]) <= half_along) & (
            np.abs(local @ np.array([-d[1], d[0]])) <= half_across
        )
        if not under.any():
            return []
        tip_z = float(surface[under, 2].max()) - c.press_depth
        start = np.array([centre[0], centre[1], tip_z + below_tcp(self.grasps)])
        # one wrist turn (the first clear one): the part sees the same fingertips either way
        T_start = next(
            (T for T in _hand_poses(d, start) if self._hand_clear_at(T, around.hand_obstacles, sensed)), None
        )
        if T_start is None:
            return []
        bin_config = self.grasps.planning.bin
        pushes = []
        for travel in travels:
            predicted = self.simulator.predict(
                model,
                T_world_obj,
                self._simulated(T_start),
                d,
                travel,
                c.speed,
                c.path_step,
                descend=c.descend,
                on_top=True,
            )
            if not (predicted.plausible and predicted.rests_alone):
                continue
            room = self._room(surface, T_world_obj, predicted.path, around.room_now, sensed, bin_config)
            if room is None:
                continue
            # straight up after: backing off along the push would drag it back
            pushes.append(
                self._push(T_start, d, travel, travel, room, around, predicted, on_top=True, back_off=0.0)
            )
        return pushes

    def _graspable_after(
        self,
        push: Push,
        T_world_obj: np.ndarray,
        model: ObjectModel,
        sensed: SensedObstacles,
    ) -> bool:
        """Whether the grasp planner finds a reachable grasp on the object where the push leaves it."""
        moved = push.T_world_obj_end
        if moved is None:
            moved = T_world_obj.copy()
            moved[:3, 3] += push.direction * push.travel
        try:
            return self.graspable(moved, model, sensed)
        finally:  # another tool's planner may have reshaped the planning scene's proxy
            self.grasps.use_proxy()

    def _room(
        self,
        surface: np.ndarray,
        T_world_obj: np.ndarray,
        path: list[np.ndarray],
        now: float,
        sensed: SensedObstacles,
        bin_config,
    ) -> float | None:
        """The room around the object where the push leaves it (m), or None when its simulated path
        (`path`: its poses) comes nearer a wall or a sensed neighbour than the margin, or when it leaves
        the object less room than it has (`now`, m)."""
        c = self.config
        # an object already nearer than the margin (against a wall) may not come any nearer
        margin = min(c.object_margin, now - 0.001)
        room = np.inf
        T_obj_world = np.linalg.inv(T_world_obj)
        for T in path[1:]:
            moved = T @ T_obj_world
            room = _room_at(surface @ moved[:3, :3].T + moved[:3, 3], sensed, bin_config)
            if room < margin:
                return None
        return room if room >= now else None

    def _hand_clear_at(self, T: np.ndarray, obstacles: list[int], sensed: SensedObstacles) -> bool:
        """The closed hand, at TCP pose T, clears the workcell by `workcell_clearance` and the sensed
        obstacles by the planner's min_clearance (its palm box covers the descent from above)."""
        planner = self.grasps
        return (
            workcell_gap(planner, T, obstacles) >= self.config.workcell_clearance
            and sensed_gap(planner, sensed, T) >= planner.config.min_clearance
        )

    def _hand_margin(self, push: Push, around: _Surroundings) -> float:
        """The closed hand's smallest margin coming down and along the push path: beyond
        `workcell_clearance` from the workcell and beyond the planner's min_clearance from the sensed
        obstacles (m; negative at the first pose where it is not clear)."""
        planner = self.grasps
        length = float(np.linalg.norm(push.T_world_end[:3, 3] - push.T_world_start[:3, 3]))
        margin = np.inf
        for s in np.append(np.arange(0.0, length, self.config.path_step), length):
            T = push.T_world_start.copy()
            T[:3, 3] += push.direction * s
            workcell = workcell_gap(planner, T, around.hand_obstacles) - self.config.workcell_clearance
            if workcell < 0:
                return workcell
            sensed = sensed_gap(planner, around.sensed, T) - planner.config.min_clearance
            if sensed < 0:
                return sensed
            margin = min(margin, workcell, sensed)
        return float(margin)

    def _reachable(self, push: Push) -> bool:
        """The arm makes the controller's way in to the start and the push along it
        (`ArmDryRun.way_in`), clear of the bin at the start and the end."""
        arm, arm_clear = self.grasps.arm, self.grasps.arm_clear
        if arm.way_in(push.T_world_above, push.T_world_start, arm_clear) is None:
            return False
        length = float(np.linalg.norm(push.T_world_end[:3, 3] - push.T_world_start[:3, 3]))
        return arm.move(push.T_world_end, push.duration(length)) and arm_clear(arm.ik.q_arm)


def _end(push: Push) -> tuple:
    """Where a push leaves the part, as a key (either wrist turn of one push ends the same)."""
    angle = round(float(np.arctan2(push.direction[1], push.direction[0])), 6)
    return angle, push.lateral, push.travel, push.on_top


def _wall_room(points: np.ndarray, bin_config) -> float:
    """m from these points to the nearest wall (negative: beyond it)."""
    half = np.array(bin_config.inner_size[:2]) / 2
    return float((half - np.abs(points[:, :2] - np.array(bin_config.center_xy))).min())


def _into_wall(surface: np.ndarray, d: np.ndarray, travel: float, bin_config, step: float = 0.01) -> bool:
    """Whether sliding the object `travel` along `d` drives it into a wall (nearer than it is, by more
    than a millimetre, once nearer than 5 mm): a push the simulation could only resolve by launching it."""
    now = _wall_room(surface, bin_config)
    floor = min(PushConfig.object_margin, now - 0.001)
    return any(
        _wall_room(surface + d * s, bin_config) < floor
        for s in np.append(np.arange(step, travel, step), travel)
    )


def _room_at(points: np.ndarray, sensed: SensedObstacles, bin_config) -> float:
    """m from these points of the object to the nearest wall or sensed neighbour."""
    return min(_wall_room(points, bin_config), float(sensed.clearance(points).min()))


def _hand_poses(d: np.ndarray, tcp: np.ndarray) -> list[np.ndarray]:
    """The fingers-down TCP poses at `tcp` with the closed fingers' broad side facing the push (closing
    axis across it): the wrist turned either way, the one with the hand's x toward +x first."""
    down = np.array([0.0, 0.0, -1.0])
    poses = []
    for x in (d, -d):
        y = np.cross(down, x)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, y, down])
        T[:3, 3] = tcp
        poses.append(T)
    return sorted(poses, key=lambda T: -T[0, 0])


def _contact_offset(points_xy: np.ndarray, d: np.ndarray, half_width: float) -> float:
    """How far behind the origin of `points_xy` (along -d) the hand, coming along the line through that
    origin, first meets the part: the nearest of its points within the hand's half width of that line
    (all of them if none is: a part with a hole there)."""
    along = points_xy @ d
    across = np.abs(points_xy @ np.array([-d[1], d[0]]))
    band = across <= half_width
    return float((along[band] if band.any() else along).min())
