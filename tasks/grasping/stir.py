"""A stir, for a bin at a dead end: nothing in view has a grasp or a push, with parts still there (a
dense pile whose parts block each other, parts lying the one way the mounted tool cannot take). What
cells do then is disturb the pile: the mounted tool, the closed jaw or the suction cup with its vacuum
off, comes down on free floor beside the pile, low, and sweeps through it, so parts slide apart, turn
and topple into poses a grasp reaches.

Planned from the depth image and the known workcell only: the pile is what the camera sees above the
bin's floor (`sensed.in_bin`); a sweep starts where the tool comes down clear of everything the camera
sees, runs through the pile's highest band of cells along one of `directions`, and stops short of the
wall ahead (the parts it drives need somewhere to go). Its path is checked against the workcell in the
planning scene (the tool proxy along the whole sweep, the arm's way in), not against the parts: the
contact with them is the point. The sweep that covers the most of the pile is made.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from binpick.sim.observation import Observation
from binpick.tasks.grasping.push import Push, PushConfig
from binpick.tasks.grasping.pusher import ToolPlanner, below_tcp, half_breadth, sensed_gap, workcell_gap
from binpick.tasks.grasping.sensed import NoSensorData, SensedObstacles, in_bin, world_points


@dataclass(frozen=True)
class StirConfig:
    """How stirs are planned (lengths in metres)."""

    directions: int = 8  # horizontal sweep directions tried, evenly spaced
    laterals: tuple[float, ...] = (0.0, -0.03, 0.03, -0.06, 0.06)  # m beside the pile's centre, across
    cell: float = 0.01  # m: the pile's occupancy grid
    min_cell_points: int = 3  # readings a cell needs to be part of the pile (a lone noisy one is not)
    floor_margin: float = 0.006  # readings this close above the floor are the floor (as `SensedConfig`)
    tip_height: float = 0.012  # m of the tool's lowest point above the floor along the sweep
    start_gap: float = 0.008  # m between the tool's front and the first part in its band at the start
    start_steps: int = 4  # tries of the start, each 2 cm further back, for one clear of what is seen
    max_travel: float = 0.16  # m the tool sweeps at most
    end_room: float = 0.05  # m the tool's front stops short of the wall ahead
    min_swept_cells: int = 3  # a sweep through fewer cells of the pile is not worth the motion
    workcell_clearance: float = PushConfig.workcell_clearance  # the tool from the bin along the sweep
    speed: float = 0.1  # m/s of the tool along the sweep
    path_step: float = 0.01  # m between the tool poses checked along the sweep
    max_reach_checks: int = 6  # of the best clear sweeps, the arm's reach is checked for this many


@dataclass
class StirPlan:
    """A planned stir (a `Push` of kind stir), or why there is none."""

    stir: Push | None
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.stir is not None


class StirPlanner:
    """Plans stirs with the mounted tool's planner (its proxy, workcell and arm)."""

    def __init__(self, config: StirConfig | None = None) -> None:
        self.config = config or StirConfig()

    def plan(self, planner: ToolPlanner, observation: Observation) -> StirPlan:
        """The sweep through the pile the camera sees that covers most of it, clear of the workcell and
        reachable, or why there is none."""
        c, bin_config = self.config, planner.planning.bin
        depth = np.asarray(observation.depth)
        valid = np.isfinite(depth) & (depth > 0)
        if not valid.any():
            return StirPlan(None, "the depth image holds no valid reading to stir from")
        points = world_points(observation, valid, 2)
        points = points[in_bin(points, bin_config, c.floor_margin, 0.003)]
        pile = _cells(points, c.cell, c.min_cell_points)
        if len(pile) < c.min_swept_cells:
            return StirPlan(None, "the camera sees no pile in the bin to stir")
        try:
            sensed = SensedObstacles.everything(observation, bin_config, planner.config.sensed)
        except NoSensorData as why:
            return StirPlan(None, str(why))
        planner.use_proxy()
        try:
            options = self._options(planner, pile, sensed)
            if not options:
                return StirPlan(None, "no sweep through the pile starts on free floor clear of the bin")
            for stir in sorted(options, key=lambda s: -s.score)[: c.max_reach_checks]:
                if self._reachable(planner, stir):
                    return StirPlan(stir)
        finally:
            planner.planning.park_proxy()
        return StirPlan(
            None, f"the arm reaches none of the {min(len(options), c.max_reach_checks)} best sweeps"
        )

    def _options(
        self,
        planner: ToolPlanner,
        pile: np.ndarray,
        sensed: SensedObstacles,
    ) -> list[Push]:
        """Every sweep clear of the workcell, each scored by the cells of the pile its band covers."""
        c, bin_config = self.config, planner.planning.bin
        half_across, half_along = half_breadth(planner)
        half_across = half_along = max(half_across, half_along)  # the hand turns either way
        centre = pile.mean(axis=0)
        half = np.array(bin_config.inner_size[:2]) / 2
        middle = np.array(bin_config.center_xy)
        tip_z = bin_config.floor_z + c.tip_height + below_tcp(planner)
        obstacles = list(planner.planning.static_geoms)  # the workcell only: the parts are to be met
        options = []
        for angle in np.arange(c.directions) * 2 * np.pi / c.directions:
            d = np.array([np.cos(angle), np.sin(angle)])
            across = np.array([-d[1], d[0]])
            for lateral in c.laterals:
                origin = centre + across * lateral
                rel = pile - origin
                band = np.abs(rel @ across) <= half_across + c.cell / 2
                if np.count_nonzero(band) < c.min_swept_cells:
                    continue
                along = rel[band] @ d
                # how far along d the tool's front may go before end_room from the wall ahead
                limit = _to_wall(origin, d, middle, half) - c.end_room - half_along
                first = float(along.min()) - c.cell / 2 - c.start_gap - half_along
                for k in range(c.start_steps):
                    s0 = first - 0.02 * k
                    s1 = min(limit, s0 + c.max_travel)
                    swept = int(np.count_nonzero((along >= s0 - half_along) & (along <= s1 + half_along)))
                    if s1 - s0 < 0.03 or swept < c.min_swept_cells:
                        break
                    start = np.array([*(origin + d * s0), tip_z])
                    poses = [
                        T for T in _tool_poses(d, start) if self._clear_start(planner, T, obstacles, sensed)
                    ]
                    if not poses:
                        continue
                    T_start = next(
                        (T for T in poses if self._clear_path(planner, T, d, s1 - s0, obstacles)), None
                    )
                    if T_start is None:
                        continue
                    T_end = T_start.copy()
                    T_end[:2, 3] += d * (s1 - s0)
                    toward_middle = float(d @ (middle - origin)) / max(
                        float(np.linalg.norm(middle - origin)), 1e-9
                    )
                    score = swept + 0.5 * toward_middle
                    direction = np.array([*d, 0.0])
                    options.append(
                        Push(
                            T_start,
                            T_end,
                            direction,
                            s1 - s0,
                            0.0,
                            score,
                            c.speed,
                            lateral=lateral,
                            stir=True,
                        )
                    )
                    break
        return options

    def _clear_start(
        self, planner: ToolPlanner, T: np.ndarray, obstacles: list[int], sensed: SensedObstacles
    ) -> bool:
        """The tool comes down at T clear of the workcell and of everything the camera sees."""
        c = self.config
        if workcell_gap(planner, T, obstacles) < c.workcell_clearance:
            return False
        return sensed_gap(planner, sensed, T) >= planner.config.min_clearance

    def _clear_path(
        self, planner: ToolPlanner, T_start: np.ndarray, d: np.ndarray, length: float, obstacles: list[int]
    ) -> bool:
        """The tool clears the workcell by `workcell_clearance` all along the sweep."""
        c = self.config
        for s in np.append(np.arange(c.path_step, length, c.path_step), length):
            T = T_start.copy()
            T[:2, 3] += d * s
            if workcell_gap(planner, T, obstacles) < c.workcell_clearance:
                return False
        return True

    def _reachable(self, planner: ToolPlanner, stir: Push) -> bool:
        """The arm makes the controller's way in to the sweep's start and the sweep along it."""
        arm = planner.arm
        if arm.way_in(stir.T_world_above, stir.T_world_start, planner.arm_clear) is None:
            return False
        length = float(np.linalg.norm(stir.T_world_end[:3, 3] - stir.T_world_start[:3, 3]))
        return arm.move(stir.T_world_end, stir.duration(length)) and planner.arm_clear(arm.ik.q_arm)


