"""Small readers the task tests share: they look at the pybullet world, not at the task's bookkeeping."""
import collections
import re

import numpy as np
import pybullet as p

from gem_lite.sim.colors import COLORS
from gem_lite.viz import decode_commands

GEOMETRY = {p.GEOM_BOX: "BoxGeometry", p.GEOM_SPHERE: "SphereGeometry", p.GEOM_CYLINDER: "CylinderGeometry",
            p.GEOM_MESH: "_meshfile"}


def color_name(env, body: int) -> str:
    """The palette colour nearest to ``body``'s first visual shape (read from pybullet)."""
    rgb = np.array(p.getVisualShapeData(body, physicsClientId=env.client)[0][7][:3]) * 255
    return min(COLORS, key=lambda c: np.abs(np.array(COLORS[c]) - rgb).sum())


def visual_shapes(env) -> collections.Counter:
    """(body, link, geometry type) -> count, for every visual shape pybullet holds."""
    expected = collections.Counter()
    for i in range(p.getNumBodies(physicsClientId=env.client)):
        body = p.getBodyUniqueId(i, physicsClientId=env.client)
        for row in p.getVisualShapeData(body, physicsClientId=env.client):
            expected[(body, row[1], GEOMETRY[row[2]])] += 1
    return expected


def drawn_shapes(page: str) -> tuple[collections.Counter, dict[int, str]]:
    """(body, link, geometry type) -> count of the objects a replay page draws, and each body's
    mesh file text (for mesh geometries). Paths are /meshcat/pybullet/<id>_<name>/<link>/visual<k>."""
    drawn, meshes = collections.Counter(), {}
    for cmd in (c for c in decode_commands(page) if c["type"] == "set_object"):
        parts = cmd["path"].split("/")
        body = int(parts[3].split("_")[0])
        link = -1 if parts[4] == "base" else int(re.match(r"link(\d+)_", parts[4]).group(1))
        geometry = cmd["object"]["geometries"][0]
        drawn[(body, link, geometry["type"])] += 1
        if geometry["type"] == "_meshfile":
            meshes[body] = geometry["data"]
    return drawn, meshes
