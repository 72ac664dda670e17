"""BinScene: a seeded bin of settled objects, the Panda beside it, and cameras to look at it."""

from __future__ import annotations

import dataclasses
import logging

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from binpick.objects.library import load_object, split_names
from binpick.objects.model import ObjectModel
from binpick.sim.builder import OBJECT_VISUAL_GROUP, OVERHEAD, build_spec
from binpick.sim.camera import pose_from_mujoco
from binpick.sim.config import DepthNoiseConfig, SceneConfig
from binpick.sim.errors import SceneError
from binpick.sim.noise import apply_depth_noise
from binpick.sim.observation import Capture, GroundTruth, ObjectInstance, Observation
from binpick.sim.panda import PANDA
from binpick.sim.render import Renderer

logger = logging.getLogger(__name__)
PARK_Z = -5.0  # where objects wait while others are rendered alone


def choose_objects(config: SceneConfig, rng: np.random.Generator) -> list[str]:
    """Object names for a scene: the configured ones, a draw from the catalogue (its fixed copies and
    weights), or a draw from the split (distinct when possible)."""
    if config.object_names is not None:
        return list(config.object_names)
    if config.catalogue is not None:
        from binpick.objects.catalogue import load_catalogue

        return load_catalogue(config.catalogue).draw(config.num_objects, rng)
    pool = split_names(config.split, n_procedural=config.n_procedural, pickable_only=config.pickable_only)
    replace_draw = len(pool) < config.num_objects
    picks = rng.choice(len(pool), size=config.num_objects, replace=replace_draw)
    return [pool[int(i)] for i in picks]


def object_model(config: SceneConfig, name: str) -> ObjectModel:
    """The object of that name: from the configured catalogue, else the shipped library."""
    if config.catalogue is not None:
        from binpick.objects.catalogue import load_catalogue

        return load_catalogue(config.catalogue).model(name)
    return load_object(name)


