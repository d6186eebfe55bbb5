"""The task base class: goals, partial-credit reward and done, shared by every task.

A task module only builds its scene and its goals in ``reset`` (Ravens' pattern); reward, done
and the scripted oracle (``gem_lite.sim.oracle``) are driven by the ``Goal`` records, so a new
task gets demonstrations for free.

Reward (benchmark rules): goals are consumed in order. For the current goal, each object scores
``max_reward / n_objects`` when it matches any allowed target (xy distance < ``pos_eps`` and, if its
symmetry is > 0, yaw error modulo the symmetry < ``rot_eps``; z is never checked). The step reward
is the change of cumulative progress; a goal is complete when its score is within 0.01 of its
``max_reward``, and the episode is done when no goal remains or the total exceeds 0.99.

Zone metric (packing, separating-piles): each object carries sample points in its own frame
(``box_points``: a 2 cm grid); the goal scores ``max_reward`` times the fraction of all points that
lie inside the zone box (|x| < zx/2, |y| < zy/2, z < zmax in the zone frame).

Pick parts (not in the benchmark; the paper's "mug by its handle"): a goal may name a ``Part``, a
box in each object's own frame; the oracle then picks only inside it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import pybullet as p

from ...errors import InputError
from ...perception.geometry import quat_to_yaw
from ..assets import add_container
from ..colors import BROWNS


@dataclass(frozen=True)
class Target:
    """A target pose: position (3,) metres, world frame, and yaw (rad)."""

    position: tuple[float, float, float]
    yaw: float = 0.0


@dataclass(frozen=True)
class Zone:
    """A box-shaped target region: its pose (centre on the table, yaw), footprint (zx, zy) in
    metres, and the height cap zmax in the zone frame (the benchmark's ``zone_bounds``)."""

    pose: Target
    size: tuple[float, float]
    zmax: float = 0.3


def box_points(size, spacing: float = 0.02) -> np.ndarray:
    """(K, 3) sample points of a box of ``size`` (dx, dy, dz) in its own frame: the benchmark's
    grid ``arange(-d/2, d/2, spacing)`` per axis (so a 4 cm block gives 2 x 2 x 2 points)."""
    axes = [np.arange(-d / 2, d / 2, spacing) for d in size]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def spawn_container(env, rng: np.random.Generator, size) -> tuple[int, Target]:
    """The packing tasks' fixed brown open box, outer size (zx, zy, zh) m, at a random free pose,
    registered as an obstacle. Returns its body id and pose (its centre: z = zh / 2)."""
    side, radius = spawn_footprint(size)
    xy, yaw = env.random_pose(side, rng)
    pose = Target((float(xy[0]), float(xy[1]), size[2] / 2), yaw)
    body = add_container(env.client, size, BROWNS["brown"] + (1.0,), pose.position, yaw)
    env.register(body, radius, movable=False, label="brown box")
    return body, pose


def spawn_footprint(size_xy) -> tuple[float, float]:
    """A rectangle of size (sx, sy) m -> (side for ``env.random_pose``, radius for ``env.register``).

    Both describe its circumscribed circle (radius = half the diagonal), so the rectangle is clear
    of its neighbours at any yaw; ``random_pose`` takes a square's side and uses side / sqrt(2).
    """
    radius = float(np.hypot(size_xy[0], size_xy[1])) / 2
    return radius * np.sqrt(2), radius


@dataclass(frozen=True)
class Part:
    """A part of an object that a grasp must land on: the box lo <= q <= hi, (3,) metres each, in
    the object's own frame (its base position and orientation), e.g. a mug's handle."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(N,) bool: which (N, 3) object-frame points lie inside the part shrunk by ``margin`` m in
        x and y (z is not shrunk: a top-down grasp point lies on the part's top face)."""
        shrink = np.array([margin, margin, 0.0])
        lo, hi = np.asarray(self.lo) + shrink, np.asarray(self.hi) - shrink
        return np.all((points >= lo) & (points <= hi), axis=-1)


def world_to_object(client: int, body: int, points: np.ndarray) -> np.ndarray:
    """(N, 3) world points (m) -> the same points in ``body``'s frame (full 3-D base pose)."""
    pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
    rot = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)  # object -> world
    return (np.asarray(points, float) - np.asarray(pos)) @ rot


