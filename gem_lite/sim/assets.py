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


# ----- compound bodies of the sequential, packing and mug tasks --------------------------------
def local_to_world(position, yaw: float, offset) -> list[float]:
    """World position of ``offset`` (3,) m given in a frame at ``position`` turned by ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    dx, dy, dz = offset
    return [float(position[0] + c * dx - s * dy), float(position[1] + s * dx + c * dy), float(position[2] + dz)]


def _shape_arrays(shapes: list) -> dict:
    """pybullet's parallel shape-array arguments for ``shapes`` (see ``_compound``)."""
    return {"shapeTypes": [p.GEOM_BOX if kind == "box" else p.GEOM_CYLINDER for kind, *_ in shapes],
            "halfExtents": [list(dims) if kind == "box" else [0, 0, 0] for kind, dims, *_ in shapes],
            "radii": [0.0 if kind == "box" else dims[0] for kind, dims, *_ in shapes],
            "lengths": [0.0 if kind == "box" else dims[1] for kind, dims, *_ in shapes]}


def _compound(client: int, shapes: list, rgba, position, yaw: float, mass: float, friction: float = 1.0,
              collision: list | None = None) -> int:
    """One body from primitive ``shapes``: ("box", half extents (3,), offset (3,), local yaw) or
    ("cylinder", (radius, length), offset, local yaw), offsets in the body frame. ``collision``:
    other shapes to collide with (default: the visual ones)."""
    def frames(shapes):
        return [list(map(float, offset)) for *_, offset, _ in shapes], [yaw_to_quat(a) for *_, a in shapes]

    collision = shapes if collision is None else collision
    col_pos, col_quat = frames(collision)
    vis_pos, vis_quat = frames(shapes)
    col = p.createCollisionShapeArray(**_shape_arrays(collision), collisionFramePositions=col_pos,
                                      collisionFrameOrientations=col_quat, physicsClientId=client)
    vis = p.createVisualShapeArray(**_shape_arrays(shapes), visualFramePositions=vis_pos,
                                   visualFrameOrientations=vis_quat, physicsClientId=client)
    body = _body(client, col, vis, mass, position, yaw, friction)
    p.changeVisualShape(body, -1, rgbaColor=rgba, physicsClientId=client)
    return body


STAND_TILE = 0.05  # m, side of a stacking-stand tile (5 mm thick)
STAND_TILE_Y = (-0.05, 0.0, 0.05)  # tile centres along the stand's y: lightest, middle, darkest brown


def add_stacking_stand(client: int, position, yaw: float, browns) -> tuple[int, int, int]:
    """The block-pyramid base: three fixed 0.05 x 0.05 x 0.005 tiles along the stand's y at
    ``STAND_TILE_Y``, coloured ``browns`` (3 RGBA, lightest first). ``position``: the middle tile's
    centre (z = 0.0025 on the table). Separate bodies, so each tile is its own segmentation id
    (the place phrase "the lightest brown block" names one tile). Returns the tile ids."""
    return tuple(add_box(client, (STAND_TILE, STAND_TILE, 0.005), rgba, local_to_world(position, yaw, (0, y, 0)), yaw,
                         fixed=True) for y, rgba in zip(STAND_TILE_Y, browns))


HANOI_TILE, HANOI_TILE_HEIGHT = 0.12, 0.01  # m, side and thickness of a Hanoi tile (its top: z = 0.01)
HANOI_ROD_Y = (-0.12, 0.0, 0.12)  # rod (and tile) centres along the stand's y
HANOI_ROD = (0.005, 0.05, 0.03)  # rod radius, length and centre height above the tile centre (m)


def add_hanoi_stand(client: int, position, yaw: float, browns) -> tuple[int, int, int]:
    """The Towers-of-Hanoi stand: three fixed tiles 0.12 x 0.12 x 0.01 along the stand's y, each
    with its rod (a cylinder r 0.005 m, 0.05 m long, friction 0.5), coloured ``browns``
    (lightest first). ``position``: the middle tile's centre (z = 0.005). Returns the three
    tile-and-rod ids, one per rod, so a place phrase such as "the lighter brown side" names one body."""
    radius, length, height = HANOI_ROD
    shapes = [("box", (HANOI_TILE / 2, HANOI_TILE / 2, HANOI_TILE_HEIGHT / 2), (0, 0, 0), 0.0),
              ("cylinder", (radius, length), (0, 0, height), 0.0)]
    return tuple(_compound(client, shapes, rgba, local_to_world(position, yaw, (0, y, 0)), yaw, 0.0, friction=0.5)
                 for y, rgba in zip(HANOI_ROD_Y, browns))


RING_INNER, RING_THICKNESS = 0.015, 0.01  # m, the benchmark's Hanoi disks
RING_OUTER = (0.030, 0.035, 0.040)  # m, disks 0 (smallest), 1, 2


