"""The twenty 2-D kitting shapes of assembling-kits and packing-shapes, built from outlines.

Each shape is a 2-D outline drawn in a unit frame (x right, y up, the shape inside [-1, 1]^2,
its rotation centre at the origin) as a union of convex polygons: letters, the ring and the star
are concave or have holes, and a union of convex pieces triangulates trivially (a fan per piece)
while keeping every hole and notch. The outline is scaled by ``SHAPE_HALF`` (0.03 m, so 6 x 6 cm
as the benchmark's meshes scaled by 0.003) and extruded to a prism.

Bodies (all poses in the world frame, metres and yaw in rad; the body origin is the outline's
origin at mid-height of the prism):
    add_shape: the 2 cm tall movable object. Visual = the true extruded outline (an in-memory
        pybullet mesh); collision = the outline's convex hull, as in the benchmark (its OBJ files
        have one group, which pybullet turns into one convex hull), so letter holes and notches
        exist only visually. The top face is flat: suction works anywhere on the visible mask.
    add_hole: the 2 mm dark-grey silhouette of a kit hole, fixed and visual-only (no collision):
        a placed object rests on the kit plate and the pose metric checks only xy and yaw.

Mesh data is computed once per (shape, height) and cached, so creating a body costs a few
pybullet calls (about a millisecond). pybullet does not report the vertices of in-memory meshes,
so each body also carries its mesh as OBJ text in pybullet user data (key ``MESH_OBJ_KEY``); the
meshcat mirror (``gem_lite.viz.scene``) draws it from there.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pybullet as p

from ..errors import InputError
from ..perception.geometry import yaw_to_quat

SHAPE_NAMES = (
    "letter R shape", "letter A shape", "triangle", "square", "plus", "letter T shape", "diamond",
    "pentagon", "rectangle", "flower", "star", "circle", "letter G shape", "letter V shape",
    "letter E shape", "letter L shape", "ring", "hexagon", "heart", "letter M shape",
)
"""Benchmark names by shape id 0-19 (they are the instruction words)."""

_TAU = 2 * np.pi
SYMMETRY = (_TAU, _TAU, _TAU / 3, np.pi / 2, np.pi / 2, _TAU, np.pi, _TAU / 5, np.pi, np.pi / 2,
            _TAU / 5, 0.0, _TAU, _TAU, _TAU, _TAU, 0.0, _TAU / 6, _TAU, _TAU)
"""Rotational symmetry (rad) per shape id, the benchmark's table: yaw errors are taken modulo
it; 2 pi = asymmetric, 0 = rotation ignored (circle, ring)."""

TRAIN_SHAPES = tuple(range(14))
TEST_SHAPES = tuple(range(14, 20))
ALL_SHAPES = tuple(range(20))

SHAPE_HALF = 0.03  # m: the unit outline is scaled by this (a 6 x 6 cm footprint)
SHAPE_HEIGHT = 0.02  # m, the objects' thickness
HOLE_HEIGHT = 0.002  # m, the kit holes' silhouettes
SHAPE_MASS = 0.01
"""kg. The benchmark's shapes weigh 0.1 kg, but this kit's arm is light: a 0.1 kg shape grasped
2-3 cm off its centre bends the wrist and turns it about the tool axis while carried, which
cost 10 % of the oracle's kitting score; at 0.01 kg (the blocks' mass) none is lost."""
HOLE_RGBA = (0.2, 0.2, 0.2, 1.0)

MESH_OBJ_KEY = "gem_lite.mesh_obj"
"""pybullet user-data key under which a body's in-memory visual mesh is stored as OBJ text
(the same literal as ``gem_lite.viz.scene.MESH_OBJ_KEY``; viz does not import sim)."""


def split_shapes(split: str, full: bool = False) -> tuple[int, ...]:
    """Shape ids a scene may use: 0-13 when training, 14-19 for val and test (the benchmark's
    unseen shapes); ``full`` (the '-full' variants) uses all 20 in every split."""
    if split not in ("train", "val", "test"):
        raise InputError(f"unknown split {split!r}; valid splits: train, val, test")
    if full:
        return ALL_SHAPES
    return TRAIN_SHAPES if split == "train" else TEST_SHAPES


# ----------------------------------------------------------------------------- 2-D outlines
def _rect(x0: float, y0: float, x1: float, y1: float) -> list:
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def _ngon(n: int, rx: float = 1.0, ry: float | None = None, centre=(0.0, 0.0), phase: float = np.pi / 2,
          turn: float = 0.0) -> np.ndarray:
    """(n, 2) vertices of a regular n-gon (or an ellipse's n-gon with radii rx, ry), the first at
    angle ``phase``, then turned by ``turn`` about the origin."""
    a = phase + _TAU * np.arange(n) / n
    pts = np.stack([centre[0] + rx * np.cos(a), centre[1] + (rx if ry is None else ry) * np.sin(a)], 1)
    c, s = np.cos(turn), np.sin(turn)
    return pts @ np.array([[c, s], [-s, c]])


def _arc(r_in: float, r_out: float, a0: float, a1: float, n: int) -> list:
    """A ring sector from angle a0 to a1 (degrees) as n convex quads."""
    a = np.deg2rad(np.linspace(a0, a1, n + 1))
    return [[(r_in * np.cos(a[k]), r_in * np.sin(a[k])), (r_out * np.cos(a[k]), r_out * np.sin(a[k])),
             (r_out * np.cos(a[k + 1]), r_out * np.sin(a[k + 1])), (r_in * np.cos(a[k + 1]), r_in * np.sin(a[k + 1]))]
            for k in range(n)]


def _star(n: int = 5, r_out: float = 1.0, r_in: float = 0.42) -> list:
    """A star: the inner n-gon plus one triangle per point."""
    inner = _ngon(n, r_in, phase=np.pi / 2 + np.pi / n)
    outer = _ngon(n, r_out)
    return [inner] + [[outer[k], inner[k - 1], inner[k]] for k in range(n)]


_OUTLINES = {  # shape id -> convex pieces of the unit outline
    0: lambda: [_rect(-0.8, -1, -0.35, 1), _rect(-0.35, 0.65, 0.3, 1), _rect(-0.35, -0.05, 0.3, 0.3),
                [(0.3, -0.05), (0.6, -0.05), (0.8, 0.15), (0.8, 0.8), (0.6, 1), (0.3, 1)],
                [(-0.1, -0.05), (0.35, -0.05), (0.85, -1), (0.4, -1)]],
    1: lambda: [[(-0.95, -1), (-0.5, -1), (0.22, 1), (-0.22, 1)], [(0.5, -1), (0.95, -1), (0.22, 1), (-0.22, 1)],
                _rect(-0.45, -0.35, 0.45, -0.05)],
    2: lambda: [_ngon(3)],
    3: lambda: [_rect(-0.8, -0.8, 0.8, 0.8)],
    4: lambda: [_rect(-1, -0.3, 1, 0.3), _rect(-0.3, -1, 0.3, 1)],
    5: lambda: [_rect(-1, 0.55, 1, 1), _rect(-0.25, -1, 0.25, 0.55)],
    6: lambda: [[(0, -1), (0.6, 0), (0, 1), (-0.6, 0)]],
    7: lambda: [_ngon(5)],
    8: lambda: [_rect(-1, -0.5, 1, 0.5)],
    9: lambda: [_ngon(16, 0.45)] + [_ngon(12, 0.4, 0.32, centre=(0.6, 0), turn=k * np.pi / 2) for k in range(4)],
    10: lambda: _star(),
    11: lambda: [_ngon(32)],
    12: lambda: _arc(0.55, 1.0, 45, 360, 14) + [_rect(0.05, 0.0, 0.95, 0.3)],
    13: lambda: [[(-1, 1), (-0.55, 1), (0.22, -1), (-0.22, -1)], [(1, 1), (0.55, 1), (-0.22, -1), (0.22, -1)]],
    14: lambda: [_rect(-0.8, -1, -0.35, 1), _rect(-0.35, 0.6, 0.8, 1), _rect(-0.35, -0.2, 0.6, 0.2),
                 _rect(-0.35, -1, 0.8, -0.6)],
    15: lambda: [_rect(-0.7, -1, -0.2, 1), _rect(-0.2, -1, 0.7, -0.55)],
    16: lambda: _arc(0.55, 1.0, 0, 360, 24),
    17: lambda: [_ngon(6, phase=0.0)],
    18: lambda: [_ngon(16, 0.5, centre=(-0.47, 0.35)), _ngon(16, 0.5, centre=(0.47, 0.35)),
                 [(-0.97, 0.35), (0.97, 0.35), (0, -1)]],
    19: lambda: [_rect(-1, -1, -0.6, 1), _rect(0.6, -1, 1, 1), [(-1, 1), (-0.55, 1), (0.2, -0.4), (-0.2, -0.4)],
                 [(1, 1), (0.55, 1), (-0.2, -0.4), (0.2, -0.4)]],
}


def _turn(a, b, c) -> float:
    """z of (b - a) x (c - a): > 0 when a -> b -> c turns counter-clockwise."""
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def convex_hull_2d(points) -> np.ndarray:
    """(K, 2) counter-clockwise convex hull of (N, 2) points (Andrew's monotone chain), without
    collinear points."""
    pts = sorted(set(map(tuple, np.round(np.asarray(points, float), 12))))

    def half(seq):
        out = []
        for q in seq:
            while len(out) >= 2 and _turn(out[-2], out[-1], q) <= 1e-12:
                out.pop()
            out.append(q)
        return out[:-1]
    return np.array(half(pts) + half(pts[::-1]))


def _check_shape_id(shape_id) -> int:
    if not isinstance(shape_id, (int, np.integer)) or not 0 <= shape_id < len(SHAPE_NAMES):
        raise InputError(f"shape id must be an int in 0..{len(SHAPE_NAMES) - 1}, got {shape_id!r}")
    return int(shape_id)


@functools.lru_cache(maxsize=None)
def outline(shape_id: int) -> tuple[np.ndarray, ...]:
    """Convex pieces of shape ``shape_id``'s outline: (K_i, 2) counter-clockwise vertices each, in
    metres in the object frame (x, y; origin = the shape's rotation centre). Read-only arrays."""
    pieces = []
    for piece in _OUTLINES[_check_shape_id(shape_id)]():
        hull = convex_hull_2d(piece)
        if len(hull) != len(piece):  # a typo in the table would silently fill a notch otherwise
            raise InputError(f"shape {shape_id}: piece {np.round(piece, 3).tolist()} is not strictly convex")
        hull = hull * SHAPE_HALF
        hull.flags.writeable = False
        pieces.append(hull)
    return tuple(pieces)


def contains(shape_id: int, xy) -> np.ndarray:
    """(N,) bool: which of the (N, 2) object-frame points (metres) lie inside the outline."""
    xy = np.atleast_2d(np.asarray(xy, float))
    inside = np.zeros(len(xy), bool)
    for poly in outline(shape_id):
        edges = np.roll(poly, -1, 0) - poly  # (K, 2); CCW: inside is left of every edge
        rel = xy[:, None, :] - poly[None]
        inside |= np.all(edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0] >= 0, axis=1)
    return inside


def circumradius(shape_id: int) -> float:
    """Largest distance (m) of the outline from the object origin: the footprint at any yaw."""
    return float(max(np.linalg.norm(poly, axis=1).max() for poly in outline(shape_id)))


# ----------------------------------------------------------------------------- meshes
@dataclass(frozen=True)
class ShapeMesh:
    """An extruded outline, ready for pybullet (lists, since pybullet copies sequences element by
    element). vertices / normals: V (x, y, z) metres in the body frame, flat-shaded (each face has
    its own vertices). indices: 3T vertex indices, counter-clockwise seen from outside. hull: the
    convex hull's corner points (for the collision shape). obj: the same mesh as OBJ text."""

    vertices: tuple
    normals: tuple
    indices: tuple
    hull: tuple
    obj: str


def prism(poly: np.ndarray, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Extrude a convex counter-clockwise (K, 2) polygon between heights z0 < z1.

    Returns vertices (6K, 3), normals (6K, 3) and triangles (4K - 4, 3): top and bottom fans and
    one quad per edge, each face with its own vertices so that shading is flat.
    """
    k = len(poly)
    top = np.c_[poly, np.full(k, z1)]
    bottom = np.c_[poly, np.full(k, z0)]
    verts, normals, tris = [top, bottom], [np.tile([0, 0, 1.0], (k, 1)), np.tile([0, 0, -1.0], (k, 1))], []
    tris += [(0, i, i + 1) for i in range(1, k - 1)]  # top fan, normal +z
    tris += [(k, k + i + 1, k + i) for i in range(1, k - 1)]  # bottom fan, reversed: normal -z
    for i in range(k):
        a, b = poly[i], poly[(i + 1) % k]
        d = b - a
        n = np.array([d[1], -d[0], 0.0]) / np.linalg.norm(d)  # outward for a CCW polygon
        base = 2 * k + 4 * i
        verts.append(np.array([[*a, z0], [*b, z0], [*b, z1], [*a, z1]]))
        normals.append(np.tile(n, (4, 1)))
        tris += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.concatenate(verts), np.concatenate(normals), np.array(tris)


def obj_text(vertices: np.ndarray, triangles: np.ndarray) -> str:
    """Wavefront OBJ of a triangle mesh (positions and faces only; viewers compute flat normals)."""
    lines = [f"v {x:.6g} {y:.6g} {z:.6g}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in triangles]
    return "\n".join(lines) + "\n"


@functools.lru_cache(maxsize=None)
def shape_mesh(shape_id: int, height: float = SHAPE_HEIGHT) -> ShapeMesh:
    """The outline of ``shape_id`` extruded from z = -height/2 to +height/2 (cached)."""
    verts, normals, tris, offset = [], [], [], 0
    for poly in outline(shape_id):
        v, n, t = prism(poly, -height / 2, height / 2)
        verts.append(v), normals.append(n), tris.append(t + offset)
        offset += len(v)
    verts, normals, tris = np.concatenate(verts), np.concatenate(normals), np.concatenate(tris)
    hull2 = convex_hull_2d(np.concatenate(outline(shape_id)))
    hull = np.concatenate([np.c_[hull2, np.full(len(hull2), z)] for z in (-height / 2, height / 2)])
    as_list = lambda a: tuple(map(tuple, a.tolist()))  # noqa: E731
    return ShapeMesh(as_list(verts), as_list(normals), tuple(tris.ravel().tolist()), as_list(hull),
                     obj_text(verts, tris))


# ----------------------------------------------------------------------------- bodies
def _visual(client: int, mesh: ShapeMesh, rgba) -> int:
    return p.createVisualShape(p.GEOM_MESH, vertices=mesh.vertices, indices=mesh.indices, normals=mesh.normals,
                               rgbaColor=list(rgba), physicsClientId=client)


def _attach_obj(client: int, body: int, mesh: ShapeMesh) -> None:
    """Store the visual mesh on the body's first visual shape for viewers (see module docstring)."""
    p.addUserData(body, MESH_OBJ_KEY, mesh.obj, -1, 0, physicsClientId=client)


def add_shape(client: int, shape_id: int, rgba, position, yaw: float = 0.0, mass: float = SHAPE_MASS) -> int:
    """A movable 6 x 6 x 2 cm kitting shape; ``position`` (3,) is its centre (z = 0.01 on the table).
    Collision is the convex hull of the outline; friction 1, rolling friction 1e-4."""
    mesh = shape_mesh(_check_shape_id(shape_id), SHAPE_HEIGHT)
    col = p.createCollisionShape(p.GEOM_MESH, vertices=mesh.hull, physicsClientId=client)
    body = p.createMultiBody(mass, col, _visual(client, mesh, rgba), list(map(float, position)), yaw_to_quat(yaw),
                             physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=1.0, rollingFriction=1e-4, physicsClientId=client)
    _attach_obj(client, body, mesh)
    return body


def add_hole(client: int, shape_id: int, position, yaw: float = 0.0, rgba=HOLE_RGBA) -> int:
    """A kit hole: the shape's 2 mm dark-grey silhouette, fixed and visual-only, centred at
    ``position`` (put it on the plate's top face so that it shows 1 mm above the plate)."""
    mesh = shape_mesh(_check_shape_id(shape_id), HOLE_HEIGHT)
    body = p.createMultiBody(0, -1, _visual(client, mesh, rgba), list(map(float, position)), yaw_to_quat(yaw),
                             physicsClientId=client)
    _attach_obj(client, body, mesh)
    return body