class BinScene:
    """Objects dropped into a bin and simulated until they rest; same seed, same scene.

    Ground truth is in `instances` (instance ids 1..N in drop order); `capture()` renders the overhead
    RGB-D camera into a Capture (sensor observation + ground truth).

    Args:
        config: the scene (default: `SceneConfig()`, 5 test objects in the tray).
        seed: the scene's seed: which objects, where they drop, the noise; the same seed gives the
            same scene.

    Raises:
        SceneError: the scene did not compile (an object's mesh) or went unstable while settling.
        RenderError: at the first capture, when no off-screen GL context starts.
    """

    def __init__(self, config: SceneConfig | None = None, seed: int = 0) -> None:
        self.config = config or SceneConfig()
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        names = choose_objects(self.config, self.rng)
        self.object_models: list[ObjectModel] = [object_model(self.config, name) for name in names]
        if self.config.plain_colour is not None:
            plain = np.full((4, 4, 3), self.config.plain_colour, dtype=np.uint8)
            self.object_models = [dataclasses.replace(m, texture=plain) for m in self.object_models]
        built = build_spec(self.config, self.object_models, self.rng)
        try:
            self.model = built.spec.compile()
        except Exception as error:
            raise SceneError(f"the scene did not compile ({names}): {error}") from error
        extent = self.model.stat.extent
        self.model.vis.map.znear = self.config.camera.near / extent
        self.model.vis.map.zfar = self.config.camera.far / extent
        self.data = mujoco.MjData(self.model)
        self._bodies = [self.model.body(name).id for name in built.object_bodies]
        self._qpos_adr = [int(self.model.jnt_qposadr[self.model.body_jntadr[b]]) for b in self._bodies]
        self._dof_adr = [int(self.model.jnt_dofadr[self.model.body_jntadr[b]]) for b in self._bodies]
        self.geom_instance = np.zeros(self.model.ngeom, dtype=np.int32)
        for index, body in enumerate(self._bodies):
            self.geom_instance[self.model.geom_bodyid == body] = index + 1
        self._renderer: Renderer | None = None
        self.removed: set[int] = set()
        self._reset_robot()
        self.respawns = self._drop_and_settle()
        self.instances = [
            ObjectInstance(instance_id=i + 1, name=m.name, T_world_obj=self.object_pose(i + 1))
            for i, m in enumerate(self.object_models)
        ]

    # ---- state ----------------------------------------------------------------------------------
    @property
    def has_robot(self) -> bool:
        """Whether the Panda is in the scene."""
        return self.config.with_robot

    def _reset_robot(self) -> None:
        if self.has_robot:
            self.data.qpos[: len(PANDA.home_qpos)] = PANDA.home
            self.data.ctrl[: len(PANDA.home_ctrl)] = PANDA.home_ctrl
        mujoco.mj_forward(self.model, self.data)

    def object_pose(self, instance_id: int) -> np.ndarray:
        """The current (4, 4) T_world_obj of an instance (ground truth)."""
        body = self._bodies[instance_id - 1]
        transform = np.eye(4)
        transform[:3, :3] = self.data.xmat[body].reshape(3, 3)
        transform[:3, 3] = self.data.xpos[body]
        return transform

    def set_object_pose(self, instance_id: int, T_world_obj: np.ndarray) -> None:
        """Place an instance at a pose, at rest (its velocities zeroed).

        Args:
            instance_id: the instance (1..N).
            T_world_obj: (4, 4) its new pose.
        """
        adr, dof = self._qpos_adr[instance_id - 1], self._dof_adr[instance_id - 1]
        x, y, z, w = Rotation.from_matrix(T_world_obj[:3, :3]).as_quat()
        self.data.qpos[adr : adr + 7] = [*T_world_obj[:3, 3], w, x, y, z]
        self.data.qvel[dof : dof + 6] = 0.0

    def body_id(self, instance_id: int) -> int:
        """The MuJoCo body id of an instance."""
        return self._bodies[instance_id - 1]

    def in_play(self, instance_id: int) -> bool:
        """Whether the object is still in the scene (not removed after a pick)."""
        return instance_id not in self.removed

    def remove_object(self, instance_id: int) -> None:
        """Take an object out of the scene: parked far away, weightless and without contacts."""
        body = self._bodies[instance_id - 1]
        self.removed.add(instance_id)
        self.model.body_gravcomp[body] = 1.0
        geoms = self.model.geom_bodyid == body
        self.model.geom_contype[geoms] = 0
        self.model.geom_conaffinity[geoms] = 0
        park = np.eye(4)
        park[:3, 3] = [-2.0 - instance_id, 2.0, 0.5]
        self.set_object_pose(instance_id, park)
        mujoco.mj_forward(self.model, self.data)

    # ---- dropping -------------------------------------------------------------------------------
    def _spawn_pose(self, index: int, occupied: list[tuple[np.ndarray, float]]) -> np.ndarray:
        """Random pose above the bin whose bounding sphere clears every sphere in `occupied`."""
        bin_cfg = self.config.bin
        radius = self.object_models[index].diameter / 2
        half = np.array(bin_cfg.inner_size[:2]) / 2
        margin = np.minimum(radius, half * 0.8)
        xy = (
            np.array(bin_cfg.center_xy) + self.rng.uniform(-1, 1, 2) * (half - margin) * bin_cfg.drop_fraction
        )
        z = bin_cfg.floor_z + bin_cfg.inner_size[2] + radius + 0.01
        for centre, other_radius in occupied:
            if np.linalg.norm(centre[:2] - xy) < radius + other_radius:
                z = max(z, centre[2] + other_radius + radius + 0.005)
        pose = np.eye(4)
        pose[:3, :3] = Rotation.random(random_state=self.rng).as_matrix()
        pose[:3, 3] = [xy[0], xy[1], z]
        return pose

    def _in_bin(self, instance_id: int) -> bool:
        """Whether the whole object is inside the walls (within 5 mm) and its centre not above the rim:
        an object leaning over a low wall counts as escaped and is dropped again."""
        bin_cfg = self.config.bin
        pose = self.object_pose(instance_id)
        vertices = self.object_models[instance_id - 1].vertices
        points = vertices[:: max(1, len(vertices) // 200)] @ pose[:3, :3].T + pose[:3, 3]
        half = np.array(bin_cfg.inner_size[:2]) / 2
        inside_xy = np.all(np.abs(points[:, :2] - np.array(bin_cfg.center_xy)) <= half + 0.005)
        centre_z = pose[2, 3]
        inside_z = bin_cfg.floor_z - 0.005 <= centre_z <= bin_cfg.floor_z + bin_cfg.inner_size[2] + 0.03
        return bool(inside_xy and inside_z)

    def _max_speeds(self) -> tuple[float, float]:
        linear, angular = 0.0, 0.0
        for dof in self._dof_adr:
            linear = max(linear, float(np.linalg.norm(self.data.qvel[dof : dof + 3])))
            angular = max(angular, float(np.linalg.norm(self.data.qvel[dof + 3 : dof + 6])))
        return linear, angular

    def _check_stable(self) -> None:
        if (
            not np.all(np.isfinite(self.data.qpos))
            or self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
        ):
            raise SceneError(f"the simulation went unstable while settling (seed {self.seed})")

    def _drop_and_settle(self) -> dict[str, int]:
        """Drop every object, settle, respawn escapees; returns respawn counts by object name."""
        settle = self.config.settle
        occupied: list[tuple[np.ndarray, float]] = []
        for index in range(len(self.object_models)):
            pose = self._spawn_pose(index, occupied)
            self.set_object_pose(index + 1, pose)
            occupied.append((pose[:3, 3], self.object_models[index].diameter / 2))
        respawns = {m.name: 0 for m in self.object_models}
        steps_per_check = max(1, int(0.05 / self.model.opt.timestep))
        while True:
            start = self.data.time
            while True:
                mujoco.mj_step(self.model, self.data, nstep=steps_per_check)
                self._check_stable()
                elapsed = self.data.time - start
                linear, angular = self._max_speeds()
                at_rest = linear < settle.max_linear_speed and angular < settle.max_angular_speed
                if (elapsed >= settle.min_time and at_rest) or elapsed >= settle.max_time:
                    break
            escaped = [i + 1 for i in range(len(self._bodies)) if not self._in_bin(i + 1)]
            if not escaped:
                if not at_rest:
                    logger.warning(
                        "objects still moving after %.1f s (max %.3f m/s)", settle.max_time, linear
                    )
                return respawns
            tops = [
                (self.data.xpos[b].copy(), m.diameter / 2)
                for b, m in zip(self._bodies, self.object_models, strict=True)
            ]
            for instance_id in escaped:
                model = self.object_models[instance_id - 1]
                respawns[model.name] += 1
                if respawns[model.name] > settle.max_respawns:
                    raise SceneError(
                        f"object '{model.name}' (instance {instance_id}) could not be placed in the bin after "
                        f"{settle.max_respawns} respawns (seed {self.seed}); try a larger bin or fewer objects"
                    )
                others = [t for j, t in enumerate(tops) if j != instance_id - 1]
                self.set_object_pose(instance_id, self._spawn_pose(instance_id - 1, others))
            mujoco.mj_forward(self.model, self.data)

    # ---- cameras --------------------------------------------------------------------------------
    @property
    def renderer(self) -> Renderer:
        """The scene's off-screen renderer, started at the first use."""
        if self._renderer is None:
            intr = self.config.camera.intrinsics
            self._renderer = Renderer(self.model, intr.width, intr.height, shadows=self.config.camera.shadows)
        return self._renderer

    def camera_pose(self, camera: str = OVERHEAD) -> np.ndarray:
        """T_world_cam (OpenCV convention) of a named camera at the current state."""
        cam = self.model.camera(camera).id
        return pose_from_mujoco(self.data.cam_xpos[cam], self.data.cam_xmat[cam])

    def _instances_of(self, geoms: np.ndarray) -> np.ndarray:
        return np.where(geoms >= 0, self.geom_instance[np.clip(geoms, 0, None)], 0).astype(np.int32)

    def full_silhouettes(self, camera: str = OVERHEAD) -> dict[int, np.ndarray]:
        """Mask of each object as if alone in the view (others parked, scenery hidden), by instance id."""
        saved_qpos = self.data.qpos.copy()
        masks = {}
        try:
            for index in range(len(self._bodies)):
                for other, adr in enumerate(self._qpos_adr):
                    if other != index:
                        self.data.qpos[adr : adr + 3] = [0.0, 0.0, PARK_Z - other]
                mujoco.mj_kinematics(self.model, self.data)
                geoms, _ = self.renderer.geoms_and_depth(self.data, camera, groups=(OBJECT_VISUAL_GROUP,))
                masks[index + 1] = self._instances_of(geoms) == index + 1
                self.data.qpos[:] = saved_qpos
        finally:
            self.data.qpos[:] = saved_qpos
            mujoco.mj_forward(self.model, self.data)
        return masks

    def capture(self, camera: str = OVERHEAD, noise: bool | None = None, visibility: bool = True) -> Capture:
        """Render a frame: the sensor observation and the ground truth, apart.

        Args:
            camera: "overhead" or, with `hand_camera`, "hand".
            noise: the configured depth noise on the depth (default: when configured).
            visibility: also render each object alone, for its visible fraction (slower).

        Returns:
            The Capture (`capture.observation`: RGB, depth, intrinsics, camera pose; `capture.truth`:
            instance masks, names, true poses).
        """
        mujoco.mj_forward(self.model, self.data)
        K = self.config.camera.intrinsics.K
        rgb = self.renderer.rgb(self.data, camera)
        geoms, depth = self.renderer.geoms_and_depth(self.data, camera)
        mask = self._instances_of(geoms)
        noise_config = self.config.depth_noise
        if noise is None:
            noise = noise_config is not None
        if noise:
            depth = apply_depth_noise(depth, K, self.rng, noise_config or DepthNoiseConfig())
        counts = np.bincount(mask.ravel(), minlength=len(self.instances) + 1)
        ids = np.nonzero(counts[1:])[0] + 1
        silhouettes = self.full_silhouettes(camera) if visibility else {}
        for instance_id, silhouette in silhouettes.items():
            total = int(np.count_nonzero(silhouette))
            visible = int(np.count_nonzero(mask == instance_id))
            self.instances[instance_id - 1].visib_fract[camera] = visible / total if total else 0.0
        return Capture(
            Observation(rgb=rgb, depth=depth, K=K, T_world_cam=self.camera_pose(camera), camera=camera),
            GroundTruth(
                mask=mask,
                ids=ids,
                names={inst.instance_id: inst.name for inst in self.instances},
                full_masks=silhouettes,
                poses={
                    inst.instance_id: self.object_pose(inst.instance_id)
                    for inst in self.instances
                    if self.in_play(inst.instance_id)
                },
            ),
        )

    def close(self) -> None:
        """Free the renderer's GL context (the scene is also a context manager)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> BinScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
