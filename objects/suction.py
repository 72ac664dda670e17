"""Suction seals on a mesh, and the suction grasps of an object (its annotation, cached by content).

The seal model follows Dex-Net 3.0's idea of a compliant cup: the lip is a ring of `rim_points` points
of radius `cup_radius` around the contact, cast along the approach onto the surface. A seal forms when
the centre and every rim point land on the part, and the lip's points land within `compliance` of one
another along the approach (the bellows' travel: a plane tilted by atan(compliance / diameter), 15 deg
for the default cup, still seals; an edge, a corner, a sphere smaller than the cup or a strongly
curved patch do not). Whether the vacuum then holds the part is a force question
(`hold_margin`): the cup's pull against the part's weight and lift acceleration, and the moment of the
weight about the lip when the contact is off the centre of mass.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from binpick.sim.panda import SUCTION, SuctionCupSpec

if TYPE_CHECKING:
    from binpick.objects.model import ObjectModel

GRAVITY = 9.81
SUCTION_VERSION = 3  # bump when the annotation below changes what it finds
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


def hold_margin(
    mass: float,
    lever: float,
    acceleration: float = 2.0,
    cup: SuctionCupSpec = SUCTION,
) -> float:
    """How many times over the vacuum holds the part hanging from the cup: min of the vacuum's pull against
    the weight under the lift's `acceleration` (m/s^2) and of the lip's tipping moment, (pull left after the
    load) x cup radius, against the weight's moment at `lever` (m, from the cup's axis to the centre of
    mass). Below 1 the part drops."""
    load = mass * (GRAVITY + acceleration)
    pull = cup.vacuum_force / max(load, 1e-9)
    moment = max(cup.vacuum_force - load, 0.0) * cup.cup_radius / max(load * lever, 1e-9)
    return float(min(pull, moment))


def centre_of_mass(model: ObjectModel) -> np.ndarray:
    """The centroid of the part's convex hull (uniform density), in its frame."""
    import trimesh

    return np.asarray(trimesh.Trimesh(model.vertices, model.faces, process=False).convex_hull.center_mass)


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
        offset = centre - seal.point
        lever = float(np.linalg.norm(offset - (offset @ approaches[i]) * approaches[i]))
        margin = hold_margin(model.mass, lever, cup=cup)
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


def object_suction_grasps(model: ObjectModel) -> SuctionSet:
    """Cached suction grasps of `model`, seeded by its mesh hash (every machine computes the same set)."""
    import hashlib

    from binpick.objects import cache

    cup = hashlib.sha256(repr(SUCTION).encode()).hexdigest()[:12]  # another cup, another annotation
    key = f"{model.mesh_hash}-{SUCTION_VERSION}-{cup}-{model.mass:.4f}"

    def compute() -> dict[str, np.ndarray]:
        found = sample_suction_grasps(model, np.random.default_rng(int(model.mesh_hash[:12], 16)))
        return {
            "points": found.points,
            "approaches": found.approaches,
            "quality": found.quality,
            "margins": found.margins,
            "robust": found.robust,
        }

    data = cache.cached("suction", key, compute)
    return SuctionSet(data["points"], data["approaches"], data["quality"], data["margins"], data["robust"])
