"""The tool changer of an ambidextrous cell (`gripper="parallel+suction"`): both tools are in the
scene's model, and the one not mounted is in the rack: its geometry neither collides nor shows, and the
TCP site sits at the mounted tool's centre point (between the finger pads, or at the cup's lip)."""

from __future__ import annotations

import mujoco
import numpy as np

from binpick.sim.builder import SUCTION_LIP_GEOM, SUCTION_SHAFT_GEOM
from binpick.sim.panda import PANDA, tcp_offset


class ToolChanger:
    """Mounts one of the tools built into a scene's model; the collision and colour settings the model
    was built with are the mounted tool's."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        fingers = {model.body(name).id for name in PANDA.finger_bodies}
        self._geoms = {
            "parallel": [g for g in range(model.ngeom) if model.geom_bodyid[g] in fingers],
            "suction": [model.geom(SUCTION_SHAFT_GEOM).id, model.geom(SUCTION_LIP_GEOM).id],
        }
        every = [g for geoms in self._geoms.values() for g in geoms]
        self._built = {
            g: (int(model.geom_contype[g]), int(model.geom_conaffinity[g]), model.geom_rgba[g].copy())
            for g in every
        }
        self._tcp = model.site(PANDA.tcp_site).id
        self.mounted = ""

    def mount(self, tool: str) -> None:
        """Put `tool` ("parallel" or "suction") on the flange and the other in the rack."""
        if tool not in self._geoms:
            raise ValueError(f"unknown tool '{tool}'; this cell has {sorted(self._geoms)}")
        model = self.model
        for name, geoms in self._geoms.items():
            for g in geoms:
                contype, conaffinity, rgba = self._built[g]
                on = name == tool
                model.geom_contype[g] = contype if on else 0
                model.geom_conaffinity[g] = conaffinity if on else 0
                model.geom_rgba[g] = rgba if on else np.array([rgba[0], rgba[1], rgba[2], 0.0])
        model.site_pos[self._tcp] = [0.0, 0.0, tcp_offset(tool)]
        self.mounted = tool
