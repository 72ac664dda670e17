"""The tool changer of a cell with several tools (`gripper="parallel+suction"`, `"suction+suction10"`):
every tool is in the scene's model, and those not mounted are in the rack: their geometry neither
collides nor shows. The suction tools share one shaft and lip, whose radius is the mounted cup's. The
TCP site sits at the mounted tool's centre point (between the finger pads, or at the cup's lip)."""

from __future__ import annotations

import mujoco
import numpy as np

from binpick.sim.builder import SUCTION_LIP_GEOM, SUCTION_SHAFT_GEOM
from binpick.sim.panda import PANDA, tcp_offset, tool_cup


class ToolChanger:
    """Mounts one of the tools built into a scene's model; the collision and colour settings the model
    was built with are the mounted tool's."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        fingers = {model.body(name).id for name in PANDA.finger_bodies}
        self._lip = model.geom(SUCTION_LIP_GEOM).id
        self._geoms = {
            "parallel": [g for g in range(model.ngeom) if model.geom_bodyid[g] in fingers],
            "suction": [model.geom(SUCTION_SHAFT_GEOM).id, self._lip],
        }
        every = [g for geoms in self._geoms.values() for g in geoms]
        self._built = {
            g: (int(model.geom_contype[g]), int(model.geom_conaffinity[g]), model.geom_rgba[g].copy())
            for g in every
        }
        self._tcp = model.site(PANDA.tcp_site).id
        self.mounted = ""

    def mount(self, tool: str) -> None:
        """Put `tool` ("parallel", "suction", "suction10", ...) on the flange and the others in the rack."""
        try:
            cup = tool_cup(tool)
        except ValueError:
            cup = None
        kind = "suction" if cup is not None else tool
        if kind not in self._geoms:
            raise ValueError(f"unknown tool '{tool}'; this cell has {sorted(self._geoms)}")
        model = self.model
        for name, geoms in self._geoms.items():
            for g in geoms:
                contype, conaffinity, rgba = self._built[g]
                on = name == kind
                model.geom_contype[g] = contype if on else 0
                model.geom_conaffinity[g] = conaffinity if on else 0
                model.geom_rgba[g] = rgba if on else np.array([rgba[0], rgba[1], rgba[2], 0.0])
        if cup is not None:  # the lip of this cup (its broad-phase bounds with it)
            half_height = float(model.geom_size[self._lip][1])
            model.geom_size[self._lip][0] = cup.cup_radius
            model.geom_rbound[self._lip] = float(np.hypot(cup.cup_radius, half_height))
            model.geom_aabb[self._lip][3:] = [cup.cup_radius, cup.cup_radius, half_height]
        model.site_pos[self._tcp] = [0.0, 0.0, tcp_offset(tool)]
        self.mounted = tool
