"""Parallel-jaw antipodal grasps for the Franka hand, sampled on the mesh in the object frame.

A grasp is the pose of the hand's tool centre point (TCP, between the finger pads) in the object frame:
z is the approach direction (from the hand into the object), y the finger closing axis, x = y cross z.
Candidates come from ray casts through the mesh (open3d's Embree scene); a pair of contacts is kept when
both lie inside the friction cone of the closing line, the width fits the hand, a box proxy of the open
hand does not intersect the object's surface, and the contacts hold on the object's collision parts too
(the convex decomposition the simulation's fingers touch).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from binpick.objects import cache, geometry
from binpick.sim.panda import HULL_BOXES, PANDA_HAND, HandGeometry, hand_boxes

if TYPE_CHECKING:
    from binpick.objects.model import ObjectModel

GRASP_VERSION = "antipodal-v11"
MIN_GRASPS = 100  # below this, sample harder
MAX_SLIDE = 0.012  # m; see GraspSet.slides
# Grasps narrower than this must hold on a surface reaching 2 x SLIDE_STEP both ways along the approach
# from the contacts: a bowl's wall, not the thin lip of a can's lid (which the pads slip off).
THIN_WIDTH = 0.012
SLIDE_STEP = 0.004
MIN_GRASPS_GRASPABLE = 20  # below this, the object is marked not graspable (its grasps are kept)


@dataclass(frozen=True)
class GraspSet:
    """Grasps in the object frame, best first."""

    poses: np.ndarray  # (N, 4, 4) T_obj_tcp
    widths: np.ndarray  # (N,) distance between the two contacts, metres
    scores: np.ndarray  # (N,) quality in [0, 1]
    # (N,) how far (m, up to MAX_SLIDE) each grasp can move back along its approach with both contacts
    # still on the surface: on a box's side faces a grasp can be made higher up, away from the floor.
    slides: np.ndarray | None = None  # None: no slide (zeros)
    # (N,) the same, where a convex surface may curve away under the pads (BULGE_SLOPE): how far the
    # contacts stay under them. Only a grasp's fingertip variant at the floor moves back over a bulge;
    # the other shallower variants keep to faces that stay flat (a can's side picked 4 mm back missed
    # with a 3.5 mm pose error).
    bulges: np.ndarray | None = None  # None: as `slides`

    def __post_init__(self) -> None:
        if self.slides is None:
            object.__setattr__(self, "slides", np.zeros(len(self.poses)))
        if self.bulges is None:
            object.__setattr__(self, "bulges", self.slides)

    def __len__(self) -> int:
        return len(self.poses)


def _in_any_box(points: np.ndarray, boxes: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """points: (G, P, 3) in each grasp's TCP frame -> (G,) whether any point is inside any box."""
    x, y, z = (np.ascontiguousarray(points[..., axis]) for axis in range(3))  # axis-major: ~10x faster
    hit = np.zeros(points.shape[0], dtype=bool)
    for lo, hi in boxes:
        inside = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]) & (z >= lo[2]) & (z <= hi[2])
        hit |= inside.any(axis=1)
    return hit


def _frames(centers: np.ndarray, closing: np.ndarray, approaches: np.ndarray) -> np.ndarray:
    poses = np.tile(np.eye(4), (len(centers), 1, 1))
    x_axis = np.cross(closing, approaches)
    poses[:, :3, 0] = x_axis
    poses[:, :3, 1] = closing
    poses[:, :3, 2] = approaches
    poses[:, :3, 3] = centers
    return poses


@dataclass
class _ContactPairs:
    """Antipodal contact pairs: first contacts, closing directions, widths and friction-cone quality."""

    points: np.ndarray  # (K, 3) first contacts
    closing: np.ndarray  # (K, 3) unit closing directions (from the first contact into the object)
    widths: np.ndarray  # (K,) distance to the second contact
    quality: np.ndarray  # (K,) friction-cone margin in [0, 1]

    @property
    def centres(self) -> np.ndarray:
        return self.points + self.closing * (self.widths[:, None] / 2)


