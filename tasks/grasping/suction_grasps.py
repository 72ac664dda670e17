"""Suction seals on a mesh, and the suction grasps of an object (its annotation, cached by content).

The seal model follows Dex-Net 3.0's idea of a compliant cup: the lip is a ring of `rim_points` points
of radius `cup_radius` around the contact, cast along the approach onto the surface. A seal forms when
the centre and every rim point land on the part, and the lip's points land within `compliance` of one
another along the approach (the bellows' travel: a plane tilted by atan(compliance / diameter), 15 deg
for the default cup, still seals; an edge, a corner, a sphere smaller than the cup or a strongly
curved patch do not). Whether the vacuum then holds the part is a force question, one model for the
planner and the execution (`load_on_cup`, `hold_margin`): the vacuum's pull against the load's pull,
the lip's friction against its shear and the lip's tipping against its moment about the lip, both from
what the vacuum still presses the lip with.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from binpick.sim.panda import SUCTION, SuctionCupSpec

if TYPE_CHECKING:
    from binpick.objects.model import ObjectModel

GRAVITY = 9.81
SUCTION_VERSION = 4  # bump when the annotation below changes what it finds
CAST_BACK = 0.05  # m behind the lip the rays start from
# A grasp is robust when a lip this much wider seals too: the cup lands a millimetre or so from where it
# was planned (the press, the arm's settle), and a lip on the very edge of a face may not seal there
# (traced: 0.6 mm off a planned patch, one lip point fell on the neighbouring face). Planners try robust
# grasps first; keeping only those refused small faces (validation tote bins: 3 no_seal fewer, 4
# refusals more).
SEAL_MARGIN = 0.002


@dataclass(frozen=True)
class Seal:
    """Whether the cup seals at a contact, and why not (`reason`: "" when it does)."""

    ok: bool
    reason: str
    spread: float  # m: how far apart along the approach the lip's points land (inf: off the part)
    point: np.ndarray  # (3,) the centre's hit (or the aimed point when it misses)
    quality: float = 0.0  # 1 for a flat patch, 0 at the cup's compliance limit (and for no seal)


def _rim(approach: np.ndarray, radius: float, n: int) -> np.ndarray:
    """(n, 3) offsets of the lip around the approach axis."""
    approach = approach / np.linalg.norm(approach)
    helper = np.array([1.0, 0.0, 0.0]) if abs(approach[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(approach, helper)
    u /= np.linalg.norm(u)
    v = np.cross(approach, u)
    angles = np.arange(n) * (2 * np.pi / n)
    return radius * (np.cos(angles)[:, None] * u + np.sin(angles)[:, None] * v)


def raycaster(vertices: np.ndarray, faces: np.ndarray) -> object:
    """An Open3D ray-casting scene of a mesh (for `seals`)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.asarray(vertices, np.float32), np.asarray(faces, np.uint32))
    return scene


def seals(
    scene: object,
    points: np.ndarray,
    approaches: np.ndarray,
    cup: SuctionCupSpec = SUCTION,
) -> list[Seal]:
    """The seal of the cup at each contact `points[i]` (on or near the surface) approached along
    `approaches[i]` (unit, pointing into the surface), on the mesh of `scene` (`raycaster`)."""
    import open3d as o3d

    points = np.atleast_2d(np.asarray(points, np.float64))
    approaches = np.atleast_2d(np.asarray(approaches, np.float64))
    approaches = approaches / np.linalg.norm(approaches, axis=1, keepdims=True)
    n, k = len(points), cup.rim_points + 1
    offsets = np.stack(
        [np.vstack([np.zeros(3), _rim(a, cup.cup_radius, cup.rim_points)]) for a in approaches]
    )
    origins = points[:, None, :] + offsets - approaches[:, None, :] * CAST_BACK  # (n, k, 3)
    rays = np.concatenate([origins, np.broadcast_to(approaches[:, None, :], (n, k, 3))], axis=2)
    hits = scene.cast_rays(o3d.core.Tensor(rays.reshape(-1, 6).astype(np.float32)))
    t = hits["t_hit"].numpy().reshape(n, k).astype(np.float64)
    normals = hits["primitive_normals"].numpy().reshape(n, k, 3)
    results = []
    for i in range(n):
        if not np.isfinite(t[i, 0]) or abs(t[i, 0] - CAST_BACK) > 0.02:
            results.append(Seal(False, "the cup's centre is not on the part", np.inf, points[i]))
            continue
        centre = origins[i, 0] + approaches[i] * t[i, 0]
        if not np.all(np.isfinite(t[i, 1:])):
            missing = int(np.sum(~np.isfinite(t[i, 1:])))
            results.append(
                Seal(False, f"{missing} of {cup.rim_points} lip points fall off the part", np.inf, centre)
            )
            continue
        facing = normals[i] @ approaches[i]  # outward normals face the cup: negative
        spread = float(t[i].max() - t[i].min())
        if np.any(facing > -0.2):
            results.append(Seal(False, "the lip lands on a face turned away from the cup", spread, centre))
        elif spread > cup.compliance:
            results.append(
                Seal(
                    False,
                    f"the surface under the lip is not flat enough ({spread * 1000:.1f} mm of relief, the cup "
                    f"takes {cup.compliance * 1000:.1f} mm)",
                    spread,
                    centre,
                )
            )
        else:
            results.append(Seal(True, "", spread, centre, float(1.0 - spread / max(cup.compliance, 1e-9))))
    return results


