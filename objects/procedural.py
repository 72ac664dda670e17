"""Seeded procedural objects: boxes, cylinders, capsules, superquadrics and extrusions.

`procedural_object(seed)` always returns the same object for the same seed; any non-negative integer
is a valid seed, so the supply of distinct training objects is unbounded. Sizes are drawn so that at
least one dimension fits the Panda hand (opening 0.08 m). Solid-coloured shapes declare their geometric
symmetries; textured ones have none (the texture breaks them).

Seeds from `NEAR_SYMMETRIC_BASE` on are a family of their own: textured cans and boxes a few per cent
narrower at one end, like a grocery can with a rim or a carton with a tapered lid. Their end-for-end flip
is no symmetry of the mesh, yet the shape barely tells it apart, so only the texture does: the failure
a pose estimator shows on such parts, held out of training for validation (`objects.library`).
"""

from __future__ import annotations

import numpy as np
import trimesh

from binpick.objects import texture as tex
from binpick.objects.mesh_io import model_from_part
from binpick.objects.model import ContinuousSymmetry, ObjectModel
from binpick.objects.symmetry import rotation_about

PREFIX = "proc-"
KINDS = ("box", "cylinder", "capsule", "superquadric", "extrusion")
NEAR_SYMMETRIC_KINDS = ("tapered_cylinder", "tapered_box")
NEAR_SYMMETRIC_BASE = 2_000_000
NAMESPACE = 0x5EED_0B1
TEXTURE_SIZE = 128


def procedural_name(seed: int) -> str:
    return f"{PREFIX}{seed}"


def parse_procedural_name(name: str) -> int | None:
    """The seed of a procedural object's name, or None if it is not one."""
    if not name.startswith(PREFIX):
        return None
    digits = name[len(PREFIX) :]
    return int(digits) if digits.isdigit() else None


def _superquadric(axes: np.ndarray, e1: float, e2: float, n: int = 32) -> trimesh.Trimesh:
    """Closed superquadric surface |x/a|^(2/e2)+... as a UV-sphere style grid."""

    def spow(base: np.ndarray, exp: float) -> np.ndarray:
        return np.sign(base) * np.abs(base) ** exp

    eta = np.linspace(-np.pi / 2, np.pi / 2, n + 1)[1:-1]
    omega = np.linspace(-np.pi, np.pi, 2 * n, endpoint=False)
    eta_g, omega_g = np.meshgrid(eta, omega, indexing="ij")
    x = axes[0] * spow(np.cos(eta_g), e1) * spow(np.cos(omega_g), e2)
    y = axes[1] * spow(np.cos(eta_g), e1) * spow(np.sin(omega_g), e2)
    z = axes[2] * spow(np.sin(eta_g), e1)
    ring = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    vertices = np.vstack([ring, [[0, 0, -axes[2]], [0, 0, axes[2]]]])
    rows, cols = eta_g.shape
    south, north = len(ring), len(ring) + 1
    faces = []
    for r in range(rows - 1):
        for c in range(cols):
            a, b = r * cols + c, r * cols + (c + 1) % cols
            faces += [[a, b, b + cols], [a, b + cols, a + cols]]
    for c in range(cols):
        faces.append([south, (c + 1) % cols, c])
        top = (rows - 1) * cols
        faces.append([north, top + c, top + (c + 1) % cols])
    return trimesh.Trimesh(vertices, np.array(faces), process=False)


def _extrusion(rng: np.random.Generator) -> trimesh.Trimesh:
    """A prism over a random star-shaped polygon (fan-triangulated caps)."""
    n = int(rng.integers(5, 10))
    angles = np.sort(rng.uniform(0, 2 * np.pi, n))
    radii = rng.uniform(0.025, 0.06, n)
    outline = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
    height = rng.uniform(0.02, 0.06)
    bottom = np.hstack([outline, np.full((n, 1), -height / 2)])
    top = np.hstack([outline, np.full((n, 1), height / 2)])
    vertices = np.vstack([bottom, top, [[0, 0, -height / 2], [0, 0, height / 2]]])
    cb, ct = 2 * n, 2 * n + 1
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, n + j], [i, n + j, n + i], [cb, j, i], [ct, n + i, n + j]]
    return trimesh.Trimesh(vertices, np.array(faces), process=False)


