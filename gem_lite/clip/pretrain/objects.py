"""Builders of tiny-sim's pretraining objects: thin adapters over ``gem_lite.sim`` asset functions.

Every builder has the same signature so ``ObjectKind`` can name it as data::

    builder(client, rgba, position, yaw, rng) -> tuple[int, ...]   # pybullet body ids

A builder that lays its object out in more than one way also takes ``variant`` (a keyword the
scene sampler sets, ``SceneObject.variant``): the rope's "heap", the ring's "on rod" and "disk K".

position: (x, y, z0) world metres, (x, y) the object's centre on the table and z0 the height of the
surface it rests on (0 on the table; a block in a bowl rests a little higher); each builder adds its
own centre height. yaw: rad about world z. rng: the object's own generator (sizes, variants), so a
scene is a pure function of its seed. All returned bodies belong to the object (its segmentation
mask is their union) and are removed after rendering. No physics is stepped: bodies stay where they
are put, so loose parts (pile blocks, rope beads) are laid out here directly.
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from ...sim import assets, shapes
from ...sim.colors import BROWNS
from ...sim.rope import BEAD_HALF, SPACING, add_rope
from ...sim.tasks.assembling_kits_seq import KIT_SIZE
from ...sim.tasks.separating_piles import outline_bars

RING_SHAPE_ID = shapes.SHAPE_NAMES.index("ring")
SQUARE_SHAPE_ID = shapes.SHAPE_NAMES.index("square")


def _at(position, dz: float) -> tuple[float, float, float]:
    """(x, y, z0) -> (x, y, z0 + dz): a body centre ``dz`` above the supporting surface."""
    return float(position[0]), float(position[1]), float(position[2]) + dz


def block(client: int, rgba, position, yaw: float, rng: np.random.Generator) -> tuple[int, ...]:
    """A 4 cm block (put-block-in-bowl, pyramid, mug distractors) or, one time in three, a box of
    random size (packing-boxes-pairs packs blocks of 2.5-5.5 cm sides)."""
    if rng.random() < 2 / 3:
        return (assets.add_block(client, rgba, _at(position, 0.02), yaw),)
    size = (*rng.uniform(0.025, 0.055, 2), rng.uniform(0.02, 0.05))
    return (assets.add_box(client, size, rgba, _at(position, size[2] / 2), yaw, fixed=True),)


def bowl(client: int, rgba, position, yaw: float, rng: np.random.Generator) -> tuple[int, ...]:
    return (assets.add_bowl(client, rgba, _at(position, 0.0), yaw),)


def ring(client: int, rgba, position, yaw: float, rng: np.random.Generator, variant: str = "") -> tuple[int, ...]:
    """A Towers-of-Hanoi disk of one of the three sizes, or the kitting "ring" shape: both tasks
    call it "the {colour} ring". variant "on rod": always a disk (it is threaded on a stand's rod);
    "disk K": disk K of ``assets.RING_OUTER`` (0 the smallest), on a rod in a Hanoi tower."""
    if variant.startswith("disk "):
        outer = assets.RING_OUTER[int(variant.split()[1])]
    elif variant == "on rod" or rng.random() < 0.5:
        outer = float(rng.choice(assets.RING_OUTER))
    else:
        return (shapes.add_shape(client, RING_SHAPE_ID, rgba, _at(position, shapes.SHAPE_HEIGHT / 2), yaw),)
    return (assets.add_ring(client, outer, rgba, _at(position, assets.RING_THICKNESS / 2), yaw),)


def square(client: int, rgba, position, yaw: float, rng: np.random.Generator) -> tuple[int, ...]:
    """A separating-piles zone (a 12 cm square outline on the table) or the kitting "square" shape."""
    if rng.random() < 0.6:
        return (assets.add_visual_bars(client, rgba, _at(position, 0.0), yaw, outline_bars()),)
    return (shapes.add_shape(client, SQUARE_SHAPE_ID, rgba, _at(position, shapes.SHAPE_HEIGHT / 2), yaw),)


def mug(client: int, rgba, position, yaw: float, rng: np.random.Generator) -> tuple[int, ...]:
    """The pick-object-part-in-box mug; its handle points along the mug frame's +x (``MUG_HANDLE``)."""
    return (assets.add_mug(client, rgba, _at(position, 0.0), yaw),)


def box(client: int, rgba, position, yaw: float, rng: np.random.Generator) -> tuple[int, ...]:
    """An open container of 8-17 cm sides, 5 cm tall (the "brown box" of the packing and mug tasks,
    drawn in every colour so that "brown" is what tells it apart)."""
    size = (*rng.uniform(0.08, 0.17, 2), 0.05)
    return (assets.add_container(client, size, rgba, _at(position, size[2] / 2), yaw),)


def pile(client: int, rgba, position, yaw: float, rng: np.random.Generator) -> tuple[int, ...]:
    """8-20 small 1 cm blocks scattered within 3.5 cm of the centre (a separating-piles pile)."""
    n = int(rng.integers(8, 21))
    r = 0.035 * np.sqrt(rng.random(n))  # uniform over the disk
    a = rng.uniform(0, 2 * np.pi, n)
    half = assets.SMALL_BLOCK_SIZE / 2
    return tuple(assets.add_small_block(client, rgba, (position[0] + ri * np.cos(ai), position[1] + ri * np.sin(ai),
                                                       position[2] + half), float(rng.uniform(0, 2 * np.pi)))
                 for ri, ai in zip(r, a))


def rope(client: int, rgba, position, yaw: float, rng: np.random.Generator, variant: str = "") -> tuple[int, ...]:
    """The align-rope bead chain (white ends, ``rgba`` inner beads) laid flat along a circular arc
    that turns by 90-270 degrees, centred on ``position`` (its bounding circle is <= 0.13 m).
    variant "heap": piled up as it lies when an align-rope episode starts (``rope_heap``)."""
    beads = add_rope(client, position[:2], rgba, rng)
    if variant == "heap":
        for bead, xyz in zip(beads, rope_heap(position, rng, len(beads))):
            p.resetBasePositionAndOrientation(bead, [float(v) for v in xyz], [0, 0, 0, 1], physicsClientId=client)
        return tuple(beads)
    turn = rng.uniform(0.5 * np.pi, 1.5 * np.pi) * rng.choice([-1.0, 1.0])
    s = np.arange(len(beads)) * SPACING                       # arc length of each bead (m)
    radius = s[-1] / abs(turn)
    theta = s / radius * np.sign(turn)
    xy = np.stack([radius * np.sin(np.abs(theta)), np.sign(turn) * radius * (1 - np.cos(theta))], 1)
    xy -= (xy.min(0) + xy.max(0)) / 2                          # centre the arc's bounding box
    c, s_ = np.cos(yaw), np.sin(yaw)
    world = xy @ np.array([[c, s_], [-s_, c]]) + np.asarray(position[:2])
    for bead, (x, y) in zip(beads, world):
        p.resetBasePositionAndOrientation(bead, [float(x), float(y), float(position[2]) + BEAD_HALF], [0, 0, 0, 1],
                                          physicsClientId=client)
    return tuple(beads)


HEAP_RADIUS = 0.035
"""m: the beads of a heap lie within this of its centre (align-rope's collapsed column covers 6-9 cm)."""


def rope_heap(position, rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) world bead centres of a collapsed rope: a chain whose xy steps are 0.8-1 bead
    spacing (the links may tilt a little), folded back into a disk of ``HEAP_RADIUS``; each bead
    rests on the table or on the earlier beads under it (three layers at most)."""
    centre = np.asarray(position[:2], float)
    xy = [centre + rng.uniform(-0.5, 0.5, 2) * HEAP_RADIUS]
    for _ in range(n - 1):
        a = rng.uniform(0, 2 * np.pi)
        step = SPACING * rng.uniform(0.8, 1.0) * np.array([np.cos(a), np.sin(a)])
        q = xy[-1] + step
        if np.hypot(*(q - centre)) > HEAP_RADIUS:  # fold back towards the centre
            q = xy[-1] - step
        xy.append(q)
    out = np.zeros((n, 3))
    for i, q in enumerate(xy):
        under = sum(np.hypot(*(q - xy[j])) < 2 * BEAD_HALF for j in range(i))
        out[i] = (*q, float(position[2]) + BEAD_HALF * (1 + 2 * min(under, 2)))
    return out


def stand_tile(client: int, rgba, position, yaw: float, rng: np.random.Generator) -> tuple[int, ...]:
    """One 5 x 5 cm tile of the block-pyramid stand in its fixed brown shade."""
    size = (assets.STAND_TILE, assets.STAND_TILE, 0.005)
    return (assets.add_box(client, size, rgba, _at(position, 0.0025), yaw, fixed=True),)


def hanoi_side(client: int, rgba, position, yaw: float, rng: np.random.Generator) -> tuple[int, ...]:
    """One 12 cm tile-and-rod of the Towers-of-Hanoi stand in its fixed brown shade: the stand is
    built whole (its only builder) and the two other sides removed."""
    sides = assets.add_hanoi_stand(client, _at(position, 0.005), yaw, [rgba] * 3)
    for body in (sides[0], sides[2]):
        p.removeBody(body, physicsClientId=client)
    return (sides[1],)


def kitting_shape(shape_id: int):
    """Builder of the 2 cm kitting object of ``shape_id`` (assembling-kits, packing-shapes)."""
    def build(client: int, rgba, position, yaw: float, rng: np.random.Generator) -> tuple[int, ...]:
        return (shapes.add_shape(client, shape_id, rgba, _at(position, shapes.SHAPE_HEIGHT / 2), yaw),)
    build.__name__ = f"kitting_shape_{shape_id}"
    return build


def kit_hole(shape_id: int):
    """Builder of a kit hole of ``shape_id``: its dark silhouette on a 10 x 10 cm piece of the
    brown kit plate (``rgba`` is ignored: kits are always brown, holes always dark grey)."""
    def build(client: int, rgba, position, yaw: float, rng: np.random.Generator) -> tuple[int, ...]:
        plate = assets.add_box(client, (0.1, 0.1, KIT_SIZE[2]), (*BROWNS["brown"], 1.0),
                               _at(position, KIT_SIZE[2] / 2), yaw, fixed=True)
        return plate, shapes.add_hole(client, shape_id, _at(position, KIT_SIZE[2]), yaw)
    build.__name__ = f"kit_hole_{shape_id}"
    return build
