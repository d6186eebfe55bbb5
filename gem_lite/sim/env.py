"""The pybullet tabletop: one DIRECT-mode physics client, the arm, a task, and the cameras.

Usage::

    with Environment() as env:
        obs, info = env.reset("put-block-in-bowl-seen-colors", seed=0, split="train")
        obs, reward, done, info = env.step(action)

Everything random in an episode is drawn from one ``np.random.Generator`` seeded by ``reset``'s
seed (camera noise from a second one derived from it), so the same seed gives the same scene,
instruction, oracle demo and observations. No global random state is read.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
import pybullet as p

from ..config import ConfigBase
from ..errors import InputError, StateError
from ..perception.action import Action
from ..perception.cameras import FAST_SIZE, realsense_rig
from ..perception.geometry import DEFAULT_GRID, TASK_BOUNDS, Grid
from ..perception.observation import Observation, TopDown
from .assets import add_ground_and_workspace
from .camera import oracle_camera, render
from .primitives import PRIMITIVES, PickPlaceConfig, PushConfig
from .robot import UR5Suction
from .seeds import check_split
from .tasks import Task, make_task

TASK_GRID = Grid(bounds=tuple(map(tuple, TASK_BOUNDS)))
"""The oracle's grid: task bounds (z up to 0.3 m), same 320 x 160 cells as the agent grid."""


class SceneError(StateError):
    """A scene could not be built (e.g. no free space for an object)."""


@dataclass(frozen=True)
class EnvConfig(ConfigBase):
    """image_size: (H, W) of each camera view; (240, 320) is fast, (480, 640) the benchmark's.
    noise: camera noise. hz: physics rate (the benchmark collects and evaluates at 480 Hz).
    settle_max_steps: cap of the settle loop (the benchmark has none). settle_speed: m/s below
    which every movable object counts as at rest. frame_every: physics steps between frame
    callbacks (for recording replays). grid: the agent's top-down grid. primitive / push: the
    pick-and-place and push settings (a task may override fields, ``Task.primitive_options``)."""

    image_size: tuple[int, int] = FAST_SIZE
    noise: bool = False
    hz: int = 480
    settle_max_steps: int = 2400
    settle_speed: float = 0.005
    frame_every: int = 10
    spawn_tries: int = 200
    grid: Grid = DEFAULT_GRID
    primitive: PickPlaceConfig = field(default_factory=PickPlaceConfig)
    push: PushConfig = field(default_factory=PushConfig)


