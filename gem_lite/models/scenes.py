"""Analytic feature scenes for equivariance checks: sums of anisotropic Gaussian blobs.

A scene is a list of blobs (centre, two sigmas, orientation, per-channel amplitude). Moving a scene
or one object by g in SE(2) (the g . o^b of Eq. 4) moves the blob parameters, and the moved scene is rendered again, so
the transformed input is exact and the only resampling in a check is the one under test.
Coordinates are (x, y) = (column, row) in cells of the grid being rendered, as everywhere in
gem_lite; angles follow the kit's convention (counter-clockwise in (col, row)).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class Blobs:
    centres: np.ndarray  # (N, 2) float64, (x, y) = (col, row)
    sigmas: np.ndarray   # (N, 2) float64, along the blob's own axes
    angles: np.ndarray   # (N,) float64, orientation of the first axis
    amps: np.ndarray     # (N, C) float64, channel signature

    def __add__(self, other: "Blobs") -> "Blobs":
        return Blobs(*(np.concatenate([a, b]) for a, b in zip(self.astuple(), other.astuple())))

    def astuple(self):
        return self.centres, self.sigmas, self.angles, self.amps


def rotation_matrix(phi: float) -> np.ndarray:
    """R(phi) acting on (col, row) vectors, the kit's yaw convention."""
    return np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])


def transform(blobs: Blobs, phi: float, pivot, shift=(0.0, 0.0)) -> Blobs:
    """g . blobs with g: x -> R(phi)(x - pivot) + pivot + shift."""
    pivot, shift = np.asarray(pivot, float), np.asarray(shift, float)
    centres = (blobs.centres - pivot) @ rotation_matrix(phi).T + pivot + shift
    return Blobs(centres, blobs.sigmas, blobs.angles + phi, blobs.amps)


def mirror(blobs: Blobs, pivot) -> Blobs:
    """Reflection x -> -x about the pivot column: the chiral twin of an object."""
    c = blobs.centres.copy()
    c[:, 0] = 2 * pivot[0] - c[:, 0]
    return Blobs(c, blobs.sigmas, -blobs.angles, blobs.amps)


def render(blobs: Blobs, shape: tuple[int, int]) -> torch.Tensor:
    """(C, H, W) float32 image of the blobs on an (H, W) grid of cell centres 0..H-1, 0..W-1."""
    H, W = shape
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    dx = x[None] - blobs.centres[:, 0, None, None]  # (N, H, W)
    dy = y[None] - blobs.centres[:, 1, None, None]
    c, s = np.cos(blobs.angles)[:, None, None], np.sin(blobs.angles)[:, None, None]
    a, b = c * dx + s * dy, -s * dx + c * dy  # offsets in each blob's own axes
    g = np.exp(-0.5 * ((a / blobs.sigmas[:, 0, None, None]) ** 2 + (b / blobs.sigmas[:, 1, None, None]) ** 2))
    return torch.from_numpy(np.einsum("nhw,nc->chw", g, blobs.amps)).float()


def random_blobs(rng: np.random.Generator, count: int, channels: int, shape: tuple[int, int],
                 sigma: tuple[float, float], amplitude: float) -> Blobs:
    """``count`` blobs uniformly over the grid: a smooth, anisotropic background."""
    H, W = shape
    centres = rng.uniform([0, 0], [W - 1, H - 1], size=(count, 2))
    return Blobs(centres, rng.uniform(*sigma, size=(count, 2)), rng.uniform(0, 2 * math.pi, count),
                 amplitude * rng.uniform(-1, 1, size=(count, channels)))


def chiral_object(rng: np.random.Generator, channels: int, radius: float) -> Blobs:
    """Five anisotropic blobs within ``radius`` of the origin, each with its own channel signature.

    The blobs sit on an L of unequal arms and differ in signature, so the object has no rotation
    or reflection symmetry: only one pose of it matches a kernel rendered from it.
    """
    offsets = np.array([[-0.6, -0.6], [-0.6, 0.0], [-0.6, 0.6], [0.0, 0.6], [0.6, 0.45]]) * radius
    sig = max(0.9, 0.22 * radius)
    sigmas = np.stack([np.full(5, 1.4 * sig), np.full(5, sig)], 1)
    amps = rng.uniform(0.3, 1.0, size=(5, channels)) * rng.choice([-1.0, 1.0], size=(5, channels))
    return Blobs(offsets, sigmas, rng.uniform(0, math.pi, 5), amps)


def posed(obj: Blobs, x: float, y: float, theta: float) -> Blobs:
    """The object (defined about the origin) rotated by theta and moved to (x, y)."""
    return transform(obj, theta, (0.0, 0.0), (x, y))
