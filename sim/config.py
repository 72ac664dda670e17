"""Scene configuration: bin, camera, settling, noise and randomisation settings (SI units)."""

from __future__ import annotations

from dataclasses import dataclass, field

from binpick.sim.camera import CameraIntrinsics

# The Panda's end effectors: the Franka hand, a suction tool (its 22 mm cup, or "suction10" ...
# "suction40": sim.panda.CUP_DIAMETERS_MM), or several on a tool changer joined by "+" (an ambidextrous
# cell, "parallel+suction": the first mounted at the start, the others in the rack; `gripper_tools`).


def gripper_tools(gripper: str) -> tuple[str, ...]:
    """The tools of a gripper setting, the one mounted at the start first: ("parallel", "suction") for
    "parallel+suction"."""
    return tuple(gripper.split("+"))


def check_gripper(gripper: str) -> str:
    """`gripper` when it names one tool or a '+'-joined set of distinct ones, else ValueError."""
    from binpick.sim.panda import CUP_DIAMETERS_MM

    known = ["parallel", "suction", *(f"suction{d}" for d in CUP_DIAMETERS_MM if d != 22)]
    tools = gripper_tools(str(gripper))
    unknown = [tool for tool in tools if tool not in known]
    if unknown or len(set(tools)) != len(tools) or not tools:
        raise ValueError(
            f"unknown gripper '{gripper}'; expected one of {known} or several joined by '+' "
            "(a tool changer: 'parallel+suction', 'suction+suction10')"
        )
    return gripper


MAX_OBJECTS = 30  # per bin: dense bins of small parts; the pick environments' action space has this size


@dataclass(frozen=True)
class BinConfig:
    """An open bin on the table; inner dimensions in metres, centred at `center_xy` in front of the robot.

    Two presets (`BinConfig.preset(name)`, `--bin` on the command line): `tray`, the default, with low
    walls because the Panda hand's palm is 0.21 m wide and sits 4 cm above the fingertips' grasp centre
    (with 0.12 m walls only ~40 % of the objects had a collision-free parallel-jaw grasp; with 0.06 m
    walls ~90 %, scripts/bench_picking.py); and `tote`, a deep industrial tote 0.40 x 0.30 x 0.20 m
    inside, the bin suction cells pick from.

    Attributes:
        inner_size: (x, y, height) inside, metres.
        wall_thickness: metres.
        floor_thickness: metres.
        center_xy: the bin's centre on the table, in the robot's base frame.
        drop_fraction: objects are dropped over this central fraction of the floor (each axis): from
            there they tumble and pile up, and fewer come to rest against a wall.
        name: the preset it came from (recorded in configs and reports).
    """

    inner_size: tuple[float, float, float] = (0.44, 0.34, 0.05)
    wall_thickness: float = 0.01
    floor_thickness: float = 0.01
    center_xy: tuple[float, float] = (0.5, 0.0)
    # Objects are dropped over this central fraction of the floor (each axis): from there they tumble
    # and pile up, and fewer come to rest against a wall, where no parallel-jaw grasp fits.
    drop_fraction: float = 0.6
    name: str = "tray"  # the preset it came from (recorded in configs and reports)

    @property
    def floor_z(self) -> float:
        """The height of the bin's floor, metres."""
        return self.floor_thickness

    @property
    def rim_z(self) -> float:
        """The height of the bin's rim, metres."""
        return self.floor_thickness + self.inner_size[2]

    @classmethod
    def preset(cls, name: str) -> BinConfig:
        """The named bin.

        Args:
            name: one of BIN_PRESETS ('tray', 'tote').

        Raises:
            ValueError: an unknown name.
        """
        if name not in BIN_PRESETS:
            raise ValueError(f"unknown bin '{name}'; expected one of {sorted(BIN_PRESETS)}")
        return BIN_PRESETS[name]

    @classmethod
    def presets(cls, names: str) -> list[BinConfig]:
        """The bins of a comma-separated list of preset names.

        Args:
            names: e.g. "tray,tote" (training data of both).
        """
        return [cls.preset(name.strip()) for name in names.split(",")]


BIN_PRESETS: dict[str, BinConfig] = {
    "tray": BinConfig(),
    # A deep tote: 0.40 x 0.30 x 0.20 m inside, 12 mm walls. The overhead camera, 0.65 m above the floor,
    # sees its whole floor (a 0.68 x 0.51 m footprint there) past the rim.
    "tote": BinConfig(inner_size=(0.40, 0.30, 0.20), wall_thickness=0.012, name="tote"),
}


@dataclass(frozen=True)
class CameraConfig:
    """The overhead RGB-D camera: straight down over the bin centre, image x along world +x.

    Attributes:
        intrinsics: the pinhole camera (resolution, focal lengths, principal point).
        height_above_floor: metres above the bin's floor.
        near: the near clipping plane, metres.
        far: the far clipping plane, metres.
        shadows: render shadows (off for clips, which re-render recorded states).
    """

    intrinsics: CameraIntrinsics = field(default_factory=CameraIntrinsics)
    height_above_floor: float = 0.65
    near: float = 0.05
    far: float = 3.0
    shadows: bool = True