@dataclass(frozen=True)
class Goal:
    """One (sub-)goal of a task.

    objects: body ids that must reach a target. symmetries: per object, the rotational symmetry
    in rad (0 = rotation ignored). targets: allowed poses. matches: (n_objects, n_targets) bool,
    which object may go to which target. replace: several objects may share a target (else the
    oracle treats a matched target as taken). rotations: the place yaw matters for the oracle.
    target_bodies: bodies that make up the targets (e.g. the bowls), the ground truth of what the
    place phrase names. target_outline: those bodies are outlines (a zone's square line), so the
    place phrase names the area they enclose, not only the line (``relevancy.metrics``).
    objects_outline: the pick phrase names the area the objects cover, their convex hull: the loose
    parts of one thing (a pile's blocks, gaps included) or a ring (its hole, where the rod shows).
    instruction: the language goal shown while this goal is current.
    metric: "pose" (objects at targets) or "zone" (sample ``points`` inside ``zone``; the targets
    and matches then only guide the oracle). points: per object, (K, 3) in the object frame.
    pick_part: where on each object the oracle must pick (None: anywhere on its visible mask).
    pick_symmetries: per object, the rotational symmetry of its shape in rad, for the pick yaw:
    the oracle picks with the tool yaw equal to the object's yaw reduced modulo it (0 = round, any
    yaw fits, so yaw 0; 2 pi = asymmetric). Unlike ``symmetries`` (what the reward ignores), this is
    the shape's own; empty = every object round (tool yaw 0, the benchmark's oracle).
    """

    objects: tuple[int, ...]
    symmetries: tuple[float, ...]
    targets: tuple[Target, ...]
    matches: np.ndarray
    instruction: str
    target_bodies: tuple[int, ...] = ()
    target_outline: bool = False
    objects_outline: bool = False
    replace: bool = False
    rotations: bool = True
    max_reward: float = 1.0
    metric: str = "pose"
    zone: Zone | None = None
    points: tuple[np.ndarray, ...] = ()
    pick_part: Part | None = None
    pick_symmetries: tuple[float, ...] = ()

    def __post_init__(self):
        if self.matches.shape != (len(self.objects), len(self.targets)):
            raise InputError(f"matches must be (n_objects, n_targets) = {(len(self.objects), len(self.targets))}, "
                             f"got {self.matches.shape}")
        if self.metric not in ("pose", "zone"):
            raise InputError(f"unknown goal metric {self.metric!r}; supported: 'pose', 'zone'")
        if self.metric == "zone" and (self.zone is None or len(self.points) != len(self.objects)):
            raise InputError("a zone goal needs zone=Zone(...) and one (K, 3) points array per object")
        if self.pick_symmetries and len(self.pick_symmetries) != len(self.objects):
            raise InputError(f"pick_symmetries must give one symmetry per object ({len(self.objects)}), "
                             f"got {len(self.pick_symmetries)}")

    def pick_symmetry(self, i: int) -> float:
        """Object i's shape symmetry for the pick yaw (rad; 0 = round)."""
        return float(self.pick_symmetries[i]) if self.pick_symmetries else 0.0


