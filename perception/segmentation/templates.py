"""CNOS-style templates of a CAD model: the object rendered alone from many viewpoints under the bin's
camera and lights, each view reduced to the descriptor that identification compares segments with.
Built once per object and cached on disk by the mesh's and the texture's content."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from binpick.objects import cache
from binpick.objects.model import ObjectModel
from binpick.perception.segmentation.descriptor import DESCRIPTOR_VERSION, SegmentDescriptor, describe

N_VIEWS = 48
TEMPLATE_SEED = 7
CACHE_KIND = "templates"


@dataclass
class Templates:
    """Per-view descriptors of one object."""

    name: str
    colour: np.ndarray  # (V, B) colour histograms
    extents: np.ndarray  # (V, 2) metric (major, minor) extents of the silhouette, metres
    shape: np.ndarray  # (V, 4) the visible surface's principal extents and sqrt(area), metres

    @property
    def max_extents(self) -> np.ndarray:
        return self.extents.max(axis=0)


def _key(model: ObjectModel) -> str:
    digest = hashlib.sha1()
    digest.update(model.mesh_hash.encode())
    digest.update(np.ascontiguousarray(model.texture).tobytes())
    digest.update(np.ascontiguousarray(model.face_uvs, dtype=np.float32).tobytes())
    digest.update(f"{N_VIEWS}:{TEMPLATE_SEED}:{DESCRIPTOR_VERSION}".encode())
    return digest.hexdigest()[:24]


def render_views(model: ObjectModel, n_views: int = N_VIEWS) -> list[SegmentDescriptor]:
    """Render the object alone, centred under the overhead camera, in `n_views` seeded orientations."""
    import mujoco

    from binpick.sim.builder import OBJECT_VISUAL_GROUP, OVERHEAD, build_spec
    from binpick.sim.config import SceneConfig
    from binpick.sim.render import Renderer

    config = SceneConfig(with_robot=False, depth_noise=None)
    built = build_spec(config, [model], np.random.default_rng(TEMPLATE_SEED))
    mj_model = built.spec.compile()
    data = mujoco.MjData(mj_model)
    body = mj_model.body(built.object_bodies[0]).id
    adr = int(mj_model.jnt_qposadr[mj_model.body_jntadr[body]])
    intr = config.camera.intrinsics
    renderer = Renderer(mj_model, intr.width, intr.height, shadows=False)
    rotations = Rotation.random(n_views, random_state=TEMPLATE_SEED)
    centre = (*config.bin.center_xy, config.bin.floor_z + model.diameter / 2 + 0.01)
    views = []
    try:
        for rotation in rotations:
            x, y, z, w = rotation.as_quat()
            data.qpos[adr : adr + 7] = [*centre, w, x, y, z]
            mujoco.mj_forward(mj_model, data)
            rgb = renderer.rgb(data, OVERHEAD)
            geoms, depth = renderer.geoms_and_depth(data, OVERHEAD, groups=(OBJECT_VISUAL_GROUP,))
            mask = np.isin(geoms, np.nonzero(mj_model.geom_bodyid == body)[0])
            views.append(describe(rgb, depth, intr.K, mask))
    finally:
        renderer.close()
    return views


def templates_for(model: ObjectModel) -> Templates:
    """The object's templates, from the cache or rendered (a few seconds) and cached."""

    def compute() -> dict[str, np.ndarray]:
        views = [v for v in render_views(model) if v is not None]
        return {
            "colour": np.stack([v.colour for v in views]),
            "extents": np.stack([v.extents for v in views]),
            "shape": np.stack([v.shape for v in views]),
        }

    arrays = cache.cached(CACHE_KIND, _key(model), compute)
    return Templates(model.name, arrays["colour"], arrays["extents"], arrays["shape"])
