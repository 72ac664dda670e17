"""Build the bin-picking world with mujoco.MjSpec: table, bin, lights, Panda, camera, free objects.

Visual geometry (group 2) keeps each object's textured mesh; physics uses its convex parts (group 3).
Static scenery sits in groups 0-1, so renderers can isolate objects by geom group.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh

from binpick.objects.model import ObjectModel
from binpick.sim import assets
from binpick.sim.camera import look_at, mujoco_quat
from binpick.sim.config import BinConfig, RandomizationConfig, SceneConfig, gripper_tools
from binpick.sim.panda import PANDA, SUCTION, SuctionCupSpec, tcp_offset, tool_cup

SCENERY_GROUP = 0
OBJECT_VISUAL_GROUP = 2
OBJECT_COLLISION_GROUP = 3
OVERHEAD = "overhead"
VIEWER = "viewer"  # an oblique camera for people (Gymnasium render_mode="rgb_array", videos)
HAND_CAMERA = "hand"
# Hand camera: on the hand's flange side, looking along the hand's +z (MuJoCo cameras look along -z).
HAND_CAMERA_POS = (0.06, 0.0, 0.03)
HAND_CAMERA_QUAT = (0.0, 1.0, 0.0, 0.0)
TABLE_SIZE = (0.9, 0.8, 0.02)  # half extents
STATIC_GEOMS = ("table", "bin_floor", "bin_wall_xpos", "bin_wall_xneg", "bin_wall_ypos", "bin_wall_yneg")
TABLE_CENTER_X = 0.35
BIN_FRICTION = (0.6, 0.005, 0.0001)  # sliding, torsional, rolling (a plastic bin)
DEFAULT_ARENA_OBJECTS = 10  # up to this many objects MuJoCo's default arena holds their contacts
ARENA_BYTES_PER_OBJECT = 4 * 1024 * 1024
SUCTION_CUP_BODY = "suction_cup"
SUCTION_SHAFT_GEOM = "suction_shaft"
SUCTION_LIP_GEOM = "suction_lip"
SUCTION_WELD_PREFIX = "suction_weld_"  # + the object's body name: the vacuum, engaged when a seal forms


@dataclass
class BuiltSpec:
    spec: mujoco.MjSpec
    object_bodies: list[str]
    T_world_cam: np.ndarray


def _solid_texture(spec: mujoco.MjSpec, name: str, image: np.ndarray) -> str:
    texture = spec.add_texture(name=name, type=mujoco.mjtTexture.mjTEXTURE_2D)
    texture.width, texture.height, texture.nchannel = image.shape[1], image.shape[0], 3
    texture.data = np.ascontiguousarray(image, dtype=np.uint8).tobytes()
    return name


def _textured_material(spec: mujoco.MjSpec, name: str, image: np.ndarray, **kwargs: object) -> str:
    texture = _solid_texture(spec, f"{name}_tex", image)
    material = spec.add_material(name=name, **kwargs)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = texture
    return name


def overhead_camera_pose(config: SceneConfig) -> np.ndarray:
    """T_world_cam (OpenCV) of the overhead camera: above the bin centre, image x along world +x."""
    cx, cy = config.bin.center_xy
    eye = np.array([cx, cy, config.bin.floor_z + config.camera.height_above_floor])
    target = np.array([cx, cy, config.bin.floor_z])
    return look_at(eye, target, image_right=np.array([1.0, 0.0, 0.0]))


def _jitter_pose(T: np.ndarray, rng: np.random.Generator, dr: RandomizationConfig) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    jittered = T.copy()
    jittered[:3, 3] += rng.uniform(-1, 1, 3) * dr.camera_position_jitter
    rotvec = rng.normal(size=3)
    rotvec *= np.radians(dr.camera_rotation_jitter_deg) * rng.random() / max(np.linalg.norm(rotvec), 1e-9)
    jittered[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix() @ T[:3, :3]
    return jittered


def _add_scenery(spec: mujoco.MjSpec, config: SceneConfig, rng: np.random.Generator) -> None:
    from binpick.objects.procedural import random_texture

    dr = config.randomization
    world = spec.worldbody
    table_image = np.full((8, 8, 3), (150, 120, 90), np.uint8)
    bin_image = np.full((8, 8, 3), (70, 90, 120), np.uint8)
    if dr is not None and dr.table_bin_textures:
        table_image, bin_image = random_texture(rng, 64), random_texture(rng, 64)
    _textured_material(spec, "table_mat", table_image, texrepeat=[4, 4])
    _textured_material(spec, "bin_mat", bin_image, texrepeat=[2, 2])
    world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(TABLE_SIZE),
        pos=[TABLE_CENTER_X, 0, -TABLE_SIZE[2]],
        material="table_mat",
        group=SCENERY_GROUP,
    )
    add_bin(world, config.bin, material="bin_mat")
    cx, cy = config.bin.center_xy
    lights = [
        ([cx - 0.3, cy - 0.4, 1.4], [0.55, 0.55, 0.55]),
        ([cx + 0.4, cy + 0.3, 1.2], [0.35, 0.35, 0.35]),
    ]
    for i, (pos, diffuse) in enumerate(lights):
        pos, diffuse = np.array(pos), np.array(diffuse)
        if dr is not None:
            pos = pos + rng.uniform(-1, 1, 3) * dr.light_position_jitter
            diffuse = np.clip(diffuse * (1 + rng.uniform(-1, 1, 3) * dr.light_color_jitter), 0, 1)
        direction = np.array([cx, cy, 0.0]) - pos
        world.add_light(
            name=f"light{i}",
            pos=pos.tolist(),
            dir=(direction / np.linalg.norm(direction)).tolist(),
            diffuse=diffuse.tolist(),
            specular=[0.2, 0.2, 0.2],
            castshadow=(i == 0),
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL if i == 1 else mujoco.mjtLightType.mjLIGHT_SPOT,
            cutoff=60,
        )
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.25, 0.25, 0.25]


GRIPPER_STIFFNESS = 1500.0  # N/m; the Menagerie's 100 N/m squeezes with ~2 N, the real hand with up to 70 N


def _add_suction_tool(spec: mujoco.MjSpec, keep_fingers: bool = False, cup: SuctionCupSpec = SUCTION) -> None:
    """The suction tool in place of the fingers: the finger bodies keep their joints and inertia (the
    joint layout is the same for both grippers) but lose their geometry; a shaft leaves the hand's flange
    and a cup body carries the lip at `SUCTION.tcp_offset`. The lip's contact is soft (its compliance).
    With `keep_fingers` (a tool changer) the fingers keep theirs: `sim.tools.ToolChanger` switches
    which tool's geometry is there."""
    for finger in PANDA.finger_bodies if not keep_fingers else ():
        for geom in list(spec.body(finger).geoms):
            spec.delete(geom)
    hand = spec.body("hand")
    shaft_end = SUCTION.tcp_offset - SUCTION.cup_height
    hand.add_geom(
        name=SUCTION_SHAFT_GEOM,
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[SUCTION.shaft_radius, (shaft_end - SUCTION.shaft_start) / 2, 0],
        pos=[0, 0, (shaft_end + SUCTION.shaft_start) / 2],
        rgba=[0.75, 0.75, 0.78, 1],
        mass=0.1,
    )
    body = hand.add_body(name=SUCTION_CUP_BODY, pos=[0, 0, SUCTION.tcp_offset - SUCTION.cup_height / 2])
    body.add_geom(
        name=SUCTION_LIP_GEOM,
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[cup.cup_radius, SUCTION.cup_height / 2, 0],
        rgba=[0.15, 0.15, 0.18, 1],
        mass=0.02,
        friction=[SUCTION.friction, 0.01, 0.0002],
        condim=4,
        solref=[0.02, 1.0],  # a soft lip: the bellows give
    )
    body.gravcomp = 1.0