@dataclass
class Task:
    """Base class. Subclasses set the class attributes and implement ``build(env, rng, split)``.

    name: registry name without the variant. variant: e.g. 'seen-colors'. Mutable state (goals,
    progress) lives on the instance and is rebuilt by every ``reset``. A task may also define
    ``oracle_action(env, rng) -> Action``, which the generic oracle then defers to.
    """

    variant: str | None = None
    name: ClassVar[str] = "task"
    variants: ClassVar[tuple[str, ...]] = ()
    variant_rule: ClassVar[str] = ""  # how parametrised variants are spelled, for error messages
    pos_eps: ClassVar[float] = 0.01  # m, benchmark default
    rot_eps: ClassVar[float] = float(np.deg2rad(15))
    completion: ClassVar[str] = "task completed."
    primitive: ClassVar[str] = "pick_place"  # or "push" (with the spatula); see sim.primitives
    primitive_options: ClassVar[dict] = {}  # fields of that primitive's config this task overrides

    goals: list[Goal] = field(default_factory=list, init=False)
    max_steps: int = field(default=1, init=False)
    progress: float = field(default=0.0, init=False)
    total_reward: float = field(default=0.0, init=False)

    @classmethod
    def has_variant(cls, variant: str) -> bool:
        """Whether ``variant`` names a variant of this task. A task with parametrised variants (the
        Sec. IV-C studies' 'translations-n6-s0') has a ``parse_variant(variant)`` that raises
        InputError on a bad one; the others list theirs in ``variants``."""
        parse = getattr(cls, "parse_variant", None)
        if parse is None:
            return variant in cls.variants
        try:
            parse(variant)
        except InputError:
            return False
        return True

    @property
    def full_name(self) -> str:
        return f"{self.name}-{self.variant}" if self.variant else self.name

    def reset(self, env, rng: np.random.Generator, split: str) -> None:
        """Build the scene in ``env`` and the goals; called by ``Environment.reset``."""
        self.goals, self.progress, self.total_reward = [], 0.0, 0.0
        self.build(env, rng, split)

    def build(self, env, rng: np.random.Generator, split: str) -> None:
        raise NotImplementedError(f"{type(self).__name__} must implement build(env, rng, split)")

    # ----- language --------------------------------------------------------------------------
    @property
    def instruction(self) -> str:
        """The current language goal, or the completion sentence once every goal is done."""
        return self.goals[0].instruction if self.goals else self.completion

    # ----- reward ----------------------------------------------------------------------------
    def object_pose(self, env, body: int) -> tuple[np.ndarray, float]:
        pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=env.client)
        return np.array(pos), quat_to_yaw(quat)

    def is_match(self, env, goal: Goal, i: int, target: Target) -> bool:
        """Object i of ``goal`` is at ``target``: xy within pos_eps, yaw within rot_eps mod symmetry."""
        pos, yaw = self.object_pose(env, goal.objects[i])
        if np.linalg.norm(pos[:2] - np.asarray(target.position[:2])) >= self.pos_eps:
            return False
        sym = goal.symmetries[i]
        if sym > 0:
            err = np.mod(yaw - target.yaw, sym)
            if min(err, sym - err) >= self.rot_eps:
                return False
        return True

    def goal_score(self, env, goal: Goal) -> float:
        """Partial credit of ``goal`` now: max_reward times the fraction of objects at an allowed
        target (pose metric) or of object points inside the zone (zone metric)."""
        if goal.metric == "zone":
            return goal.max_reward * self.zone_fraction(env, goal)
        matched = sum(any(goal.matches[i, j] and self.is_match(env, goal, i, t) for j, t in enumerate(goal.targets))
                      for i in range(len(goal.objects)))
        return goal.max_reward * matched / len(goal.objects)

    def zone_fraction(self, env, goal: Goal) -> float:
        """Fraction of all the goal objects' sample points inside ``goal.zone`` (full 3-D object pose)."""
        zone = goal.zone
        c, s = np.cos(zone.pose.yaw), np.sin(zone.pose.yaw)
        to_zone = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world -> zone rotation
        inside = total = 0
        for body, pts in zip(goal.objects, goal.points):
            pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=env.client)
            rot = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
            local = (pts @ rot.T + np.asarray(pos) - np.asarray(zone.pose.position)) @ to_zone.T
            inside += int(np.sum((np.abs(local[:, 0]) < zone.size[0] / 2) & (np.abs(local[:, 1]) < zone.size[1] / 2)
                                 & (local[:, 2] < zone.zmax)))
            total += len(pts)
        return inside / max(total, 1)

    def reward(self, env) -> float:
        """Delta of cumulative progress since the last call (the benchmark's step reward)."""
        if not self.goals:
            return 0.0
        goal = self.goals[0]
        score = self.goal_score(env, goal)
        reward = self.progress + score - self.total_reward
        self.total_reward = self.progress + score
        if abs(goal.max_reward - score) < 0.01:  # goal complete: move on to the next one
            self.progress += goal.max_reward
            self.goals.pop(0)
        return reward

    def done(self) -> bool:
        return not self.goals or self.total_reward > 0.99
