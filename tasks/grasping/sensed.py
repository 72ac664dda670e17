"""Obstacles as the camera sees them: a height map over the tray from one depth image, everything below
an observed surface occupied (a real planner cannot see under objects), and a distance field for the
hand proxy's clearance.

From the observation an attempt is planned from (depth, K, T_world_cam), with the target's own pixels
(its mask) and the observed points that the *estimated* target model explains left out. The tray, table
and robot are the known workcell: the planner checks them exactly with MuJoCo, so points on the floor,
on the walls' inner faces and outside the tray are left out here. No simulator state is read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from binpick.objects.model import ObjectModel
from binpick.sim.config import BinConfig
from binpick.sim.observation import Observation
from binpick.tasks.errors import PlanningInputError


@dataclass(frozen=True)
class SensedConfig:
    cell: float = 0.004  # m: height-map and voxel size
    floor_margin: float = 0.006  # observed points this close above the floor are the (known) floor
    # ... and points this close inside a wall's inner face, up to the rim, are the (known) wall: the
    # camera sees the faces of the walls that face it, and depth noise puts half of those points just
    # inside (without this a 4 mm phantom wall, as high as the rim, stood inside every wall)
    wall_margin: float = 0.003
    target_margin: float = 0.008  # observed points this close to the estimated target surface are its own
    target_samples: int = 3000  # points sampled on the estimated target surface for that test
    pad: float = 0.04  # free margin around the tray interior (beyond the clearance cap)
    headroom: float = 0.04  # free space above the highest observed point in the voxel grid
    # Cells with no depth reading at all (shadows beside tall objects) take the highest observed
    # surface within this many cells: unknown space is treated as occupied, not as free.
    shadow_fill_cells: int = 2
    # Every this-many-th pixel row and column is used: at 0.65 m a pixel covers ~1 mm, so a 4 mm cell
    # still gets ~4 readings.
    pixel_stride: int = 2
    # A cell is an obstacle only with this many readings above the floor: depth noise (sigma ~1.6 mm at
    # 0.65 m) then raises no false bumps on the floor.
    min_cell_points: int = 2
    # `SensedObstacles.covered`: upward faces (normal within acos(cover_min_up) of up) count as covered
    # where the height map stands cover_margin to cover_reach above them (something lying on the part).
    cover_min_up: float = 0.5
    cover_margin: float = 0.008
    cover_reach: float = 0.06


def check_rigid(T: np.ndarray, name: str = "T_world_cam") -> None:
    """A clear error for a camera pose that is not a rigid transform."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise PlanningInputError(f"{name} must be a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise PlanningInputError(f"{name} is not a rigid transform: its rotation is not orthonormal")
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise PlanningInputError(
            f"{name} is not a rigid transform: last row {T[3].tolist()}, expected [0, 0, 0, 1]"
        )


class NoSensorData(Exception):
    """The observation holds nothing to plan from; the message says what (a NO_REACHABLE_GRASP detail)."""


def world_points(observation: Observation, keep: np.ndarray, stride: int = 1) -> np.ndarray:
    """Depth pixels selected by `keep` (valid ones), every `stride`-th row and column, lifted to the
    world frame: (N, 3) float32."""
    depth = observation.depth[::stride, ::stride]
    keep = keep[::stride, ::stride]
    rows, cols = np.nonzero(keep)
    rows, cols = rows * stride, cols * stride
    z = depth[keep].astype(np.float32)
    K = observation.K
    camera = np.empty((len(z), 3), dtype=np.float32)
    camera[:, 0] = (cols - np.float32(K[0, 2])) * (z / np.float32(K[0, 0]))
    camera[:, 1] = (rows - np.float32(K[1, 2])) * (z / np.float32(K[1, 1]))
    camera[:, 2] = z
    T = observation.T_world_cam.astype(np.float32)
    return camera @ T[:3, :3].T + T[:3, 3]


def in_bin(points: np.ndarray, bin_config: BinConfig, floor_margin: float, wall_margin: float) -> np.ndarray:
    """(N,) bool: which world points lie inside the bin, more than `floor_margin` above its floor and
    more than `wall_margin` from its walls' inner faces below the rim: what is not the known workcell."""
    half = np.array(bin_config.inner_size[:2]) / 2
    offset = np.abs(points[:, :2] - np.array(bin_config.center_xy))
    inside = np.all(offset < half, axis=1) & (points[:, 2] > bin_config.floor_z + floor_margin)
    on_wall = np.any(offset > half - wall_margin, axis=1) & (points[:, 2] <= bin_config.rim_z + floor_margin)
    return inside & ~on_wall


# A segment is taken for a part only where at least PART_SHARE of its depth readings are not the known
# workcell: inside the bin, more than PART_RISE above its floor (twice the depth noise's sigma at the
# camera's 0.66 m: a part 3 mm thick lying flat keeps half its readings) and off its walls. A segment of
# the learned segmenter's over the table outside a tote or over the bare floor covers nothing (traced:
# the attempts on false detections among grey example parts in totes, segment scores 0.20-0.28).
PART_RISE = 0.003
PART_SHARE = 0.2