class Environment:
    """A tabletop episode runner (gym-like ``reset``/``step``), closed with ``close()`` or ``with``."""

    def __init__(self, config: EnvConfig = EnvConfig()):
        self.config = config
        self.client = p.connect(p.DIRECT)
        self._finalizer = weakref.finalize(self, _disconnect, self.client)
        self.cameras = realsense_rig(config.image_size, config.noise)
        self.frame_callbacks: list[Callable[[], None]] = []
        self.task: Task | None = None
        self.robot: UR5Suction | None = None
        self.sim_steps = 0

    # ----- lifecycle -------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        self._finalizer()

    def _require_open(self) -> None:
        if not self._finalizer.alive:
            raise StateError("this Environment is closed; create a new one (Environment()) to go on")

    def __enter__(self) -> "Environment":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ----- episode ---------------------------------------------------------------------------
    def reset(self, task: str | Task, seed: int, split: str = "train") -> tuple[Observation, dict]:
        """Rebuild the world and the task's scene for ``seed``; returns the first observation and info."""
        check_split(split)
        self._require_open()
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InputError(f"seed must be a whole number of at least 0, got {seed!r}")
        self.task = make_task(task) if isinstance(task, str) else task
        self.seed, self.split = int(seed), split
        self.rng = np.random.default_rng(self.seed)
        self.noise_rng = np.random.default_rng([self.seed, 1])
        p.resetSimulation(physicsClientId=self.client)
        p.setGravity(0, 0, -9.8, physicsClientId=self.client)
        p.setTimeStep(1.0 / self.config.hz, physicsClientId=self.client)
        self.ground, self.workspace = add_ground_and_workspace(self.client)
        self.robot = UR5Suction(self.client, tool=self._primitive()[1])  # suction, or the spatula to push
        self.objects: dict[int, tuple[np.ndarray, float]] = {}  # body -> (spawn xy, radius) for free space
        self.movable: set[int] = set()
        self.labels: dict[int, str] = {}  # body -> what it is in the task's words ("red block"), where named
        self.steps, self.sim_steps, self.failure = 0, 0, None
        self.task.reset(self, self.rng, split)
        self.settled = self.settle()
        return self.render(), self.info()

    def step(self, action: Action) -> tuple[Observation, float, bool, dict]:
        """Execute one action with the task's primitive (pick-and-place, or push for the tasks that
        declare it); returns (observation, reward, done, info).

        A bad or unreachable action fails that step (reward 0, reason in ``info['failure']``) and
        the episode goes on; an exhausted motion budget ends the episode, as in the benchmark.
        """
        self._require_open()
        if self.task is None:
            raise StateError("call reset() before step()")
        if self.done:
            raise StateError("the episode is over (done is True); call reset() for a new one")
        run, _, config = self._primitive()
        self.failure = self._check_action(action) or run(self, action, config)
        self.settled = self.settle()
        reward = self.task.reward(self)
        self.steps += 1
        return self.render(), reward, self.done, self.info()

    def _primitive(self):
        """(function, robot tool, config with the task's overrides) of the task's primitive."""
        name = self.task.primitive
        if name not in PRIMITIVES:
            raise InputError(f"task {self.task.full_name} declares unknown primitive {name!r}; "
                             f"valid: {', '.join(PRIMITIVES)}")
        run, tool = PRIMITIVES[name]
        config = {"pick_place": self.config.primitive, "push": self.config.push}[name]
        return run, tool, replace(config, **self.task.primitive_options)

    @property
    def done(self) -> bool:
        budget_out = self.failure is not None and self.failure.startswith("motion step budget")
        return self.task.done() or self.steps >= self.task.max_steps or budget_out

    def info(self) -> dict:
        """Per-step facts: instruction, progress, the bodies the current goal names (ground truth for
        relevancy metrics), object poses, and why the last step failed (None if it did not)."""
        goal = self.task.goals[0] if self.task.goals else None
        poses = {}
        for body in self.objects:
            pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
            poses[body] = {"position": [float(v) for v in pos], "quat_xyzw": [float(v) for v in quat]}
        return {
            "task": self.task.full_name, "seed": self.seed, "split": self.split, "step": self.steps,
            "max_steps": self.task.max_steps, "instruction": self.task.instruction,
            "total_reward": self.task.total_reward,
            "pick_bodies": list(goal.objects) if goal else [],
            "pick_symmetries": [goal.pick_symmetry(i) for i in range(len(goal.objects))] if goal else [],
            "pick_outline": bool(goal and goal.objects_outline),
            "place_bodies": list(goal.target_bodies) if goal else [],
            "place_outline": bool(goal and goal.target_outline),
            "objects": poses, "failure": self.failure, "settled": self.settled,
        }

    # ----- scene building (used by tasks) ----------------------------------------------------
    def register(self, body: int, radius: float, movable: bool, label: str = "") -> None:
        """Track a task object whose footprint fits in a circle of ``radius`` m around its origin;
        ``movable`` ones can be suctioned and are waited on when settling. ``label``: what the body
        is in the task's own words ("red block", "lightest brown block"), the ground truth of what a
        phrase a person types names (the playground); "" for bodies no phrase names."""
        xy = np.array(p.getBasePositionAndOrientation(body, physicsClientId=self.client)[0][:2])
        self.objects[body] = (xy, radius)  # scenes are built before any physics step: xy is fixed
        if label:
            self.labels[body] = label
        if movable:
            self.movable.add(body)
            # Resting bodies may sleep (contacts wake them): a resting movable bowl is a compound of
            # 17 shapes and costs 0.15 ms per physics step awake, nearly nothing asleep.
            p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING,
                             physicsClientId=self.client)

    def random_pose(self, footprint: float, rng: np.random.Generator) -> tuple[tuple[float, float], float]:
        """A free (x, y) for an object whose square footprint has side ``footprint`` m, and a yaw in
        [0, 2 pi). As in the benchmark, the object's circumscribed square (any yaw) must not overlap
        what is already there; here free space is computed analytically from the registered
        objects' radii (the benchmark renders an oracle view per draw, 0.4 s each). Raises
        SceneError after ``spawn_tries`` draws."""
        radius = footprint / np.sqrt(2)  # half the diagonal: clear for every yaw
        b = TASK_BOUNDS
        for _ in range(self.config.spawn_tries):
            xy = rng.uniform(b[:2, 0] + radius, b[:2, 1] - radius)
            yaw = float(rng.uniform(0, 2 * np.pi))
            if all(np.linalg.norm(xy - other) >= radius + r for other, r in self.objects.values()):
                return (float(xy[0]), float(xy[1])), yaw
        raise SceneError(f"no free space for a {footprint:.3f} m object after {self.config.spawn_tries} "
                         f"draws (task {self.task.full_name}, seed {self.seed}); try another seed")

    # ----- physics ---------------------------------------------------------------------------
    def step_simulation(self) -> None:
        """One physics step; every ``frame_every`` steps the frame callbacks run (replay recording)."""
        p.stepSimulation(physicsClientId=self.client)
        self.sim_steps += 1
        if self.frame_callbacks and self.sim_steps % self.config.frame_every == 0:
            for callback in self.frame_callbacks:
                callback()

    def settle(self) -> bool:
        """Step until every movable object is at rest; False if ``settle_max_steps`` ran out first."""
        for _ in range(self.config.settle_max_steps):
            self.step_simulation()
            speeds = [np.linalg.norm(p.getBaseVelocity(b, physicsClientId=self.client)[0]) for b in self.movable]
            if not speeds or max(speeds) < self.config.settle_speed:
                for b in self.movable - {self.robot.held}:  # at rest: sleep now, not after Bullet's 2 s
                    p.changeDynamics(b, -1, activationState=p.ACTIVATION_STATE_SLEEP, physicsClientId=self.client)
                return True
        return False

    def sleep_resting(self) -> int:
        """Put every movable body slower than ``settle_speed`` to sleep now (not after Bullet's 2 s);
        returns how many stay awake. For long motions among many objects (a push through 50
        blocks): blocks the tool brushed past cost a physics step as much as those it pushes.
        One still touching a moving body is woken again by the next step."""
        awake = 0
        for b in self.movable - {self.robot.held}:
            if np.linalg.norm(p.getBaseVelocity(b, physicsClientId=self.client)[0]) < self.config.settle_speed:
                p.changeDynamics(b, -1, activationState=p.ACTIVATION_STATE_SLEEP, physicsClientId=self.client)
            else:
                awake += 1
        return awake

    def _check_action(self, action: Action) -> str | None:
        b = TASK_BOUNDS
        for name, pose in (("pick", action.pick), ("place", action.place)):
            pos = np.asarray(pose.position, float)
            if pos.shape != (3,) or not np.all(np.isfinite(pos)) or not np.isfinite(pose.yaw):
                return f"{name} pose {pose} is not a finite (x, y, z) and yaw"
            if not (b[0, 0] <= pos[0] <= b[0, 1] and b[1, 0] <= pos[1] <= b[1, 1] and -0.05 <= pos[2] <= b[2, 1]):
                return (f"{name} position {np.round(pos, 3).tolist()} is outside the workspace "
                        f"x in {b[0].tolist()}, y in {b[1].tolist()}, z in [-0.05, {b[2, 1]}]")
        return None

    # ----- sensing ---------------------------------------------------------------------------
    def render(self) -> Observation:
        """The three agent views and their fused top-down maps."""
        self._require_open()
        views = tuple(render(self.client, cam, self.noise_rng) for cam in self.cameras)
        return Observation.from_views(views, self.config.grid)

    def oracle_top_down(self) -> TopDown:
        """Noise-free orthographic maps over the task bounds (what the scripted oracle looks at),
        rendered with the arm swung out of the way so it hides nothing."""
        with self.robot.out_of_view():
            view = render(self.client, oracle_camera(TASK_GRID))
        return Observation.from_views((view,), TASK_GRID).top_down


def _disconnect(client: int) -> None:
    if p.isConnected(client):
        p.disconnect(physicsClientId=client)