def _contact_pairs(
    model: ObjectModel, raycaster: object, rng: np.random.Generator, n_contacts: int, hand: HandGeometry
) -> _ContactPairs | None:
    """Surface points, closing rays through the object inside half the friction cone, and the exit
    points they hit: pairs whose width fits the hand and whose both normals lie in the cone."""
    import open3d as o3d

    points, normals, _ = geometry.sample_surface(model.vertices, model.faces, n_contacts, rng)
    cos_cone = np.cos(np.arctan(hand.friction))
    # Perturb the closing direction inside half the friction cone so grasps are not all on-normal.
    tilt = rng.normal(size=(n_contacts, 3)) * np.tan(np.arctan(hand.friction) / 2) / np.sqrt(3)
    direction = -normals + tilt - np.sum(tilt * -normals, axis=1, keepdims=True) * -normals
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    origins = points + direction * 1e-5
    rays = o3d.core.Tensor(np.hstack([origins, direction]).astype(np.float32))
    hits = raycaster.cast_rays(rays)
    width = hits["t_hit"].numpy().astype(np.float64)
    exit_normals = hits["primitive_normals"].numpy().astype(np.float64)
    ok = np.isfinite(width) & (width >= hand.min_width) & (width <= hand.max_width - 0.006)
    cos_entry = np.sum(direction * -normals, axis=1)
    cos_exit = np.sum(direction * exit_normals, axis=1)  # outward normal at the exit points along the ray
    ok &= (cos_entry >= cos_cone) & (np.abs(cos_exit) >= cos_cone)
    if not ok.any():
        return None
    alignment = np.minimum(cos_entry[ok], np.abs(cos_exit[ok]))
    return _ContactPairs(points[ok], direction[ok], width[ok], (alignment - cos_cone) / (1 - cos_cone))