def _shape(kind: str, rng: np.random.Generator) -> tuple[trimesh.Trimesh, np.ndarray, tuple]:
    """Mesh plus the symmetries it has when uniformly coloured."""
    flips = np.stack([rotation_about(axis, np.pi) for axis in np.eye(3)])
    if kind == "box":
        extents = np.array([rng.uniform(0.025, 0.07), rng.uniform(0.03, 0.14), rng.uniform(0.02, 0.12)])
        return trimesh.creation.box(extents=rng.permutation(extents)), flips, ()
    if kind == "cylinder":
        mesh = trimesh.creation.cylinder(
            radius=rng.uniform(0.015, 0.036), height=rng.uniform(0.03, 0.15), sections=40
        )
        return mesh, flips[:1], (ContinuousSymmetry((0.0, 0.0, 1.0)),)
    if kind == "capsule":
        mesh = trimesh.creation.capsule(
            height=rng.uniform(0.02, 0.1), radius=rng.uniform(0.015, 0.034), count=[24, 24]
        )
        return mesh, flips[:1], (ContinuousSymmetry((0.0, 0.0, 1.0)),)
    if kind == "superquadric":
        axes = np.array([rng.uniform(0.015, 0.035), rng.uniform(0.02, 0.06), rng.uniform(0.02, 0.06)])
        return _superquadric(axes, rng.uniform(0.3, 1.5), rng.uniform(0.3, 1.5)), flips, ()
    if kind == "extrusion":
        return _extrusion(rng), np.zeros((0, 4, 4)), ()
    if kind in NEAR_SYMMETRIC_KINDS:
        return _tapered(kind, rng), np.zeros((0, 4, 4)), ()
    raise ValueError(f"unknown procedural kind '{kind}'; expected one of {KINDS + NEAR_SYMMETRIC_KINDS}")


def _tapered(kind: str, rng: np.random.Generator) -> trimesh.Trimesh:
    """A can or a box whose top end is 4-10 % narrower than its bottom (a frustum along z)."""
    if kind == "tapered_cylinder":
        mesh = trimesh.creation.cylinder(
            radius=rng.uniform(0.02, 0.036), height=rng.uniform(0.06, 0.14), sections=40
        )
    else:
        mesh = trimesh.creation.box(
            extents=(rng.uniform(0.03, 0.07), rng.uniform(0.05, 0.12), rng.uniform(0.06, 0.14))
        )
    vertices = np.array(mesh.vertices)
    height = np.ptp(vertices[:, 2])
    # Scale x and y linearly with height: 1 at the bottom, 1 - taper at the top.
    scale = 1.0 - rng.uniform(0.04, 0.10) * (vertices[:, 2] - vertices[:, 2].min()) / height
    vertices[:, :2] *= scale[:, None]
    return trimesh.Trimesh(vertices, mesh.faces, process=False)