def covers_part(observation: Observation, mask: np.ndarray, bin_config: BinConfig) -> bool:
    """Whether what the depth image shows under a segment rises from the bin: at least PART_SHARE of its
    valid readings inside the bin, above its floor and off its walls (False for a segment with none)."""
    depth = np.asarray(observation.depth)
    valid = np.asarray(mask, dtype=bool) & np.isfinite(depth) & (depth > 0)
    if not valid.any():
        return False
    points = world_points(observation, valid)
    return float(in_bin(points, bin_config, PART_RISE, PART_RISE).mean()) >= PART_SHARE


@dataclass
class SensedObstacles:
    """Distances (m) from free space to the nearest occupied voxel, on a grid from `origin`."""

    distance: np.ndarray  # (nx, ny, nz)
    origin: np.ndarray  # (3,) world position of voxel (0, 0, 0)'s centre
    cell: float
    heights: np.ndarray  # (nx, ny) top of the occupied column of each cell (world z; floor = free)
    points: int  # observed obstacle points the map was built from

    @classmethod
    def build(
        cls,
        observation: Observation,
        target_mask: np.ndarray,
        model: ObjectModel,
        T_world_obj: np.ndarray,
        bin_config: BinConfig,
        config: SensedConfig | None = None,
    ) -> SensedObstacles:
        """The obstacle model of one observation; raises NoSensorData when there is nothing to plan
        from and PlanningInputError for malformed input."""
        config = config or SensedConfig()
        check_rigid(observation.T_world_cam)
        depth = np.asarray(observation.depth)
        if depth.ndim != 2 or np.asarray(target_mask).shape != depth.shape:
            raise PlanningInputError(
                f"the target mask {np.asarray(target_mask).shape} and the depth image {depth.shape} must be "
                "two images of the same shape"
            )
        valid = np.isfinite(depth) & (depth > 0)
        if not valid.any():
            raise NoSensorData("the depth image holds no valid reading to plan from")
        target_mask = np.asarray(target_mask, dtype=bool)
        if not (valid & target_mask).any():
            raise NoSensorData("the target's mask holds no valid depth reading")
        stride = config.pixel_stride
        observed = world_points(observation, valid, stride)  # everything seen, for the shadow test
        points = observed[~target_mask[::stride, ::stride][valid[::stride, ::stride]]]
        points = _drop_explained(points, model, T_world_obj, config)
        return cls._of_points(points, observed, bin_config, config)

    @classmethod
    def everything(
        cls, observation: Observation, bin_config: BinConfig, config: SensedConfig | None = None
    ) -> SensedObstacles:
        """The obstacle model of everything the camera sees in the bin, no target left out (where a
        tool comes down beside the pile: `tasks.grasping.stir`); raises NoSensorData when the depth
        image holds no valid reading."""
        config = config or SensedConfig()
        check_rigid(observation.T_world_cam)
        depth = np.asarray(observation.depth)
        valid = np.isfinite(depth) & (depth > 0)
        if not valid.any():
            raise NoSensorData("the depth image holds no valid reading to plan from")
        observed = world_points(observation, valid, config.pixel_stride)
        return cls._of_points(observed, observed, bin_config, config)

    @classmethod
    def _of_points(
        cls, points: np.ndarray, observed: np.ndarray, bin_config: BinConfig, config: SensedConfig
    ) -> SensedObstacles:
        """The height map and distance field of the obstacle points (world), the workcell's left out;
        `observed`: everything seen, for the shadow test."""
        floor = bin_config.floor_z
        half = np.array(bin_config.inner_size[:2]) / 2
        centre = np.array(bin_config.center_xy)
        points = points[in_bin(points, bin_config, config.floor_margin, config.wall_margin)]
        lo = centre - half - config.pad
        shape_xy = np.ceil((2 * half + 2 * config.pad) / config.cell).astype(int)
        heights = np.full(shape_xy, floor)
        if len(points):
            ij = np.clip(((points[:, :2] - lo) / config.cell).astype(int), 0, shape_xy - 1)
            np.maximum.at(heights, (ij[:, 0], ij[:, 1]), points[:, 2])
            counts = np.zeros(shape_xy, dtype=np.int64)
            np.add.at(counts, (ij[:, 0], ij[:, 1]), 1)
            heights[counts < config.min_cell_points] = floor  # a lone noisy reading is no obstacle
        heights = _fill_shadows(heights, observed, lo, centre, half, config)
        top = max(float(heights.max()), floor) + config.headroom
        nz = max(2, int(np.ceil((top - floor) / config.cell)))
        z_centres = floor + (np.arange(nz) + 0.5) * config.cell
        occupied = z_centres[None, None, :] < heights[:, :, None]
        if occupied.any():
            free = ndimage.distance_transform_edt(~occupied) * config.cell - config.cell / 2
        else:
            free = np.full(occupied.shape, np.inf)
        # One voxel of "far from everything" around the grid (but not below the floor, which is known):
        # a clipped index then lands there for any point beyond the grid.
        distance = np.pad(free, ((1, 1), (1, 1), (0, 1)), constant_values=np.inf).astype(np.float32)
        origin = np.array([lo[0] - config.cell / 2, lo[1] - config.cell / 2, z_centres[0]])
        return cls(distance, origin, config.cell, heights, len(points))

    def covered(
        self, model: ObjectModel, T_world_obj: np.ndarray, config: SensedConfig | None = None
    ) -> float:
        """The fraction of the estimated part's upward faces that something else the camera sees lies
        on: the height map stands above them by more than `cover_margin` and less than `cover_reach`.
        A part with another resting on it comes up with that one in tow (the load a cup or the fingers
        carry doubles, and the other drags), so a cell picks the one on top first."""
        config = config or SensedConfig()
        points, normals = surface_with_normals(model, config.target_samples)
        R, t = T_world_obj[:3, :3], T_world_obj[:3, 3]
        up = (normals @ R.T)[:, 2] > config.cover_min_up
        if not up.any():
            return 0.0
        world = points[up] @ R.T + t
        # the height map's cell (i, j) spans [lo + i cell, lo + (i + 1) cell), lo = origin + cell / 2
        ij = np.floor((world[:, :2] - self.origin[:2]) / self.cell - 0.5).astype(np.int64)
        inside = np.all((ij >= 0) & (ij < np.array(self.heights.shape)), axis=1)
        above = np.zeros(len(world))
        above[inside] = self.heights[ij[inside, 0], ij[inside, 1]] - world[inside, 2]
        covered = (above > config.cover_margin) & (above < config.cover_reach)
        return float(np.count_nonzero(covered) / len(world))

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance (m) of world points (..., 3) to the nearest occupied voxel's surface (<= 0 inside
        one); points beyond the grid count as far from everything sensed."""
        shape = self.distance.shape
        index = np.rint((points - self.origin) * (1.0 / self.cell)).astype(np.int64)
        np.clip(index, 0, np.array(shape) - 1, out=index)
        flat = (index[..., 0] * shape[1] + index[..., 1]) * shape[2] + index[..., 2]
        return self.distance.ravel()[flat]


def _drop_explained(
    points: np.ndarray, model: ObjectModel, T_world_obj: np.ndarray, config: SensedConfig
) -> np.ndarray:
    """Observed points near the estimated target surface are the target's (its mask may miss edges)."""
    if not len(points):
        return points
    surface = surface_samples(model, config.target_samples) @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]
    reach = model.diameter / 2 + config.target_margin
    near = np.linalg.norm(points - T_world_obj[:3, 3], axis=1) < reach
    if near.any():
        distance, _ = cKDTree(surface).query(points[near], k=1, distance_upper_bound=config.target_margin)
        explained = np.zeros(len(points), dtype=bool)
        explained[np.nonzero(near)[0]] = np.isfinite(distance)
        points = points[~explained]
    return points


