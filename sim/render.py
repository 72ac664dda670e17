"""Off-screen rendering on MuJoCo's low-level API: one shaded pass for RGB, one id-colour pass that
yields both the segmentation and the depth buffer (half the cost of mujoco.Renderer's three passes).

The GL backend is MuJoCo's (EGL by default here; MUJOCO_GL chooses another before mujoco is imported).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from binpick.sim.errors import RenderError

GL_HELP = (
    "MuJoCo could not start an off-screen OpenGL context (MUJOCO_GL={backend!r}): {error}\n"
    "  - headless EGL (default): apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri\n"
    "  - or software OSMesa: apt-get install -y libosmesa6 and set MUJOCO_GL=osmesa\n"
    "  - or a desktop session: MUJOCO_GL=glfw with a DISPLAY."
)
DEFAULT_GROUPS = (0, 1, 2)


def gl_context_class() -> type:
    """The GL context class for MUJOCO_GL as it is now (default egl), whatever mujoco saw when imported.

    mujoco.GLContext is fixed when mujoco is first imported, so a program that imported mujoco before
    this package would otherwise be stuck with GLFW, which needs a display.
    """
    backend = os.environ.get("MUJOCO_GL", "").lower().strip() or "egl"
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    elif backend in ("glfw", "glx", "1", "true", "on", "enable", "enabled"):
        from mujoco.glfw import GLContext
    else:
        raise RenderError(
            f"MUJOCO_GL={backend!r} is not a backend MuJoCo offers here; use egl, osmesa or glfw"
        )
    return GLContext


def loaded_backend() -> str:
    """The MUJOCO_GL value mujoco saw when it was imported (it ignores later changes)."""
    try:
        from mujoco.rendering.classic import gl_context

        return str(getattr(gl_context, "_MUJOCO_GL", os.environ.get("MUJOCO_GL", "")))
    except ImportError:
        return os.environ.get(
            "MUJOCO_GL", ""
        )  # scenery, robot/object visuals; collision geoms (3) stay hidden


class Renderer:
    """RGB, metric depth and geom ids of one MjModel from its fixed cameras."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, shadows: bool = True) -> None:
        self.width, self.height = width, height
        self._model = model
        try:
            self._gl = gl_context_class()(width, height)
            self._gl.make_current()
            self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        except Exception as error:
            backend = os.environ.get("MUJOCO_GL", "") or loaded_backend()
            raise RenderError(GL_HELP.format(backend=backend, error=error)) from error
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR  # reversed Z: precise far away
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(shadows)
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._perturb = mujoco.MjvPerturb()

    def _update(self, data: mujoco.MjData, camera: str | int, groups: tuple[int, ...]) -> None:
        cam_id = (
            camera
            if isinstance(camera, int)
            else mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        )
        if cam_id < 0 or cam_id >= self._model.ncam:
            raise ValueError(f"camera {camera!r} does not exist in the model")
        self._camera.fixedcamid = cam_id
        option = mujoco.MjvOption()
        option.geomgroup[:] = 0
        for group in groups:
            option.geomgroup[group] = 1
        self._gl.make_current()
        mujoco.mjv_updateScene(
            self._model, data, option, self._perturb, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )

    def rgb(
        self, data: mujoco.MjData, camera: str | int, groups: tuple[int, ...] = DEFAULT_GROUPS
    ) -> np.ndarray:
        """Shaded colour image (H, W, 3) uint8."""
        self._update(data, camera, groups)
        image = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mjr_render(self._rect, self._scene, self._context)
        mujoco.mjr_readPixels(image, None, self._rect, self._context)
        return np.flipud(image).copy()

    def geoms_and_depth(
        self, data: mujoco.MjData, camera: str | int, groups: tuple[int, ...] = DEFAULT_GROUPS
    ) -> tuple[np.ndarray, np.ndarray]:
        """Geom id per pixel (-1 = none) and depth along the optical axis in metres (0 = nothing hit)."""
        self._update(data, camera, groups)
        flags = self._scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
        colours = np.empty((self.height, self.width, 3), dtype=np.uint8)
        zbuffer = np.empty((self.height, self.width), dtype=np.float32)
        try:
            mujoco.mjr_render(self._rect, self._scene, self._context)
            mujoco.mjr_readPixels(colours, zbuffer, self._rect, self._context)
        finally:
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 0
        colours, zbuffer = np.flipud(colours), np.flipud(zbuffer)
        segid = (
            colours[..., 0].astype(np.int32)
            | (colours[..., 1].astype(np.int32) << 8)
            | (colours[..., 2].astype(np.int32) << 16)
        )
        lookup = np.full(self._scene.ngeom + 2, -1, dtype=np.int32)
        for geom in self._scene.geoms[: self._scene.ngeom]:
            if geom.segid >= 0 and geom.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lookup[geom.segid + 1] = geom.objid
        geom_ids = lookup[np.clip(segid, 0, len(lookup) - 1)]
        return geom_ids, self._linear_depth(zbuffer, geom_ids >= 0)

    def _linear_depth(self, zbuffer: np.ndarray, hit: np.ndarray) -> np.ndarray:
        """Metric depth from MuJoCo's reversed-Z buffer (same mapping as mujoco.Renderer)."""
        extent = self._model.stat.extent
        znear = np.float32(self._model.vis.map.znear * extent)
        zfar = np.float32(self._model.vis.map.zfar * extent)
        c_coef = -(zfar + znear) / (zfar - znear)
        d_coef = -(np.float32(2) * zfar * znear) / (zfar - znear)
        c_coef = np.float32(-0.5) * c_coef - np.float32(0.5)
        d_coef = np.float32(-0.5) * d_coef
        depth = (d_coef / (zbuffer.astype(np.float64) + c_coef)).astype(np.float32)
        depth[~hit | (depth >= zfar * 0.999)] = 0.0
        return depth

    def close(self) -> None:
        if getattr(self, "_gl", None) is not None:
            self._context.free()
            self._gl.free()
            self._gl = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
