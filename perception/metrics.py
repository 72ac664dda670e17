"""BOP pose-error metrics and recall/AR aggregation.

Definitions follow the BOP challenge (Hodan et al., BOP 2019/2020):
- ADD: mean distance of model points under the two poses; ADD-S: mean closest-point distance.
- MSSD: max distance over model vertices, minimised over the object's symmetries.
- MSPD: max 2D reprojection distance (pixels), minimised over the symmetries.
- VSD: visible surface discrepancy on distance images rendered from the model, misalignment tolerance
  delta, step cost with tau (fractions of the diameter).
AR_x = mean recall over the threshold set of x; AR = mean(AR_VSD, AR_MSSD, AR_MSPD).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from binpick.objects.model import ObjectModel
from binpick.sim.camera import project

MSSD_THRESHOLDS = np.arange(0.05, 0.51, 0.05)  # x diameter
MSPD_THRESHOLDS = np.arange(5, 51, 5, dtype=np.float64)  # pixels at 640 px width
VSD_TAUS = np.arange(0.05, 0.51, 0.05)  # x diameter
VSD_THRESHOLDS = np.arange(0.05, 0.51, 0.05)
VSD_DELTA = 0.015  # metres


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


def add(T_est: np.ndarray, T_gt: np.ndarray, points: np.ndarray) -> float:
    """Average distance of corresponding model points (metres)."""
    return float(
        np.linalg.norm(transform_points(T_est, points) - transform_points(T_gt, points), axis=1).mean()
    )


def adds(T_est: np.ndarray, T_gt: np.ndarray, points: np.ndarray) -> float:
    """Average distance from each ground-truth point to the closest estimated point (metres)."""
    distances, _ = cKDTree(transform_points(T_est, points)).query(transform_points(T_gt, points), k=1)
    return float(distances.mean())


def rotation_error_deg(R_est: np.ndarray, R_gt: np.ndarray) -> float:
    cos = (np.trace(R_est @ R_gt.T) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def translation_error(t_est: np.ndarray, t_gt: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(t_est) - np.asarray(t_gt)))


def mssd(T_est: np.ndarray, T_gt: np.ndarray, points: np.ndarray, symmetries: np.ndarray) -> float:
    """Maximum symmetry-aware surface distance (metres)."""
    estimated = transform_points(T_est, points)
    best = np.inf
    for sym in symmetries:
        best = min(
            best, float(np.linalg.norm(estimated - transform_points(T_gt @ sym, points), axis=1).max())
        )
    return best


def mspd(
    T_est: np.ndarray, T_gt: np.ndarray, points: np.ndarray, symmetries: np.ndarray, K: np.ndarray
) -> float:
    """Maximum symmetry-aware projection distance (pixels)."""
    estimated = project(transform_points(T_est, points), K)
    best = np.inf
    for sym in symmetries:
        truth = project(transform_points(T_gt @ sym, points), K)
        best = min(best, float(np.linalg.norm(estimated - truth, axis=1).max()))
    return best


def depth_to_distance(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Distance from the optical centre per pixel (BOP's VSD works on distance images)."""
    height, width = depth.shape
    cols, rows = np.meshgrid(np.arange(width), np.arange(height))
    scale = np.sqrt(((cols - K[0, 2]) / K[0, 0]) ** 2 + ((rows - K[1, 2]) / K[1, 1]) ** 2 + 1)
    return depth * scale


