"""Scene objects built from pybullet primitives by the kit itself (no copied meshes).

Every builder takes the pybullet ``client`` explicitly and returns the new body id. Poses are
(position (3,) metres, yaw rad) in the world frame; each body's origin is the centre of its
footprint at the height given (bowls are centred on their origin, unlike the benchmark's mesh,
which sits 2.7 cm off its URDF origin).
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from ..perception.geometry import yaw_to_quat

WORKSPACE_RGBA = (0.2, 0.2, 0.2, 1.0)  # the benchmark's dark table, renders about RGB (47, 47, 47)
GROUND_RGBA = (0.94, 0.94, 0.94, 1.0)

BLOCK_SIZE = 0.04
BOWL_RADIUS = 0.06  # outer rim radius, as the benchmark's bowl (rim 0.061-0.063 m)
BOWL_HEIGHT = 0.035


def add_ground_and_workspace(client: int) -> tuple[int, int]:
    """The collision ground plane at z = 0 and the visual-only dark workspace surface over
    x in [0.25, 0.75], y in [-0.5, 0.5] (its top at z = 0.0005 so that every camera reconstructs it
    inside the heightmap's z range). Returns (ground id, workspace id)."""
    plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    ground_vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[3, 3, 0.0005], rgbaColor=GROUND_RGBA,
                                     visualFramePosition=[0, 0, -0.0015], physicsClientId=client)
    ground = p.createMultiBody(0, plane, ground_vis, [0, 0, 0], physicsClientId=client)
    p.changeDynamics(ground, -1, lateralFriction=1.0, physicsClientId=client)
    ws_vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.25, 0.5, 0.0005], rgbaColor=WORKSPACE_RGBA,
                                 physicsClientId=client)
    workspace = p.createMultiBody(0, -1, ws_vis, [0.5, 0, 0], physicsClientId=client)
    return ground, workspace


def _body(client: int, collision: int, visual: int, mass: float, position, yaw: float, friction=1.0) -> int:
    body = p.createMultiBody(mass, collision, visual, list(map(float, position)), yaw_to_quat(yaw),
                             physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=friction, rollingFriction=1e-4, physicsClientId=client)
    return body


def add_box(client: int, size, rgba, position, yaw: float = 0.0, mass: float = 0.01,
            fixed: bool = False, friction: float = 1.0) -> int:
    """A box of full extents ``size`` (3,) m centred at ``position``. Blocks: size 0.04, 0.01 kg."""
    half = [s / 2 for s in size]
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=client)
    return _body(client, col, vis, 0.0 if fixed else mass, position, yaw, friction)


def add_block(client: int, rgba, position, yaw: float = 0.0) -> int:
    """The benchmark's 4 cm stacking block (0.01 kg); ``position`` is its centre (z = 0.02 on the table)."""
    return add_box(client, (BLOCK_SIZE,) * 3, rgba, position, yaw)


def _bowl_shapes(n_walls: int = 16, thickness: float = 0.006) -> dict:
    """Shape-array arguments of a bowl: a floor disk and a ring of ``n_walls`` wall boxes."""
    kinds, half, radii, lengths, pos, quat = [p.GEOM_CYLINDER], [[0, 0, 0]], [BOWL_RADIUS - thickness], \
        [0.004], [[0, 0, 0.002]], [(0, 0, 0, 1)]
    r = BOWL_RADIUS - thickness / 2
    tangential = np.pi * BOWL_RADIUS / n_walls * 1.1  # half length, with a little overlap
    for i in range(n_walls):
        a = 2 * np.pi * i / n_walls
        kinds.append(p.GEOM_BOX)
        # Walls start 2 mm up, on the floor: only the floor touches the ground, which keeps the
        # contact count (and the physics step cost) of a resting movable bowl small.
        half.append([thickness / 2, tangential, (BOWL_HEIGHT - 0.002) / 2])
        radii.append(0)
        lengths.append(0)
        pos.append([r * np.cos(a), r * np.sin(a), (BOWL_HEIGHT + 0.002) / 2])
        quat.append(yaw_to_quat(a))
    return dict(shapeTypes=kinds, halfExtents=half, radii=radii, lengths=lengths, pos=pos, quat=quat)


def add_bowl(client: int, rgba, position, yaw: float = 0.0, fixed: bool = True) -> int:
    """A shallow bowl (outer radius 0.06 m, height 0.035 m) centred on ``position`` (z = 0 on the
    table). Target bowls are fixed; distractor bowls are movable (0.1 kg), as in the benchmark."""
    s = _bowl_shapes()
    col = p.createCollisionShapeArray(s["shapeTypes"], radii=s["radii"], halfExtents=s["halfExtents"],
                                      lengths=s["lengths"], collisionFramePositions=s["pos"],
                                      collisionFrameOrientations=s["quat"], physicsClientId=client)
    vis = p.createVisualShapeArray(s["shapeTypes"], radii=s["radii"], halfExtents=s["halfExtents"],
                                   lengths=s["lengths"], visualFramePositions=s["pos"],
                                   visualFrameOrientations=s["quat"], physicsClientId=client)
    body = _body(client, col, vis, 0.0 if fixed else 0.1, position, yaw)
    p.changeVisualShape(body, -1, rgbaColor=rgba, physicsClientId=client)
    return body


SMALL_BLOCK_SIZE = 0.01  # the benchmark's small block: 1 cm cube, 1 g, friction 0.5


def add_small_block(client: int, rgba, position, yaw: float = 0.0) -> int:
    """A 1 cm cube of 0.001 kg with friction 0.5 (separating-piles); ``position`` is its centre."""
    return add_box(client, (SMALL_BLOCK_SIZE,) * 3, rgba, position, yaw, mass=0.001, friction=0.5)


def add_visual_bars(client: int, rgba, position, yaw: float, bars) -> int:
    """A fixed, visual-only body of flat bars lying on the table (zone outlines, the rope's square).

    bars: [(centre (x, y), extents (dx, dy))] in the body frame, metres; every bar is 1 mm tall
    with its base on the table. No collision shape: objects slide over it and it never blocks a
    push or a descent, as the benchmark's zone and square markers.
    """
    bars = list(bars)
    vis = p.createVisualShapeArray(
        [p.GEOM_BOX] * len(bars), halfExtents=[[dx / 2, dy / 2, 0.0005] for _, (dx, dy) in bars],
        visualFramePositions=[[x, y, 0.0005] for (x, y), _ in bars], physicsClientId=client)
    body = p.createMultiBody(0, -1, vis, list(map(float, position)), yaw_to_quat(yaw), physicsClientId=client)
    p.changeVisualShape(body, -1, rgbaColor=rgba, physicsClientId=client)
    return body