_SURFACES: dict[tuple[str, str, int], np.ndarray] = {}
_SURFACES_NORMALS: dict[tuple[str, str, int], tuple[np.ndarray, np.ndarray]] = {}


def surface_with_normals(model: ObjectModel, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded surface points and their outward normals (object frame), memoised by mesh."""
    key = (model.mesh_hash, model.name, n)
    if key not in _SURFACES_NORMALS:
        sample = model.sample_surface(n, np.random.default_rng(1))
        _SURFACES_NORMALS[key] = (sample.points, sample.normals)
    return _SURFACES_NORMALS[key]


def surface_samples(model: ObjectModel, n: int) -> np.ndarray:
    """Seeded surface points of a model (object frame), memoised by mesh."""
    key = (model.mesh_hash, model.name, n)
    if key not in _SURFACES:
        _SURFACES[key] = model.sample_surface(n, np.random.default_rng(0)).points
    return _SURFACES[key]


def _fill_shadows(
    heights: np.ndarray,
    observed: np.ndarray,
    lo: np.ndarray,
    centre: np.ndarray,
    half: np.ndarray,
    config: SensedConfig,
) -> np.ndarray:
    """Cells inside the tray that no depth reading fell into take the highest surface near them."""
    seen = np.zeros(heights.shape, dtype=bool)
    ij = ((observed[:, :2] - lo) / config.cell).astype(int)
    ok = np.all((ij >= 0) & (ij < np.array(heights.shape)), axis=1)
    seen[ij[ok, 0], ij[ok, 1]] = True
    xs = lo[0] + (np.arange(heights.shape[0]) + 0.5) * config.cell
    ys = lo[1] + (np.arange(heights.shape[1]) + 0.5) * config.cell
    in_tray = (np.abs(xs - centre[0])[:, None] < half[0]) & (np.abs(ys - centre[1])[None, :] < half[1])
    unseen = in_tray & ~seen
    if not unseen.any() or config.shadow_fill_cells <= 0:
        return heights
    size = 2 * config.shadow_fill_cells + 1
    filled = ndimage.maximum_filter(heights, size=size, mode="nearest")
    return np.where(unseen, filled, heights)