class DepthRenderer:
    """Depth images of one model at given poses, by ray casting (open3d Embree): no GL context needed."""

    def __init__(self, model: ObjectModel) -> None:
        import open3d as o3d

        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(model.vertices.astype(np.float32), model.faces.astype(np.uint32))
        self._o3d = o3d
        lo, hi = model.vertices.min(axis=0), model.vertices.max(axis=0)
        self._corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )

    def render(self, T_cam_obj: np.ndarray, K: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """Depth (metres, 0 = background) of the model seen from the camera, full image size."""
        height, width = shape
        T_obj_cam = np.linalg.inv(T_cam_obj)
        # Restrict the rays to the projected bounding box of the model.
        corners = transform_points(T_cam_obj, self._corners)
        depth = np.zeros(shape, dtype=np.float32)
        if np.any(corners[:, 2] <= 1e-6):
            c0, r0, c1, r1 = 0, 0, width, height
        else:
            uv = project(corners, K)
            c0, r0 = np.floor(uv.min(axis=0)).astype(int) - 1
            c1, r1 = np.ceil(uv.max(axis=0)).astype(int) + 2
            c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, width), min(r1, height)
        if c1 <= c0 or r1 <= r0:
            return depth
        cols, rows = np.meshgrid(np.arange(c0, c1), np.arange(r0, r1))
        rays_cam = np.stack(
            [(cols - K[0, 2]) / K[0, 0], (rows - K[1, 2]) / K[1, 1], np.ones_like(cols, float)], -1
        )
        directions = rays_cam.reshape(-1, 3) @ T_obj_cam[:3, :3].T
        origins = np.broadcast_to(T_obj_cam[:3, 3], directions.shape)
        rays = self._o3d.core.Tensor(np.hstack([origins, directions]).astype(np.float32))
        t_hit = self._scene.cast_rays(rays)["t_hit"].numpy().reshape(rows.shape)
        t_hit[~np.isfinite(t_hit)] = 0.0
        depth[r0:r1, c0:c1] = t_hit  # direction has unit z in the camera frame, so t is the depth
        return depth


def visibility_mask(depth_test: np.ndarray, depth_model: np.ndarray, delta: float) -> np.ndarray:
    """BOP19 visibility: model pixels not behind the test surface by more than delta (or no test depth)."""
    difference = depth_model - depth_test
    return ((difference <= delta) | (depth_test == 0)) & (depth_model > 0)


def vsd(
    depth_est: np.ndarray,
    depth_gt: np.ndarray,
    depth_test: np.ndarray,
    K: np.ndarray,
    diameter: float,
    taus: np.ndarray = VSD_TAUS,
    delta: float = VSD_DELTA,
) -> np.ndarray:
    """VSD errors, one per tau (fractions of the diameter), with the step cost."""
    dist_test = depth_to_distance(depth_test, K)
    dist_gt = depth_to_distance(depth_gt, K)
    dist_est = depth_to_distance(depth_est, K)
    visib_gt = visibility_mask(dist_test, dist_gt, delta)
    visib_est = visibility_mask(dist_test, dist_est, delta) | (visib_gt & (dist_est > 0))
    union = visib_gt | visib_est
    inter = visib_gt & visib_est
    union_count = int(union.sum())
    if union_count == 0:
        return np.ones(len(taus))
    complement = union_count - int(inter.sum())
    distances = np.abs(dist_gt[inter] - dist_est[inter]) / diameter
    return np.array([(np.count_nonzero(distances >= tau) + complement) / union_count for tau in taus])


@dataclass
class PoseErrors:
    """All pose errors of one estimate against its ground truth (metres, pixels, degrees)."""

    add: float
    adds: float
    mssd: float
    mspd: float
    vsd: np.ndarray  # per tau
    rotation_deg: float  # smallest over the symmetries (continuous ones in 10 deg steps)
    translation_m: float
    diameter: float
    symmetric: bool
    # smallest over the shape's own symmetries too (a box upside down, a can about its axis): what a grasp
    # cares about; None when the context has no geometric symmetries
    rotation_geometric_deg: float | None = None

    @property
    def add_or_adds(self) -> float:
        """ADD for asymmetric objects, ADD-S for symmetric ones (the usual ADD(-S))."""
        return self.adds if self.symmetric else self.add

    @property
    def add_01d(self) -> bool:
        return self.add_or_adds < 0.1 * self.diameter

    def recalls(self, image_width: int = 640) -> tuple[float, float, float]:
        """This estimate's recall of VSD, MSSD and MSPD over the BOP thresholds (its share of the AR)."""
        mspd_thresholds = MSPD_THRESHOLDS * (image_width / 640.0)
        return (
            float(np.mean(self.vsd[:, None] < VSD_THRESHOLDS[None, :])),
            float(np.mean(self.mssd < MSSD_THRESHOLDS * self.diameter)),
            float(np.mean(self.mspd < mspd_thresholds)),
        )

    def as_dict(self) -> dict[str, float | bool]:
        """Flat figures for logs; `ar` is this estimate's average recall (the mean over targets is the
        BOP AR, at the default 640 px image width)."""
        return {
            "ar": float(np.mean(self.recalls())),
            "add_mm": self.add * 1000,
            "adds_mm": self.adds * 1000,
            "mssd_mm": self.mssd * 1000,
            "mspd_px": self.mspd,
            "vsd_mean": float(np.mean(self.vsd)),
            "rotation_deg": self.rotation_deg,
            **(
                {}
                if self.rotation_geometric_deg is None
                else {"rotation_geometric_deg": self.rotation_geometric_deg}
            ),
            "translation_mm": self.translation_m * 1000,
            "add_01d": self.add_01d,
        }


