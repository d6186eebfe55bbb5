"""The novel-object study's 12 objects (paper Sec. IV-C), built from the kit's primitives.

| objects | built by | shape symmetry |
|---|---|---|
| mug | ``assets.add_mug`` (picked by its handle, ``HANDLE``) | none |
| block | ``assets.add_block``, the 4 cm cube of put-block-in-bowl | pi / 2 |
| ring | ``assets.add_ring``, the middle Towers-of-Hanoi disk | any yaw |
| star, heart, triangle, hexagon, pentagon, flower | ``shapes.add_shape``, kitting shapes | ``shapes.SYMMETRY`` |
| letter E shape, letter G shape, letter R shape | ``shapes.add_shape``, kitting letters | none |

Every name is made of words the bundled tiny-sim CLIP was trained on (``ClipBackend.known_words``;
tests/test_generalisation.py checks it), so no instruction of the study reads an unknown word. The
block and the ring come from other tasks, so for the kitting shapes' own set they are new; the
kit has no other named primitive that suction can carry (a bowl's rim and hollow defeat it).

Each object is an ``ObjectKind``: its name (the instruction's word), a builder
``build(client, rgba, (x, y), yaw) -> body`` that puts it on the table at world (x, y) m and yaw
rad, the radius (m) of the circle that holds its footprint at any yaw, its shape symmetry (rad,
``Goal.pick_symmetries``) and the part a grasp must land on (None: anywhere).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pybullet as p

from .. import shapes
from ..assets import RING_OUTER, RING_THICKNESS, add_block, add_mug, add_ring
from ..colors import COLORS, rgba
from .pick_object_part_in_box import HANDLE, MUG_SPAWN_RADIUS
from .put_block_in_bowl import BLOCK_RADIUS
from .task import Part


@dataclass(frozen=True)
class ObjectKind:
    """One object of the set (see the module docstring)."""

    name: str
    build: Callable[[int, tuple, tuple[float, float], float], int]
    radius: float
    symmetry: float
    part: Part | None = None


def _shape(name: str) -> ObjectKind:
    sid = shapes.SHAPE_NAMES.index(name)

    def build(client, rgba, xy, yaw):
        return shapes.add_shape(client, sid, rgba, (*xy, shapes.SHAPE_HEIGHT / 2), yaw)

    return ObjectKind(name, build, shapes.circumradius(sid), shapes.SYMMETRY[sid])


RING_RADIUS = RING_OUTER[1]
OBJECT_SET: tuple[ObjectKind, ...] = (
    ObjectKind("mug", lambda c, rgba, xy, yaw: add_mug(c, rgba, (*xy, 0.0), yaw), MUG_SPAWN_RADIUS, 2 * np.pi,
               HANDLE),
    ObjectKind("block", lambda c, rgba, xy, yaw: add_block(c, rgba, (*xy, 0.02), yaw), BLOCK_RADIUS, np.pi / 2),
    ObjectKind("ring", lambda c, rgba, xy, yaw: add_ring(c, RING_RADIUS, rgba, (*xy, RING_THICKNESS / 2), yaw),
               RING_RADIUS, 0.0),
    *(_shape(n) for n in ("star", "heart", "triangle", "hexagon", "pentagon", "flower",
                          "letter E shape", "letter G shape", "letter R shape")),
)
OBJECT_NAMES = tuple(o.name for o in OBJECT_SET)

LINEUP_X, LINEUP_Y = (0.36, 0.5, 0.64), (-0.36, -0.12, 0.12, 0.36)  # m, a 3 x 4 grid over the task bounds


def lay_out(env) -> np.ndarray:
    """A picture of the whole set: remove the task objects of ``env``'s current scene and put the
    12 objects on a 3 x 4 grid (object k at cell k of ``LINEUP_X`` x ``LINEUP_Y``, x-major), yaw 0,
    in the palette's colours but brown. No physics is stepped (they stay where they are put); reset ``env`` before
    the next episode. Returns the (12, 2) world xy (m) of the objects, in ``OBJECT_SET`` order."""
    for body in list(env.objects):
        p.removeBody(body, physicsClientId=env.client)
    env.objects.clear(), env.movable.clear(), env.labels.clear()
    colors = [c for c in COLORS if c != "brown"]
    xy = np.array([(x, y) for x in LINEUP_X for y in LINEUP_Y])
    for k, (kind, (x, y)) in enumerate(zip(OBJECT_SET, xy)):
        kind.build(env.client, rgba(colors[k % len(colors)]), (float(x), float(y)), 0.0)
    return xy
