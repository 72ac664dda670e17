"""Small geometry helpers on meshes: hashing, diameter, surface sampling, texture lookup."""

from __future__ import annotations

import hashlib

import numpy as np
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.distance import cdist, pdist


def mesh_hash(vertices: np.ndarray, faces: np.ndarray) -> str:
    """Content hash of a mesh's geometry (vertices rounded to 0.01 mm, faces), hex sha256."""
    digest = hashlib.sha256()
    digest.update(np.round(np.asarray(vertices, dtype=np.float64) * 1e5).astype(np.int64).tobytes())
    digest.update(np.asarray(faces, dtype=np.int64).tobytes())
    return digest.hexdigest()


def same_shape(a: np.ndarray, b: np.ndarray, tolerance: float = 5e-4) -> bool:
    """Whether two vertex sets (metres) are the same shape up to a translation and vertex order, within
    `tolerance`: what survives re-export of a mesh to another file format or unit (hashes do not)."""
    from scipy.spatial import cKDTree

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if np.abs(np.ptp(a, axis=0) - np.ptp(b, axis=0)).max() > tolerance:
        return False
    a = a - (a.min(axis=0) + a.max(axis=0)) / 2
    b = b - (b.min(axis=0) + b.max(axis=0)) / 2
    return bool(cKDTree(b).query(a)[0].max() <= tolerance and cKDTree(a).query(b)[0].max() <= tolerance)


def hull_vertices(vertices: np.ndarray) -> np.ndarray:
    """Vertices of the convex hull (all vertices if the hull is degenerate)."""
    try:
        return vertices[ConvexHull(vertices).vertices]
    except (QhullError, ValueError):
        return vertices


def diameter(vertices: np.ndarray) -> float:
    """Largest distance between two vertices (BOP's object diameter), in the vertices' unit."""
    points = hull_vertices(np.asarray(vertices, dtype=np.float64))
    if len(points) < 2:
        return 0.0
    if len(points) <= 4096:
        return float(pdist(points).max())
    # many hull vertices (a fine scan): the same maximum, in blocks of rows of bounded memory
    rows = max(1, 4_000_000 // len(points))
    return float(max(cdist(points[i : i + rows], points).max() for i in range(0, len(points), rows)))


def face_areas_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-face area and unit normal (zero normal for degenerate faces)."""
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    normals = np.divide(cross, norm[:, None], out=np.zeros_like(cross), where=norm[:, None] > 0)
    return 0.5 * norm, normals


def sample_texture(texture: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear texture lookup; uv in the MuJoCo convention (u -> column, v -> row from the top).

    Coordinates wrap (repeat), as a renderer would. Returns float colours in [0, 1], shape (N, 3).
    """
    height, width = texture.shape[:2]
    uv = np.mod(uv, 1.0)
    x = uv[:, 0] * width - 0.5
    y = uv[:, 1] * height - 0.5
    x0 = np.floor(x).astype(np.int64)
    y0 = np.floor(y).astype(np.int64)
    fx = (x - x0)[:, None]
    fy = (y - y0)[:, None]
    x0m, x1m = np.mod(x0, width), np.mod(x0 + 1, width)
    y0m, y1m = np.mod(y0, height), np.mod(y0 + 1, height)
    tex = texture.astype(np.float32) / 255.0
    top = tex[y0m, x0m] * (1 - fx) + tex[y0m, x1m] * fx
    bottom = tex[y1m, x0m] * (1 - fx) + tex[y1m, x1m] * fx
    return (top * (1 - fy) + bottom * fy)[:, :3]


_RAYCASTING_SCENES: dict[str, object] = {}


def raycasting_scene(vertices: np.ndarray, faces: np.ndarray, key: str) -> object:
    """An open3d (Embree) ray-casting scene of a mesh, built once per `key` (its content hash)."""
    import open3d as o3d

    if key not in _RAYCASTING_SCENES:
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(np.asarray(vertices, dtype=np.float32), np.asarray(faces, dtype=np.uint32))
        _RAYCASTING_SCENES[key] = scene
    return _RAYCASTING_SCENES[key]


def seen_from_outside(
    scene: object,
    size: float,
    points: np.ndarray,
    normals: np.ndarray,
    rng: np.random.Generator,
    directions: int = 64,
    max_tilt_deg: float = 70.0,
) -> np.ndarray:
    """Which surface `points` of the mesh in `scene` (`raycasting_scene`; `size` its largest extent) a
    camera outside it could see:
    a ray from the point in one of `directions` random directions, within `max_tilt_deg` of the point's
    normal (either side), leaves the mesh without meeting it again. A book's pages, a bottle's inner
    wall: surfaces a CAD model holds that no depth image shows (a page seen edge-on through the gap
    between two others covers no pixel)."""
    import open3d as o3d

    rays = rng.normal(size=(directions, 3))
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    seen = np.zeros(len(points), dtype=bool)
    # Off the point's own triangle, and off a face lying on it (a label on a cover), on the ray's side.
    offset = 1e-4 * size
    min_cos = np.cos(np.radians(max_tilt_deg))
    for ray in rays:
        cos = normals @ ray
        origins = points + (ray + np.sign(cos)[:, None] * normals) * offset
        cast = np.hstack([origins, np.broadcast_to(ray, origins.shape)]).astype(np.float32)
        escapes = ~np.isfinite(scene.cast_rays(o3d.core.Tensor(cast))["t_hit"].numpy())
        seen |= escapes & (np.abs(cos) >= min_cos)
    return seen


def sample_surface(
    vertices: np.ndarray,
    faces: np.ndarray,
    n: int,
    rng: np.random.Generator,
    face_uvs: np.ndarray | None = None,
    texture: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Area-uniform points on a triangle mesh, with the face normal and the textured colour."""
    areas, normals = face_areas_normals(vertices, faces)
    total = areas.sum()
    if total <= 0:
        raise ValueError("cannot sample a mesh with zero surface area")
    face_index = rng.choice(len(faces), size=n, p=areas / total)
    r1 = np.sqrt(rng.random(n))
    r2 = rng.random(n)
    bary = np.stack([1 - r1, r1 * (1 - r2), r1 * r2], axis=1)
    tri = vertices[faces[face_index]]
    points = np.einsum("nk,nkd->nd", bary, tri)
    colours = None
    if face_uvs is not None and texture is not None:
        uv = np.einsum("nk,nkd->nd", bary, face_uvs[face_index])
        colours = sample_texture(texture, uv)
    return points, normals[face_index], colours