def _cells(points: np.ndarray, cell: float, min_points: int) -> np.ndarray:
    """(K, 2) centres of the horizontal grid cells holding at least `min_points` of these points."""
    if len(points) == 0:
        return np.zeros((0, 2))
    ij, counts = np.unique(np.floor(points[:, :2] / cell).astype(np.int64), axis=0, return_counts=True)
    return (ij[counts >= min_points] + 0.5) * cell


def _to_wall(origin: np.ndarray, d: np.ndarray, middle: np.ndarray, half: np.ndarray) -> float:
    """m from `origin` along `d` to the bin's inner wall."""
    rel = origin - middle
    steps = [((half[i] if d[i] > 0 else -half[i]) - rel[i]) / d[i] for i in range(2) if abs(d[i]) > 1e-9]
    return float(min(steps))


def _tool_poses(d: np.ndarray, tcp: np.ndarray) -> list[np.ndarray]:
    """TCP poses pointing down at `tcp`: the hand's x along the sweep and across it, each either way
    (the jaw's palm is 0.21 m one way and 0.065 m the other; the suction tool's hand is far above)."""
    down = np.array([0.0, 0.0, -1.0])
    d3 = np.array([*d, 0.0])
    across = np.cross(down, d3)
    poses = []
    for x in (d3, -d3, across, -across):
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, np.cross(down, x), down])
        T[:3, 3] = tcp
        poses.append(T)
    return poses