def _add_suction_welds(spec: mujoco.MjSpec, bodies: list[str]) -> None:
    """One inactive weld from the cup to each object: the controller engages it when the seal model says
    the lip seals, sets its relative pose to the one at that moment, and releases it when the vacuum's
    force or moment limit is exceeded."""
    for body in bodies:
        weld = spec.add_equality(
            name=SUCTION_WELD_PREFIX + body,
            type=mujoco.mjtEq.mjEQ_WELD,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            name1=SUCTION_CUP_BODY,
            name2=body,
        )
        weld.active = False
        weld.solref = [0.01, 1.0]


def _add_robot(spec: mujoco.MjSpec, gripper: str = "parallel") -> None:
    for name in PANDA.arm_bodies:
        spec.body(name).gravcomp = 1.0
    tools = gripper_tools(gripper)
    cups = [tool_cup(tool) for tool in tools if tool_cup(tool) is not None]
    if cups:  # the lip as the first cup's (a tool changer resizes it: sim.tools)
        _add_suction_tool(spec, keep_fingers="parallel" in tools, cup=cups[0])
    # Stiffer finger servo (same 0..255 command range, same 100 N force limit).
    servo = spec.actuator("actuator8")
    servo.gainprm[0] = GRIPPER_STIFFNESS * 0.04 / 255
    servo.biasprm[1] = -GRIPPER_STIFFNESS
    servo.biasprm[2] = -0.05 * GRIPPER_STIFFNESS
    # The fingers never touch each other: their joint limits stop them at zero gap. With their contact on,
    # fingers squeezed together by a wall (a sweep through a tote's wall, since fixed) went 10 mm through
    # each other (the gap read -20 mm) and the contact held them interlocked: every later grasp "missed".
    left, right = PANDA.finger_bodies
    spec.add_exclude(bodyname1=left, bodyname2=right)
    spec.body("hand").add_site(
        name=PANDA.tcp_site, pos=[0, 0, tcp_offset(gripper)], size=[0.005, 0.005, 0.005], group=4
    )
    for light in list(spec.lights):
        if light.name == "top":
            spec.delete(light)