@dataclass(frozen=True)
class CupLoad:
    """What the sealed cup carries: the pull along its axis away from the part (tension only: a push is
    the lip pressing on the part), the shear across the axis (N), and the moment about the lip (N m)."""

    pull: float
    shear: float
    moment: float


# The planner's load case: the part accelerating at this (m/s^2) in the worst direction, on top of its
# weight. The controller's lift peaks at its carry limit, 1 m/s^2 (tasks.grasping.motion.MotionLimits;
# 0.4 m/s^2 before those limits); what the execution's weld carried peaked at up to ~2 m/s^2 equivalent
# (the arm's settle, the part leaving the floor): `hold_margin` with this and SUCTION.safety_factor is the
# planning margin over that.
PLANNING_ACCELERATION = 2.0


def load_on_cup(
    mass: float,
    offset: np.ndarray,
    axis: np.ndarray,
    acceleration: np.ndarray | None = None,
) -> CupLoad:
    """The load on the cup of a part of `mass` hanging from it: `offset` (3,) from the lip's centre to the
    part's centre of mass, `axis` (3,) the cup's approach (unit, from the cup into the part), and the
    part's `acceleration` (3,), all in one frame whose z is up (the world's). The cup exerts
    F = m (a + g) on the part, and the moment (com - lip) x F about the lip."""
    a = np.zeros(3) if acceleration is None else np.asarray(acceleration, np.float64)
    force = mass * (a + np.array([0.0, 0.0, GRAVITY]))
    axis = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    along = float(force @ axis)
    return CupLoad(
        pull=max(-along, 0.0),
        shear=float(np.linalg.norm(force - along * axis)),
        moment=float(np.linalg.norm(np.cross(np.asarray(offset, np.float64), force))),
    )


def hold_margin(load: CupLoad, cup: SuctionCupSpec = SUCTION) -> tuple[float, str]:
    """How many times over the vacuum holds `load`, and which limit binds ("pull", "shear", "moment"):
    the largest k with k x pull <= F, k x shear <= friction (F - k x pull) and k x moment <= lip radius
    (F - k x pull), F the vacuum's pull (what the lip keeps pressed on the part resists the shear and
    the tipping). Below 1 the part drops: the execution (`SuctionCup.update`) lets go exactly there,
    and the planner wants `cup.safety_factor` under PLANNING_ACCELERATION."""
    force = cup.vacuum_force
    factors = {
        "pull": force / max(load.pull, 1e-12),
        "shear": cup.friction * force / max(load.shear + cup.friction * load.pull, 1e-12),
        "moment": cup.cup_radius * force / max(load.moment + cup.cup_radius * load.pull, 1e-12),
    }
    binding = min(factors, key=factors.get)
    return float(factors[binding]), binding


def worst_margins(
    mass: float,
    offsets: np.ndarray,
    axes: np.ndarray,
    acceleration: float = PLANNING_ACCELERATION,
    cup: SuctionCupSpec = SUCTION,
) -> np.ndarray:
    """(N,) the smallest `hold_margin` of a part hanging from the cup at each of N grasps (`offsets`
    (N, 3) from the lip to the centre of mass, `axes` (N, 3) the cup's approach; world frame, z up) over
    accelerations of magnitude `acceleration` up, sideways (8 directions) and none: the planner's load
    case, `load_on_cup` and `hold_margin` for every grasp at once."""
    offsets = np.atleast_2d(np.asarray(offsets, np.float64))
    axes = np.atleast_2d(np.asarray(axes, np.float64))
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.arange(8) * (np.pi / 4)
    directions = np.vstack(
        [np.zeros(3), [0.0, 0.0, 1.0], np.column_stack([np.cos(angles), np.sin(angles), np.zeros(8)])]
    )
    force = mass * (acceleration * directions + np.array([0.0, 0.0, GRAVITY]))  # (D, 3)
    along = axes @ force.T  # (N, D)
    pull = np.maximum(-along, 0.0)
    shear = np.linalg.norm(force[None] - along[..., None] * axes[:, None], axis=2)
    moment = np.linalg.norm(np.cross(offsets[:, None], force[None]), axis=2)
    f = cup.vacuum_force
    factors = np.minimum.reduce(
        [
            f / np.maximum(pull, 1e-12),
            cup.friction * f / np.maximum(shear + cup.friction * pull, 1e-12),
            cup.cup_radius * f / np.maximum(moment + cup.cup_radius * pull, 1e-12),
        ]
    )
    return factors.min(axis=1)