def _grasp_frames(
    model: ObjectModel, pairs: _ContactPairs, rng: np.random.Generator, approaches_per_pair: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """TCP poses for every pair at evenly spaced approaches perpendicular to the closing axis (random
    phase): (poses, pair index of each pose, score). The score is the friction-cone margin, discounted
    by the distance of the grasp centre from the centroid."""
    d = pairs.closing
    helper = np.where(np.abs(d[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    u = np.cross(d, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(d, u)
    phase = rng.random(len(d))[:, None]
    angles = (np.arange(approaches_per_pair)[None, :] + phase) * (2 * np.pi / approaches_per_pair)
    approach = np.cos(angles)[..., None] * u[:, None] + np.sin(angles)[..., None] * v[:, None]
    pair = np.repeat(np.arange(len(d)), approaches_per_pair)
    centres = pairs.centres[pair]
    poses = _frames(centres, d[pair], approach.reshape(-1, 3))
    offset = np.linalg.norm(centres - model.vertices.mean(axis=0), axis=1) / max(model.diameter / 2, 1e-6)
    return poses, pair, pairs.quality[pair] * (1 - 0.5 * np.clip(offset, 0, 1))


def _hand_clear_of_object(
    model: ObjectModel,
    poses: np.ndarray,
    widths: np.ndarray,
    raycaster: object,
    rng: np.random.Generator,
    hand: HandGeometry,
) -> np.ndarray:
    """Which grasps keep the open hand off the object's surface; thin grasps (< THIN_WIDTH) also need
    a surface reaching 2 x SLIDE_STEP both ways along the approach (a wall, not a lip)."""
    surface, _, _ = geometry.sample_surface(model.vertices, model.faces, 2500, rng)
    # the fingers' cores and the palm (the hull boxes are checked against the workcell only)
    boxes = [box for k, box in enumerate(hand_boxes(hand)) if k not in HULL_BOXES]
    free = np.zeros(len(poses), dtype=bool)
    for start in range(0, len(poses), 512):
        rot, pos = poses[start : start + 512, :3, :3], poses[start : start + 512, :3, 3]
        local = np.matmul(surface[None] - pos[:, None], rot)  # (G, P, 3) in each TCP frame
        free[start : start + 512] = ~_in_any_box(local, boxes)
    thin = free & (widths < THIN_WIDTH)
    if thin.any():
        flipped = poses[thin].copy()
        flipped[:, :3, 2] *= -1  # forward along the approach
        deep = (grasp_slides(model, poses[thin], widths[thin], raycaster, 0.0) >= 2 * SLIDE_STEP) & (
            grasp_slides(model, flipped, widths[thin], raycaster, 0.0) >= 2 * SLIDE_STEP
        )
        free[np.nonzero(thin)[0][~deep]] = False
    return free


def _antipodal_on_collision_parts(
    model: ObjectModel,
    poses: np.ndarray,
    widths: np.ndarray,
    hand: HandGeometry,
    reach: float = 0.02,
    max_bulge: float = 0.010,
    max_sink: float = 0.004,
) -> np.ndarray:
    """Which grasps also hold on the object's collision parts (its convex decomposition: what the
    simulation's fingers touch): a ray along the closing axis from `reach` outside each contact meets the
    parts' outer surface at most `max_bulge` outside the mesh's contact (the fingers open 12 mm wider a
    side than the grasp, and close on the hull where it bulges) and at most `max_sink` inside it, inside
    the friction cone. A hull that fills a concavity (the inside of a mug, a ramekin's hollow) puts its
    faces where the mesh's contacts are not: 28 % of a mug's annotated grasps and 18 % of a ramekin's
    fail this."""
    import open3d as o3d

    if len(poses) == 0:
        return np.zeros(0, dtype=bool)
    vertices, faces, offset = [], [], 0
    for part_vertices, part_faces in model.collision_parts:
        vertices.append(part_vertices)
        faces.append(part_faces + offset)
        offset += len(part_vertices)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.concatenate(vertices).astype(np.float32), np.concatenate(faces).astype(np.uint32))
    closing, centre = poses[:, :3, 1], poses[:, :3, 3]
    outside = closing * (widths[:, None] / 2 + reach)
    directions = np.concatenate([closing, -closing])
    rays = np.hstack([np.concatenate([centre - outside, centre + outside]), directions])
    hits = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
    t_hit = hits["t_hit"].numpy().reshape(2, -1)
    facing = np.abs(np.sum(hits["primitive_normals"].numpy() * directions, axis=1)).reshape(2, -1)
    near = (t_hit >= reach - max_bulge) & (t_hit <= reach + max_sink)
    return np.all(near & (facing >= np.cos(np.arctan(hand.friction))), axis=0)


def sample_antipodal_grasps(
    model: ObjectModel,
    rng: np.random.Generator,
    n_contacts: int = 1500,
    approaches_per_pair: int = 8,
    max_grasps: int = 300,
    hand: HandGeometry = PANDA_HAND,
) -> GraspSet:
    """Sample antipodal contact pairs, turn them into hand poses, keep those clear of the object, and
    choose the best spread over approach directions."""
    import open3d as o3d

    empty = GraspSet(np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0))
    raycaster = o3d.t.geometry.RaycastingScene()
    raycaster.add_triangles(model.vertices.astype(np.float32), model.faces.astype(np.uint32))
    pairs = _contact_pairs(model, raycaster, rng, n_contacts, hand)
    if pairs is None:
        return empty
    poses, pair, score = _grasp_frames(model, pairs, rng, approaches_per_pair)
    widths = pairs.widths[pair]
    clear = _hand_clear_of_object(model, poses, widths, raycaster, rng, hand)
    clear[clear] = _antipodal_on_collision_parts(model, poses[clear], widths[clear], hand)
    candidates = np.nonzero(clear)[0]
    if len(candidates) == 0:
        return empty
    chosen = candidates[_diverse_best(poses[candidates, :3, 2], score[candidates], max_grasps)]
    slides = grasp_slides(model, poses[chosen], widths[chosen], raycaster, bulge_slope=0.0)
    bulges = grasp_slides(model, poses[chosen], widths[chosen], raycaster)
    return GraspSet(
        poses=poses[chosen], widths=widths[chosen], scores=score[chosen], slides=slides, bulges=bulges
    )


def _raycasting_scene(model: ObjectModel) -> object:
    return geometry.raycasting_scene(model.vertices, model.faces, model.mesh_hash)


CONTACT_RAY_START = 0.005  # m outside each contact where the rays along the closing axis start
CONTACT_TOLERANCE = 0.0015  # m: a ray hitting this close to where the contact would be is on the surface


# Toward the palm, a convex surface may curve away from the pads by up to this much per metre back (plus
# CONTACT_TOLERANCE) and still count as under them: flat pads close on a bulge's widest line, wherever
# along the pad it lies (a 12 mm shaft recedes 1.5 mm 4 mm above its equator). An edge or a rim, where
# the surface ends, still ends the slide.
BULGE_SLOPE = 0.6


def _contact_rays(
    scene: object, centres: np.ndarray, closing: np.ndarray, widths: np.ndarray, recede: float = 0.0
) -> tuple:
    """Rays from CONTACT_RAY_START outside both contacts of grasps centred at `centres`, along the closing
    axis: ((N,) whether both hit within CONTACT_TOLERANCE of the contacts, or up to `recede` (m) farther,
    (2, N, 3) the hit normals)."""
    import open3d as o3d

    offset = closing * (widths[:, None] / 2 + CONTACT_RAY_START)
    starts = np.concatenate([centres - offset, centres + offset])
    rays = o3d.core.Tensor(np.hstack([starts, np.concatenate([closing, -closing])]).astype(np.float32))
    hits = scene.cast_rays(rays)
    t_hit = hits["t_hit"].numpy().reshape(2, -1)
    offset = t_hit - CONTACT_RAY_START
    on_surface = np.all((offset > -CONTACT_TOLERANCE) & (offset < CONTACT_TOLERANCE + recede), axis=0)
    return on_surface, hits["primitive_normals"].numpy().astype(np.float64).reshape(2, -1, 3)


def grasp_slides(
    model: ObjectModel,
    poses: np.ndarray,
    widths: np.ndarray,
    scene: object | None = None,
    bulge_slope: float = BULGE_SLOPE,
) -> np.ndarray:
    """How far each grasp (T_obj_tcp) can move back along its approach, in SLIDE_STEP steps up to
    MAX_SLIDE, with both contacts still on the surface (a ray from 5 mm outside each contact, along the
    closing axis, hits within 1.5 mm of it, or up to `bulge_slope` x the step farther: a convex surface
    curving away under the pads; 0 for a wall that must stay flat)."""
    scene = scene if scene is not None else _raycasting_scene(model)
    closing, approach, centre = poses[:, :3, 1], poses[:, :3, 2], poses[:, :3, 3]
    slides = np.zeros(len(poses))
    still = np.ones(len(poses), dtype=bool)
    for step in np.arange(SLIDE_STEP, MAX_SLIDE + 1e-9, SLIDE_STEP):
        still &= _contact_rays(scene, centre - approach * step, closing, widths, bulge_slope * step)[0]
        slides[still] = step
    return slides


FLAT_CONTACT_DEG = 4.0  # surface normals this close to the contact's are one flat face under a pad


def faces_flat_toward_palm(
    model: ObjectModel,
    poses: np.ndarray,
    widths: np.ndarray,
    distances: np.ndarray,
    scene: object | None = None,
) -> np.ndarray:
    """(N,) whether both contacts of each grasp (T_obj_tcp) lie on faces that stay flat `distances` (m)
    farther toward the palm: there the surface is within 1.5 mm of the contact's plane and its normal
    within FLAT_CONTACT_DEG of the contact's. A pad moved back so far that the contacts sit near its
    tip still presses a flat face over its length; on a curved surface (a can, a capsule) it presses
    with its end on the slope above the widest line, and the part rolls out as the lift goes (traced:
    the normal leaned 13 deg, then 60)."""
    if len(poses) == 0:
        return np.zeros(0, dtype=bool)
    scene = scene if scene is not None else _raycasting_scene(model)
    closing, approach, centre = poses[:, :3, 1], poses[:, :3, 2], poses[:, :3, 3]
    _, at_contact = _contact_rays(scene, centre, closing, widths)
    on_surface, farther = _contact_rays(scene, centre - approach * distances[:, None], closing, widths)
    same = np.abs(np.sum(at_contact * farther, axis=2)) >= np.cos(np.radians(FLAT_CONTACT_DEG))
    return on_surface & np.all(same, axis=0)


# Approach directions in the object frame that grasps are balanced over: the 6 faces and 8 corners of a
# cube. Without the balance the best-scored grasps can all come from one side, and an object resting on
# that side has no grasp from above.
_APPROACH_BINS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    + [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)],
    dtype=float,
)
_APPROACH_BINS /= np.linalg.norm(_APPROACH_BINS, axis=1, keepdims=True)


def _diverse_best(approaches: np.ndarray, scores: np.ndarray, count: int) -> np.ndarray:
    """Indices of up to `count` grasps, taken best-first from each approach-direction bin in turn."""
    bins = np.argmax(approaches @ _APPROACH_BINS.T, axis=1)
    queues = [
        members[np.argsort(-scores[members], kind="stable")]
        for members in (np.nonzero(bins == b)[0] for b in range(len(_APPROACH_BINS)))
        if len(members)
    ]
    picked: list[int] = []
    depth = 0
    while len(picked) < count and any(depth < len(q) for q in queues):
        round_ = [int(q[depth]) for q in queues if depth < len(q)]
        picked += sorted(round_, key=lambda i: -scores[i])
        depth += 1
    picked = picked[:count]
    return np.array(sorted(picked, key=lambda i: -scores[i]), dtype=np.int64)


def top_grasp_probability(model: ObjectModel, cone_deg: float = 50.0, min_grasps: int = 5) -> float:
    """Probability that the object, dropped on a flat floor, comes to rest in a pose with at least
    `min_grasps` grasps approaching from above within `cone_deg` (trimesh's quasi-static stable poses).
    A flat box wider than the hand's opening (macaroni_and_cheese) scores low: lying flat, it can only be
    grasped from the side."""
    import trimesh

    grasps = jaw_grasps(model)
    if len(grasps) == 0:
        return 0.0
    mesh = trimesh.Trimesh(model.vertices, model.faces, process=False)
    transforms, probabilities = mesh.compute_stable_poses(n_samples=1)
    cos_cone = np.cos(np.radians(cone_deg))
    probability = 0.0
    for transform, p in zip(transforms, probabilities, strict=True):
        down = -(transform[:3, :3] @ grasps.poses[:, :3, 2].T)[2]
        if np.count_nonzero(down >= cos_cone) >= min_grasps:
            probability += float(p)
    return probability / max(float(np.sum(probabilities)), 1e-12)


MIN_TOP_GRASP_PROBABILITY = 0.5  # below this a test object is not pickable from a bin


def why_not_pickable(model: ObjectModel) -> str | None:
    """Why the Panda hand cannot pick the object from a bin (too few grasps, or graspable from above in
    unlikely resting poses only), or None: the split file's `test_not_pickable`."""
    if not jaw_graspable(model):
        return "no parallel-jaw grasp fits the Panda hand"
    if (p := top_grasp_probability(model)) < MIN_TOP_GRASP_PROBABILITY:
        return f"graspable from above in resting poses of probability {p:.2f} only"
    return None


_GRASPS: weakref.WeakKeyDictionary[ObjectModel, GraspSet] = weakref.WeakKeyDictionary()


def jaw_grasps(model: ObjectModel) -> GraspSet:
    """Parallel-jaw antipodal grasps of the Panda hand on `model`, in the object frame (computed once
    per mesh on disk, `object_grasps`, and once per model in memory)."""
    if model not in _GRASPS:
        _GRASPS[model] = object_grasps(model)
    return _GRASPS[model]


def jaw_graspable(model: ObjectModel) -> bool:
    """Whether the hand has enough distinct ways to hold it (a handful of edge grasps is not enough)."""
    return len(jaw_grasps(model)) >= MIN_GRASPS_GRASPABLE


def object_grasps(model: ObjectModel) -> GraspSet:
    """Cached grasps of `model`, seeded by its mesh hash so every machine computes the same set."""
    key = f"{model.mesh_hash}-{GRASP_VERSION}"

    def compute() -> dict[str, np.ndarray]:
        rng = np.random.default_rng(int(model.mesh_hash[:12], 16))
        grasps = sample_antipodal_grasps(model, rng)
        if len(grasps) < MIN_GRASPS:  # few graspable regions: look harder before settling for fewer
            grasps = sample_antipodal_grasps(model, rng, n_contacts=8000, approaches_per_pair=12)
        return {
            "poses": grasps.poses,
            "widths": grasps.widths,
            "scores": grasps.scores,
            "slides": grasps.slides,
            "bulges": grasps.bulges,
        }

    data = cache.cached("grasps", key, compute)
    return GraspSet(
        poses=data["poses"],
        widths=data["widths"],
        scores=data["scores"],
        slides=data["slides"],
        bulges=data["bulges"],
    )