@dataclass
class ErrorContext:
    """Per-object data the metrics reuse across estimates: sampled vertices, symmetries, a depth renderer."""

    model: ObjectModel
    points: np.ndarray
    symmetries: np.ndarray
    renderer: DepthRenderer = field(repr=False)
    geometric_symmetries: np.ndarray | None = None  # the shape's own (objects.symmetry), when asked for

    @classmethod
    def for_model(cls, model: ObjectModel, max_points: int = 1000, geometric: bool = False) -> ErrorContext:
        """The context of one object; `geometric` also detects the shape's own symmetries (cached on disk)
        for a second rotation error."""
        from binpick.objects.symmetry import geometric_symmetry_transforms

        vertices = model.vertices
        if len(vertices) > max_points:
            index = np.random.default_rng(0).choice(len(vertices), max_points, replace=False)
            vertices = vertices[index]
        declared = model.symmetry_transforms()
        shape = None
        if geometric:
            own = geometric_symmetry_transforms(model.vertices, model.faces, model.mesh_hash)
            shape = np.concatenate([declared, own])
        return cls(model, vertices, declared, DepthRenderer(model), shape)


def pose_errors(
    T_est: np.ndarray,
    T_gt: np.ndarray,
    context: ErrorContext,
    K: np.ndarray,
    depth_test: np.ndarray | None = None,
) -> PoseErrors:
    """Every metric for one estimate; VSD needs the test depth image (all-ones error without it)."""
    points, symmetries = context.points, context.symmetries
    diameter = context.model.diameter
    if depth_test is not None:
        shape = depth_test.shape
        depth_est = context.renderer.render(T_est, K, shape)
        depth_gt = context.renderer.render(T_gt, K, shape)
        vsd_errors = vsd(depth_est, depth_gt, depth_test, K, diameter)
    else:
        vsd_errors = np.ones(len(VSD_TAUS))
    return PoseErrors(
        add=add(T_est, T_gt, points),
        adds=adds(T_est, T_gt, points),
        mssd=mssd(T_est, T_gt, points, symmetries),
        mspd=mspd(T_est, T_gt, points, symmetries, K),
        vsd=vsd_errors,
        # The smallest over the object's symmetries: a can turned about its axis has no rotation error.
        rotation_deg=min(rotation_error_deg(T_est[:3, :3], T_gt[:3, :3] @ S[:3, :3]) for S in symmetries),
        translation_m=translation_error(T_est[:3, 3], T_gt[:3, 3]),
        diameter=diameter,
        symmetric=len(symmetries) > 1,
        rotation_geometric_deg=None
        if context.geometric_symmetries is None
        else min(
            rotation_error_deg(T_est[:3, :3], T_gt[:3, :3] @ S[:3, :3]) for S in context.geometric_symmetries
        ),
    )


@dataclass
class RecallScores:
    """Average recalls over a set of targets (missing estimates count as misses)."""

    ar_vsd: float
    ar_mssd: float
    ar_mspd: float
    add_01d: float
    count: int

    @property
    def ar(self) -> float:
        return (self.ar_vsd + self.ar_mssd + self.ar_mspd) / 3


def recall_scores(errors: list[PoseErrors | None], image_width: int = 640) -> RecallScores:
    """AR_VSD, AR_MSSD, AR_MSPD and ADD(-S)-0.1d recall; None entries are targets with no estimate."""
    count = len(errors)
    if count == 0:
        return RecallScores(0.0, 0.0, 0.0, 0.0, 0)
    vsd_hits = mssd_hits = mspd_hits = add_hits = 0.0
    for error in errors:
        if error is None:
            continue
        vsd, mssd, mspd = error.recalls(image_width)
        vsd_hits, mssd_hits, mspd_hits = vsd_hits + vsd, mssd_hits + mssd, mspd_hits + mspd
        add_hits += float(error.add_01d)
    return RecallScores(vsd_hits / count, mssd_hits / count, mspd_hits / count, add_hits / count, count)