def centre_of_mass(model: ObjectModel) -> np.ndarray:
    """The part's centre of mass in its frame: the volume-weighted centroid of its convex collision
    parts, each of uniform density, as the simulation's body has it (the hull's centroid when the parts
    are missing or degenerate)."""
    import trimesh

    centres, volumes = [], []
    for vertices, faces in model.collision_parts:
        hull = trimesh.Trimesh(vertices, faces, process=False).convex_hull
        if hull.volume > 1e-12:
            centres.append(hull.center_mass)
            volumes.append(hull.volume)
    if volumes:
        return np.average(np.array(centres), axis=0, weights=np.array(volumes))
    return np.asarray(trimesh.Trimesh(model.vertices, model.faces, process=False).convex_hull.center_mass)


def _cup_down(approach: np.ndarray) -> np.ndarray:
    """A rotation taking `approach` to straight down (0, 0, -1)."""
    from scipy.spatial.transform import Rotation

    rotation, _ = Rotation.align_vectors([[0.0, 0.0, -1.0]], [approach])
    return rotation.as_matrix()


@dataclass
class SuctionSet:
    """Suction grasps of an object in its own frame: contact points, approach directions (into the
    surface), seal quality and hold margin, best first."""

    points: np.ndarray  # (N, 3)
    approaches: np.ndarray  # (N, 3)
    quality: np.ndarray  # (N,) seal quality in [0, 1]
    margins: np.ndarray  # (N,) hold margin (>= SUCTION.safety_factor for every kept grasp)
    robust: np.ndarray  # (N,) bool: a lip SEAL_MARGIN wider seals there too

    def __len__(self) -> int:
        return len(self.points)


def sample_suction_grasps(
    model: ObjectModel, rng: np.random.Generator, n: int = 3000, cup: SuctionCupSpec = SUCTION
) -> SuctionSet:
    """Surface points with their normals (area-uniform), kept where the cup seals and the vacuum holds
    the part with the safety factor (and whether a lip SEAL_MARGIN wider seals too); the weight's centre
    is the hull's centroid."""
    sample = model.sample_surface(n, rng)
    scene = raycaster(model.vertices, model.faces)
    approaches = -sample.normals
    found = seals(scene, sample.points, approaches, cup)
    wider = seals(scene, sample.points, approaches, replace(cup, cup_radius=cup.cup_radius + SEAL_MARGIN))
    centre = centre_of_mass(model)
    keep, quality, margins, points = [], [], [], []
    for i, seal in enumerate(found):
        if not seal.ok:
            continue
        # hanging straight below the cup (its approach straight down): the planner checks the tilt
        offset = _cup_down(approaches[i]) @ (centre - seal.point)
        margin = float(worst_margins(model.mass, offset, [0.0, 0.0, -1.0], cup=cup)[0])
        if margin < cup.safety_factor:
            continue
        keep.append(i)
        quality.append(seal.quality)
        margins.append(margin)
        points.append(seal.point)
    if not keep:
        return SuctionSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(0, bool))
    order = np.argsort(-(np.array(quality) + 0.1 * np.minimum(np.array(margins), 5.0)), kind="stable")
    return SuctionSet(
        points=np.array(points)[order],
        approaches=approaches[keep][order],
        quality=np.array(quality)[order],
        margins=np.array(margins)[order],
        robust=np.array([wider[i].ok for i in keep])[order],
    )


def object_suction_grasps(model: ObjectModel, cup: SuctionCupSpec = SUCTION) -> SuctionSet:
    """Cached suction grasps of `model` for `cup`, seeded by its mesh hash (every machine computes the
    same set)."""
    import hashlib

    from binpick.objects import cache

    cup_key = hashlib.sha256(repr(cup).encode()).hexdigest()[:12]  # another cup, another annotation
    key = f"{model.mesh_hash}-{SUCTION_VERSION}-{cup_key}-{model.mass:.4f}"

    def compute() -> dict[str, np.ndarray]:
        found = sample_suction_grasps(model, np.random.default_rng(int(model.mesh_hash[:12], 16)), cup=cup)
        return {
            "points": found.points,
            "approaches": found.approaches,
            "quality": found.quality,
            "margins": found.margins,
            "robust": found.robust,
        }

    data = cache.cached("suction", key, compute)
    return SuctionSet(data["points"], data["approaches"], data["quality"], data["margins"], data["robust"])