def _random_colour(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(0.05, 0.95, 3)


def random_texture(rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """A seeded pattern: checker, stripes, smooth noise or a label of rectangles."""
    pattern = rng.choice(["checker", "stripes", "noise", "label"])
    c1, c2 = _random_colour(rng), _random_colour(rng)
    yy, xx = np.mgrid[0:size, 0:size] / size
    if pattern == "checker":
        cells = rng.integers(2, 9)
        mask = ((np.floor(xx * cells) + np.floor(yy * cells)) % 2).astype(bool)
    elif pattern == "stripes":
        freq, angle = rng.uniform(2, 10), rng.uniform(0, np.pi)
        mask = np.sin(2 * np.pi * freq * (xx * np.cos(angle) + yy * np.sin(angle))) > 0
    elif pattern == "noise":
        import cv2

        coarse = rng.random((int(rng.integers(3, 9)),) * 2).astype(np.float32)
        mask = cv2.resize(coarse, (size, size), interpolation=cv2.INTER_CUBIC) > 0.5
    else:
        mask = np.zeros((size, size), dtype=bool)
        for _ in range(int(rng.integers(3, 8))):
            x0, y0 = rng.uniform(0, 0.8, 2)
            w, h = rng.uniform(0.05, 0.4, 2)
            mask |= (xx >= x0) & (xx < x0 + w) & (yy >= y0) & (yy < y0 + h)
    image = np.where(mask[..., None], c1, c2)
    return np.round(image * 255).astype(np.uint8)


def label_texture(rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """A one-sided label: a background, a band, and coloured blocks placed at random (no symmetry)."""
    yy, xx = np.mgrid[0:size, 0:size] / size
    image = np.broadcast_to(_random_colour(rng), (size, size, 3)).copy()
    band = rng.uniform(0.25, 0.6)
    image[(yy > band) & (yy < band + rng.uniform(0.1, 0.25))] = _random_colour(rng)
    for _ in range(int(rng.integers(4, 9))):
        x0, y0 = rng.uniform(0, 0.85, 2)
        w, h = rng.uniform(0.05, 0.3, 2)
        image[(xx >= x0) & (xx < x0 + w) & (yy >= y0) & (yy < y0 + h)] = _random_colour(rng)
    return np.round(image * 255).astype(np.uint8)


def _wrap_uvs(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Face-corner UVs that wrap the texture once around the z axis (u: the angle, v: the height) for
    side faces, and map the bottom and top caps to the first and last tenth of v (by position), so that
    every point of the part shows its own piece of the texture."""
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    u = (np.arctan2(tri[..., 1], tri[..., 0]) / (2 * np.pi)) + 0.5
    seam = np.ptp(u, axis=1) > 0.5  # a face across the angle's wrap: unwrap it, then clip
    u[seam] = np.where(u[seam] < 0.5, u[seam] + 1.0, u[seam])
    v = 0.1 + 0.8 * (tri[..., 2] - lo[2]) / max(hi[2] - lo[2], 1e-9)
    cap = np.abs(normal[:, 2]) > 0.7
    span = max(hi[0] - lo[0], hi[1] - lo[1], 1e-9)
    cap_u = (tri[..., 0] - lo[0]) / span
    cap_v = 0.1 * (tri[..., 1] - lo[1]) / span + np.where(normal[:, 2:3] > 0, 0.9, 0.0)
    u = np.where(cap[:, None], cap_u, u)
    v = np.where(cap[:, None], cap_v, v)
    return np.clip(np.stack([u, v], axis=-1), 0, 1).astype(np.float32)


def _box_projection_uvs(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Face-corner UVs by projecting each face on the plane of its dominant normal axis."""
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    dominant = np.abs(normal).argmax(axis=1)
    lo, span = vertices.min(axis=0), np.ptp(vertices, axis=0).max()
    scaled = (tri - lo) / span
    plane_axes = np.array([[1, 2], [0, 2], [0, 1]])[dominant]
    uv = np.take_along_axis(scaled, plane_axes[:, None, :].repeat(3, axis=1), axis=2)
    return np.clip(uv, 0, 1).astype(np.float32)


def procedural_object(seed: int) -> ObjectModel:
    """The procedural object of this seed (a near-symmetric textured can or box from
    `NEAR_SYMMETRIC_BASE` on)."""
    if seed < 0:
        raise ValueError(f"procedural seeds are non-negative integers, got {seed}")
    rng = np.random.default_rng([NAMESPACE, seed])
    near_symmetric = seed >= NEAR_SYMMETRIC_BASE
    kinds = NEAR_SYMMETRIC_KINDS if near_symmetric else KINDS
    kind = kinds[int(rng.integers(len(kinds)))]
    mesh, discrete, continuous = _shape(kind, rng)
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    textured = near_symmetric or rng.random() < 0.7
    if near_symmetric:
        # A label printed once around the part (no face repeats another's pattern, unlike the box
        # projection), so that only the texture tells the part from its flip.
        texture = label_texture(rng)
        uvs = _wrap_uvs(vertices, faces)
    elif textured:
        texture = random_texture(rng)
        uvs = _box_projection_uvs(vertices, faces)
        discrete, continuous = np.zeros((0, 4, 4)), ()
    else:
        texture, uvs = tex.solid_texture(_random_colour(rng)), tex.uniform_uvs(len(faces))
    part = tex.TexturedPart(vertices, faces, uvs, texture)
    volume = float(mesh.convex_hull.volume)
    return model_from_part(
        part,
        name=procedural_name(seed),
        source="procedural",
        recentre=True,
        mass=float(np.clip(volume * rng.uniform(200, 600), 0.02, 1.0)),
        symmetries_discrete=discrete,
        symmetries_continuous=continuous,
        metadata={"kind": kind, "seed": seed, "textured": textured},
    )