def add_ring(client: int, outer_radius: float, rgba, position, yaw: float = 0.0, n_segments: int = 8) -> int:
    """A Hanoi disk: a flat ring (inner radius 0.015 m, ``outer_radius``, 0.01 m thick, 0.1 kg) made
    of ``n_segments`` radial boxes, so it is a true ring with a hole (a compound of convex pieces,
    as the benchmark's 8-piece mesh), not a convex disk that would rest on the rod's top.
    ``position``: its centre."""
    tangential = outer_radius * np.tan(np.pi / n_segments)  # half width: segments meet at the rim
    radial = (outer_radius - RING_INNER) / 2
    shapes = []
    for i in range(n_segments):
        a = 2 * np.pi * i / n_segments
        r = RING_INNER + radial
        shapes.append(("box", (radial, tangential, RING_THICKNESS / 2), (r * np.cos(a), r * np.sin(a), 0), a))
    return _compound(client, shapes, rgba, position, yaw, 0.1)


CONTAINER_WALL = 0.002  # m, floor and wall thickness of the brown box
CONTAINER_FOOTING = 0.05  # m of floor collision below the table


def add_container(client: int, size, rgba, position, yaw: float = 0.0) -> int:
    """An open box (the benchmark's container): a 2 mm floor and four 2 mm walls, outer size
    ``size`` (zx, zy, zh) m, fixed, friction 0.3. ``position``: its centre (z = zh / 2 on the
    table, so its floor is at z = 0).

    The floor's collision reaches ``CONTAINER_FOOTING`` below the table (the visual is 2 mm): an
    object pressed down faster than a 2 mm floor can resolve would be ejected downwards through
    it; a deep footing pushes it back up, as the ground does."""
    zx, zy, zh = size
    t = CONTAINER_WALL
    walls = [("box", (t / 2, zy / 2, zh / 2), (zx / 2 - t / 2, 0, 0), 0.0),
             ("box", (t / 2, zy / 2, zh / 2), (-zx / 2 + t / 2, 0, 0), 0.0),
             ("box", (zx / 2, t / 2, zh / 2), (0, zy / 2 - t / 2, 0), 0.0),
             ("box", (zx / 2, t / 2, zh / 2), (0, -zy / 2 + t / 2, 0), 0.0)]
    floor = ("box", (zx / 2, zy / 2, t / 2), (0, 0, -zh / 2 + t / 2), 0.0)
    footing = ("box", (zx / 2, zy / 2, (t + CONTAINER_FOOTING) / 2), (0, 0, -zh / 2 + (t - CONTAINER_FOOTING) / 2), 0.0)
    return _compound(client, [floor] + walls, rgba, position, yaw, 0.0, friction=0.3, collision=[footing] + walls)


MUG_RADIUS, MUG_HEIGHT, MUG_WALL = 0.03, 0.06, 0.005  # m, outer radius, height, wall thickness
MUG_HANDLE = ((MUG_RADIUS, -0.01, 0.012), (MUG_RADIUS + 0.025, 0.01, MUG_HEIGHT))
"""(lo, hi) of the handle in the mug frame (m): a C-shaped loop 2.5 cm out along +x, 2 cm wide."""


def add_mug(client: int, rgba, position, yaw: float = 0.0, n_walls: int = 12) -> int:
    """A mug (0.1 kg): a hollow cylinder (floor disk + ring of ``n_walls`` wall boxes, outer radius
    0.03 m, 0.06 m tall) with a C-shaped handle of three boxes on its +x side (box ``MUG_HANDLE``
    in the mug frame; its top arm is flush with the rim, so from above the handle is a 2.5 x 2 cm
    strip). ``position``: the centre of its bottom (z = 0 on the table)."""
    shapes = [("cylinder", (MUG_RADIUS - MUG_WALL, MUG_WALL), (0, 0, MUG_WALL / 2), 0.0)]
    r, tangential = MUG_RADIUS - MUG_WALL / 2, np.pi * MUG_RADIUS / n_walls * 1.1  # a little overlap
    for i in range(n_walls):
        a = 2 * np.pi * i / n_walls
        shapes.append(("box", (MUG_WALL / 2, tangential, MUG_HEIGHT / 2),
                       (r * np.cos(a), r * np.sin(a), MUG_HEIGHT / 2), a))
    (x0, y0, z0), (x1, y1, z1) = MUG_HANDLE
    bar, w = 0.008, (y1 - y0) / 2  # bar thickness, half width
    x0 -= MUG_WALL / 2  # the arms reach into the wall so the handle is one solid piece with it
    shapes += [("box", ((x1 - x0) / 2, w, bar / 2), ((x0 + x1) / 2, 0, z1 - bar / 2), 0.0),  # top arm
               ("box", ((x1 - x0) / 2, w, bar / 2), ((x0 + x1) / 2, 0, z0 + bar / 2), 0.0),  # bottom arm
               ("box", (bar / 2, w, (z1 - z0) / 2), (x1 - bar / 2, 0, (z0 + z1) / 2), 0.0)]  # outer bar
    return _compound(client, shapes, rgba, position, yaw, 0.1)