@dataclass(frozen=True)
class SettleConfig:
    """When dropped objects count as at rest, and how hard to try to keep them in the bin.

    Attributes:
        max_time: simulated seconds per settling round.
        min_time: simulated seconds before anything counts as at rest.
        max_linear_speed: m/s below which an object is at rest.
        max_angular_speed: rad/s below which an object is at rest.
        max_respawns: times an object that left the bin is dropped again.
    """

    max_time: float = 4.0  # simulated seconds per settling round
    min_time: float = 0.4
    max_linear_speed: float = 0.01  # m/s
    max_angular_speed: float = 0.2  # rad/s
    max_respawns: int = 4  # per object


@dataclass(frozen=True)
class DepthNoiseConfig:
    """RealSense/Kinect-like depth noise; every term can be switched off by setting it to zero.

    Attributes:
        axial_base: metres, the axial sigma at zero depth.
        axial_quadratic: metres per m^2: sigma = base + quadratic * z^2.
        edge_threshold: metres, the depth jump that counts as a discontinuity.
        edge_dropout: the probability a pixel on a discontinuity is lost.
        grazing_angle_deg: beyond this angle between the ray and the surface normal ...
        grazing_dropout: ... pixels are lost with this probability.
        random_dropout: the probability any pixel is lost.
        quantization: metres, the depth step (0: none).
    """

    axial_base: float = 0.0005  # m, sigma at zero depth
    axial_quadratic: float = 0.0025  # m per m^2: sigma = base + quadratic * z^2
    edge_threshold: float = 0.02  # m, depth jump that counts as a discontinuity
    edge_dropout: float = 0.6  # probability a pixel on a discontinuity is lost
    grazing_angle_deg: float = 75.0  # beyond this angle between ray and surface normal ...
    grazing_dropout: float = 0.8  # ... pixels are lost with this probability
    random_dropout: float = 0.002
    quantization: float = 0.001  # m, depth step (0 = none)


@dataclass(frozen=True)
class RandomizationConfig:
    """Domain randomisation for training data.

    Attributes:
        light_position_jitter: metres.
        light_color_jitter: the per-channel multiplicative range.
        table_bin_textures: random textures on the table and the bin.
        camera_position_jitter: metres.
        camera_rotation_jitter_deg: degrees.
    """

    light_position_jitter: float = 0.3  # m
    light_color_jitter: float = 0.25  # per-channel multiplicative range
    table_bin_textures: bool = True
    camera_position_jitter: float = 0.03  # m
    camera_rotation_jitter_deg: float = 3.0


@dataclass(frozen=True)
class SceneConfig:
    """Everything that defines a bin scene besides its seed.

    Attributes:
        num_objects: objects dropped into the bin (1 to MAX_OBJECTS), unless `object_names` names them.
        split: the object split drawn from ('train', 'val', 'test').
        object_names: these objects instead of a draw from `split` (copies repeat a name).
        catalogue: a user's catalogue (`objects.catalogue`: a mesh folder, a .toml/.json file or
            bop:DIR) instead of `split`.
        pickable_only: leave out test objects the Panda hand cannot pick (`objects.library`).
        bin: the bin.
        camera: the overhead camera.
        settle: when dropped objects are at rest.
        depth_noise: the sensor's depth noise (None: perfect depth).
        randomization: domain randomisation (None: none; training data only).
        with_robot: the Panda in the scene.
        gripper: the end effector: "parallel" (the Franka hand), "suction", "suction10" ...
            "suction40", or several joined by "+" on a tool changer ("parallel+suction").
        hand_camera: an extra RGB-D camera "hand" on the Panda hand, looking along the approach.
        timestep: the physics step, seconds.
        n_procedural: procedural objects available to the train split.
        plain_colour: every object rendered in this one RGB colour instead of its texture (None: their
            own textures).
    """

    num_objects: int = 5
    split: str = "test"
    object_names: tuple[str, ...] | None = None  # fixed objects instead of a draw from `split`
    # a user's catalogue (objects.catalogue: a mesh folder, a .toml/.json file or bop:DIR) instead of `split`
    catalogue: str | None = None
    pickable_only: bool = False  # leave out test objects the Panda hand cannot pick (objects.library)
    bin: BinConfig = field(default_factory=BinConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    settle: SettleConfig = field(default_factory=SettleConfig)
    depth_noise: DepthNoiseConfig | None = field(default_factory=DepthNoiseConfig)
    randomization: RandomizationConfig | None = None
    with_robot: bool = True
    # the Panda's end effector: "parallel" (the Franka hand), "suction", or "parallel+suction" (both on a
    # tool changer: sim.tools.ToolChanger mounts one at a time)
    gripper: str = "parallel"
    hand_camera: bool = False  # an extra RGB-D camera "hand" on the Panda hand, looking along the approach
    timestep: float = 0.002
    n_procedural: int = 500  # procedural objects available to the train split
    # every object rendered in this one plain RGB colour instead of its texture (training data for bins
    # of untextured parts; None: their own textures)
    plain_colour: tuple[int, int, int] | None = None

    def __post_init__(self) -> None:
        if self.object_names is None and not 1 <= self.num_objects <= MAX_OBJECTS:
            raise ValueError(f"num_objects must be between 1 and {MAX_OBJECTS}, got {self.num_objects}")
        if self.object_names is not None and not 1 <= len(self.object_names) <= MAX_OBJECTS:
            raise ValueError(
                f"object_names must name 1 to {MAX_OBJECTS} objects, got {len(self.object_names)}"
            )
        check_gripper(self.gripper)
        if any(s <= 0 for s in self.bin.inner_size):
            raise ValueError(f"bin inner_size must be positive, got {self.bin.inner_size}")
