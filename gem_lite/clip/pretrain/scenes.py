"""Render tiny-sim's pretraining scenes with the kit's own simulator and cut their contexts.

One headless pybullet client holds the benchmark table, the UR5 arm at home (it shows in the camera
views, as in every episode) and the objects of one ``random_scene`` at a time, built by the
``ObjectKind.builder`` adapters of ``pretrain.objects``. Each scene is
rendered from the three RealSense views (``gem_lite.sim.camera.render``) and fused into the
top-down colormap (``Observation.from_views``), then ``cut_contexts`` runs on all four sources.
No physics steps: objects are posed exactly where ``random_scene`` put them.

Cost: about 0.3-0.6 s per scene on one CPU core at the fast view size (240 x 320).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p
from tqdm.auto import tqdm

from ...perception.cameras import FAST_SIZE, realsense_rig
from ...perception.observation import Observation
from ...sim import assets
from ...sim.camera import render
from .data import OBJECT_KINDS, SOURCES, ContextPool, SceneConfig, SceneObject, class_id, \
    cut_contexts, label_rgba, random_scene


@dataclass(frozen=True)
class Label:
    """One labelled object (or part) of a rendered scene.

    bodies: its pybullet body ids (the mask is their union). cls: class id. pose: (x, y, yaw) of
    the object frame in the world (m, rad). part_min_x: for a part kind, only points beyond this
    x (m) in the object frame belong to it; None: the whole object.
    """

    bodies: tuple[int, ...]
    cls: int
    pose: tuple[float, float, float]
    part_min_x: float | None = None


class SceneRenderer:
    """A headless client with table and arm; ``render(objects)`` poses objects and renders them.

    Use as a context manager (``with SceneRenderer() as r: ...``) so the client is disconnected.
    """

    def __init__(self, image_size: tuple[int, int] = FAST_SIZE, robot: bool = True):
        self.client = p.connect(p.DIRECT)
        p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 0, physicsClientId=self.client)
        assets.add_ground_and_workspace(self.client)
        if robot:
            from ...sim.robot import UR5Suction

            UR5Suction(self.client)
        p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 1, physicsClientId=self.client)
        self.rig = realsense_rig(image_size)
        self.n_constraints = p.getNumConstraints(physicsClientId=self.client)

    def render(self, objects: list[SceneObject]) -> tuple[Observation, list[Label]]:
        """Build ``objects``, render every view, remove them. Returns (observation, labels): one
        label per object plus one per part (e.g. every mug's handle)."""
        labels, bodies = [], []
        try:
            for o in objects:
                kind = OBJECT_KINDS[o.kind]
                built = kind.builder(self.client, label_rgba(o.colour), o.position, o.yaw,
                                     np.random.default_rng(o.seed), **({"variant": o.variant} if o.variant else {}))
                bodies += built
                pose = (o.position[0], o.position[1], o.yaw)
                labels.append(Label(tuple(built), class_id(o.colour, kind.name), pose))
                labels += [Label(tuple(built), class_id(o.colour, part.name), pose, part.part_min_x)
                           for part in OBJECT_KINDS if part.part_of == kind.name]
            views = tuple(render(self.client, cam) for cam in self.rig)
            obs = Observation.from_views(views)
        finally:
            self._clear(bodies)
        return obs, labels

    def _clear(self, bodies: list[int]) -> None:
        """Remove the scene's constraints (the rope's joints; the arm holds none) and ``bodies``."""
        while p.getNumConstraints(physicsClientId=self.client) > self.n_constraints:
            uid = p.getConstraintUniqueId(p.getNumConstraints(physicsClientId=self.client) - 1,
                                          physicsClientId=self.client)
            p.removeConstraint(uid, physicsClientId=self.client)
        for body in bodies:
            p.removeBody(body, physicsClientId=self.client)

    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None

    def __enter__(self) -> "SceneRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def label_masks(segmentation: np.ndarray, points_xy: np.ndarray, labels: list[Label]) -> list[tuple[np.ndarray, int]]:
    """[(mask (H, W) bool, class)] of ``labels`` in one source image.

    segmentation: (H, W) body ids. points_xy: (H, W, 2) world x, y of every pixel (m), used only
    for part labels: a part keeps the pixels whose point, in its object's frame, lies beyond
    ``part_min_x`` along +x.
    """
    out = []
    for lab in labels:
        mask = np.isin(segmentation, lab.bodies)
        if lab.part_min_x is not None:
            x, y, yaw = lab.pose
            local_x = np.cos(yaw) * (points_xy[..., 0] - x) + np.sin(yaw) * (points_xy[..., 1] - y)
            mask &= local_x > lab.part_min_x
        out.append((mask, lab.cls))
    return out


def contexts_of(obs: Observation, labels: list[Label], scene: int, rng: np.random.Generator) -> ContextPool:
    """Context windows of one observation from all four sources (top-down first, then the views)."""
    td = obs.top_down
    rows, cols = np.indices(td.segmentation.shape)
    images = [(td.colormap, td.segmentation, np.stack(td.grid.pix_to_xy(rows, cols), -1))]
    images += [(obs.view(name).rgb, obs.view(name).segmentation, obs.view(name).points()[..., :2])
               for name in SOURCES[1:]]
    return ContextPool.concat([cut_contexts(img, label_masks(seg, xy, labels), s, scene, rng)
                               for s, (img, seg, xy) in enumerate(images)])


def render_pool(n_scenes: int, seed: int, scene_cfg: SceneConfig = SceneConfig(),
                image_size: tuple[int, int] = FAST_SIZE, progress: bool = True,
                first_scene: int = 0) -> ContextPool:
    """Render ``n_scenes`` random scenes; scene i is drawn from ``default_rng([seed, first_scene + i])``,
    so any scene can be regenerated alone and the training and held-out sets never share one."""
    pools = []
    with SceneRenderer(image_size) as renderer:
        for i in tqdm(range(first_scene, first_scene + n_scenes), desc="render scenes", disable=not progress):
            rng = np.random.default_rng([seed, i])
            obs, labels = renderer.render(random_scene(rng, scene_cfg))
            pools.append(contexts_of(obs, labels, i, rng))
    return ContextPool.concat(pools)
