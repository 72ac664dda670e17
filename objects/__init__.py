"""Object library: meshes in metres with textures, symmetries, convex parts and grasps; splits."""

import os

# MuJoCo picks its GL backend when first imported: default to headless EGL, honour a user's choice.
os.environ.setdefault("MUJOCO_GL", "egl")

from objects.errors import BinpickError, ObjectLoadError, UnknownObjectError
from objects.grasps import GraspSet
from objects.library import load_object, split_names, split_of
from objects.mesh_io import load_mesh_file
from objects.model import ContinuousSymmetry, ObjectModel, SurfaceSample

__all__ = [
    "BinpickError",
    "ContinuousSymmetry",
    "GraspSet",
    "ObjectLoadError",
    "ObjectModel",
    "SurfaceSample",
    "UnknownObjectError",
    "load_mesh_file",
    "load_object",
    "split_names",
    "split_of",
]