def add_bin(parent: mujoco.MjsBody, bin_cfg: BinConfig, material: str = "") -> None:
    """The bin's floor and four walls (boxes in a static body named "bin")."""
    lx, ly, lz = bin_cfg.inner_size
    t, tf = bin_cfg.wall_thickness, bin_cfg.floor_thickness
    cx, cy = bin_cfg.center_xy
    bin_body = parent.add_body(name="bin", pos=[cx, cy, 0])
    walls = {
        "bin_floor": ([lx / 2 + t, ly / 2 + t, tf / 2], [0, 0, tf / 2]),
        "bin_wall_xpos": ([t / 2, ly / 2 + t, lz / 2], [lx / 2 + t / 2, 0, tf + lz / 2]),
        "bin_wall_xneg": ([t / 2, ly / 2 + t, lz / 2], [-lx / 2 - t / 2, 0, tf + lz / 2]),
        "bin_wall_ypos": ([lx / 2, t / 2, lz / 2], [0, ly / 2 + t / 2, tf + lz / 2]),
        "bin_wall_yneg": ([lx / 2, t / 2, lz / 2], [0, -ly / 2 - t / 2, tf + lz / 2]),
    }
    for name, (size, pos) in walls.items():
        bin_body.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=size,
            pos=pos,
            material=material,
            group=SCENERY_GROUP,
            friction=list(BIN_FRICTION),
        )


def set_physics_options(spec: mujoco.MjSpec, timestep: float) -> None:
    """The solver settings every world here is simulated with (the scene's and the push predictor's)."""
    spec.option.timestep = timestep
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.noslip_iterations = 2


def collision_part_masses(model: ObjectModel) -> list[float]:
    """The object's mass shared among its convex collision parts by volume."""
    volumes = np.array(
        [max(trimesh.Trimesh(v, f, process=False).convex_hull.volume, 1e-9) for v, f in model.collision_parts]
    )
    return (model.mass * volumes / volumes.sum()).tolist()


def add_collision_mesh_assets(spec: mujoco.MjSpec, model: ObjectModel, key: str) -> list[str]:
    """One mesh asset per convex collision part of the object; returns their names."""
    names = []
    for k, (vertices, _faces) in enumerate(model.collision_parts):
        name = f"{key}_part{k}"
        spec.add_mesh(name=name, uservert=np.asarray(vertices, np.float32).ravel().tolist())
        names.append(name)
    return names


def add_collision_geoms(
    body: mujoco.MjsBody, model: ObjectModel, parts: list[str], masses: list[float]
) -> None:
    """The object's physical geoms (its convex parts, with its friction and contact softness)."""
    for k, (part, mass) in enumerate(zip(parts, masses, strict=True)):
        body.add_geom(
            name=f"{body.name}_col{k}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=part,
            mass=mass,
            group=OBJECT_COLLISION_GROUP,
            friction=[model.friction, 0.01, 0.0002],
            condim=4,
            rgba=[0.5, 0.5, 0.5, 0.0],
            solref=[0.004, 1.0],
        )


