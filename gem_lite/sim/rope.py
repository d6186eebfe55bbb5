"""A rope as the benchmark builds it: a chain of small box beads joined by point-to-point constraints.

Each bead is a 1 cm box for collision (half extent ``BEAD_HALF``) drawn as a sphere of radius
1.5 x that, 0.1 kg. Bead i + 1 hangs at ``spacing`` along +z of bead i's frame: the chain is built
as a vertical column and collapses into a heap on the table when simulated. Ball joints (pybullet
point-to-point constraints, max force 100 N) keep consecutive beads ``spacing`` apart while letting
the rope bend freely.
"""
from __future__ import annotations

import numpy as np
import pybullet as p

N_BEADS = 20
BEAD_HALF = 0.005  # m: half extent of a bead's collision box
BEAD_MASS = 0.1  # kg
ROPE_LENGTH = 2 * BEAD_HALF * N_BEADS * np.sqrt(2)  # 0.283 m, the benchmark's: the beads' diagonals end to end
SPACING = ROPE_LENGTH / N_BEADS  # 1.41 cm between consecutive bead centres
MAX_FORCE = 100.0  # N, per joint
END_RGBA = (1.0, 1.0, 1.0, 1.0)  # pybullet's default visual colour, which the benchmark's end beads keep
"""The two end beads stay white and the others are red, so the ends can be told apart."""


def add_rope(client: int, base_xy, inner_rgba, rng: np.random.Generator, n: int = N_BEADS,
             spacing: float = SPACING, jitter: float = 0.001) -> list[int]:
    """Build a vertical column of ``n`` beads above ``base_xy`` (world, m); returns the bead ids
    from one end to the other.

    Bead i starts at height (i + 1) * spacing. A perfectly vertical chain of ball joints is an
    inverted pendulum in unstable balance; each bead is offset sideways by up to ``jitter`` metres
    (drawn from ``rng``), so the column falls over in a seeded, reproducible direction.
    """
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[BEAD_HALF] * 3, physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_SPHERE, radius=1.5 * BEAD_HALF, rgbaColor=END_RGBA, physicsClientId=client)
    beads = []
    for i in range(n):
        offset = rng.uniform(-jitter, jitter, size=2)
        pos = [float(base_xy[0] + offset[0]), float(base_xy[1] + offset[1]), (i + 1) * spacing]
        bead = p.createMultiBody(BEAD_MASS, col, vis, pos, physicsClientId=client)
        if 0 < i < n - 1:
            p.changeVisualShape(bead, -1, rgbaColor=inner_rgba, physicsClientId=client)
        if beads:
            # Pivot: `spacing` above the previous bead's centre = this bead's centre.
            joint = p.createConstraint(beads[-1], -1, bead, -1, p.JOINT_POINT2POINT, (0, 0, 0),
                                       (0, 0, spacing), (0, 0, 0), physicsClientId=client)
            p.changeConstraint(joint, maxForce=MAX_FORCE, physicsClientId=client)
        beads.append(bead)
    return beads


def bead_gaps(client: int, beads: list[int]) -> np.ndarray:
    """(n - 1,) distances (m) between consecutive bead centres; SPACING when the joints hold."""
    pos = np.array([p.getBasePositionAndOrientation(b, physicsClientId=client)[0] for b in beads])
    return np.linalg.norm(np.diff(pos, axis=0), axis=1)
