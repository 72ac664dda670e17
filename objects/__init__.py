"""Object library: meshes in metres with textures, symmetries and convex parts; splits. (How a gripper
holds them is the robot's: `tasks.grasping.jaw_grasps`, `tasks.grasping.suction_grasps`.)"""

from binpick.objects.errors import BinpickError, ObjectLoadError, UnknownObjectError
from binpick.objects.library import load_object, split_names, split_of
from binpick.objects.mesh_io import load_mesh_file
from binpick.objects.model import ContinuousSymmetry, ObjectModel, SurfaceSample

__all__ = [
    "BinpickError",
    "ContinuousSymmetry",
    "ObjectLoadError",
    "ObjectModel",
    "SurfaceSample",
    "UnknownObjectError",
    "load_mesh_file",
    "load_object",
    "split_names",
    "split_of",
]