def _add_object_assets(spec: mujoco.MjSpec, model: ObjectModel, key: str) -> tuple[list[str], list[float]]:
    """Visual mesh, texture, material and collision meshes of one object; returns part names and masses."""
    _textured_material(spec, f"{key}_mat", model.texture, specular=0.3, shininess=0.3)
    spec.add_mesh(
        name=f"{key}_visual",
        uservert=model.vertices.astype(np.float32).ravel().tolist(),
        userface=model.faces.astype(np.int32).ravel().tolist(),
        usertexcoord=model.face_uvs.reshape(-1).tolist(),
        userfacetexcoord=np.arange(model.faces.size, dtype=np.int32).tolist(),
        inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL,
    )
    return add_collision_mesh_assets(spec, model, key), collision_part_masses(model)


def _add_object(
    spec: mujoco.MjSpec, index: int, model: ObjectModel, mesh_key: str, parts: list[str], masses: list[float]
) -> str:
    body_name = f"obj{index}"
    body = spec.worldbody.add_body(name=body_name, pos=[0, 0, -1.0 - index])
    body.add_freejoint(name=f"{body_name}_joint")
    body.add_geom(
        name=f"{body_name}_visual",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=f"{mesh_key}_visual",
        material=f"{mesh_key}_mat",
        contype=0,
        conaffinity=0,
        group=OBJECT_VISUAL_GROUP,
        mass=0,
    )
    add_collision_geoms(body, model, parts, masses)
    return body_name


def build_spec(config: SceneConfig, models: list[ObjectModel], rng: np.random.Generator) -> BuiltSpec:
    """The scene's MjSpec with every object parked below the table (placed by the dropper)."""
    spec = mujoco.MjSpec.from_file(str(assets.panda_mjcf())) if config.with_robot else mujoco.MjSpec()
    spec.modelname = "binpick"
    set_physics_options(spec, config.timestep)
    if (
        len(models) > DEFAULT_ARENA_OBJECTS
    ):  # dense bins: room for their contacts (MuJoCo warns and drops them)
        spec.memory = ARENA_BYTES_PER_OBJECT * len(models)
    intr = config.camera.intrinsics
    spec.visual.global_.offwidth = max(intr.width, 640)
    spec.visual.global_.offheight = max(intr.height, 480)
    spec.visual.quality.shadowsize = 2048
    # No multisampling: it would blend segmentation id colours at object edges (and costs 30 % here).
    spec.visual.quality.offsamples = 0
    if config.with_robot:
        _add_robot(spec, config.gripper)
        if config.hand_camera:
            spec.body("hand").add_camera(
                name=HAND_CAMERA, pos=list(HAND_CAMERA_POS), quat=list(HAND_CAMERA_QUAT), fovy=intr.fovy_deg
            )
    _add_scenery(spec, config, rng)

    T_world_cam = overhead_camera_pose(config)
    if config.randomization is not None:
        T_world_cam = _jitter_pose(T_world_cam, rng, config.randomization)
    viewer_pose = look_at(
        np.array([1.25, -0.75, 0.85]), np.array([0.45, 0.0, 0.1]), np.array([0.5, 0.9, 0.0])
    )
    spec.worldbody.add_camera(
        name=VIEWER, pos=viewer_pose[:3, 3].tolist(), quat=mujoco_quat(viewer_pose).tolist(), fovy=50
    )
    spec.worldbody.add_camera(
        name=OVERHEAD,
        pos=T_world_cam[:3, 3].tolist(),
        quat=mujoco_quat(T_world_cam).tolist(),
        fovy=intr.fovy_deg,
    )

    mesh_keys: dict[str, tuple[str, list[str], list[float]]] = {}
    bodies = []
    for i, model in enumerate(models):
        if model.name not in mesh_keys:
            key = f"m{len(mesh_keys)}"
            mesh_keys[model.name] = (key, *_add_object_assets(spec, model, key))
        key, parts, masses = mesh_keys[model.name]
        bodies.append(_add_object(spec, i, model, key, parts, masses))
    if config.with_robot and any(tool_cup(tool) for tool in gripper_tools(config.gripper)):
        _add_suction_welds(spec, bodies)
    return BuiltSpec(spec=spec, object_bodies=bodies, T_world_cam=T_world_cam)
