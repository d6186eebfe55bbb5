"""Render tiny-sim's pretraining scenes with the kit's own simulator and cut their contexts.

One headless pybullet client holds the benchmark table, the UR5 arm at home (it shows in the camera
views, as in every episode) and the objects of one ``random_scene`` at a time. Each scene is
rendered from the three RealSense views (``gem_lite.sim.camera.render``) and fused into the
top-down colormap (``Observation.from_views``), then ``cut_contexts`` runs on all four sources.
No physics steps: objects are posed exactly where ``random_scene`` put them.

Cost: about 0.3-0.6 s per scene on one CPU core at the fast view size (240 x 320).
"""
from __future__ import annotations

import numpy as np
import pybullet as p
from tqdm.auto import tqdm

from ..perception.cameras import FAST_SIZE, realsense_rig
from ..perception.observation import Observation
from ..sim import assets
from ..sim.camera import render
from ..sim.colors import rgba
from .pretrain_data import OBJECT_KINDS, SOURCES, ContextPool, SceneConfig, SceneObject, class_id, \
    cut_contexts, random_scene


class SceneRenderer:
    """A headless client with table and arm; ``render(objects)`` poses objects and renders them.

    Use as a context manager (``with SceneRenderer() as r: ...``) so the client is disconnected.
    """

    def __init__(self, image_size: tuple[int, int] = FAST_SIZE, robot: bool = True):
        self.client = p.connect(p.DIRECT)
        p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 0, physicsClientId=self.client)
        assets.add_ground_and_workspace(self.client)
        if robot:
            from ..sim.robot import UR5Suction

            UR5Suction(self.client)
        p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 1, physicsClientId=self.client)
        self.rig = realsense_rig(image_size)

    def render(self, objects: list[SceneObject]) -> tuple[Observation, dict[int, int]]:
        """Add ``objects``, render every view, remove them. Returns (observation, body id -> class)."""
        labels = {}
        for o in objects:
            kind = OBJECT_KINDS[o.kind]
            builder = getattr(assets, kind.builder)
            body = builder(self.client, rgba(o.colour), o.position, o.yaw)
            labels[body] = class_id(o.colour, kind.name)
        try:
            views = tuple(render(self.client, cam) for cam in self.rig)
            obs = Observation.from_views(views)
        finally:
            for body in labels:
                p.removeBody(body, physicsClientId=self.client)
        return obs, labels

    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None

    def __enter__(self) -> "SceneRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def contexts_of(obs: Observation, labels: dict[int, int], scene: int, rng: np.random.Generator) -> ContextPool:
    """Context windows of one observation from all four sources (top-down first, then the views)."""
    images = [(obs.top_down.colormap, obs.top_down.segmentation)]
    images += [(obs.view(name).rgb, obs.view(name).segmentation) for name in SOURCES[1:]]
    return ContextPool.concat([cut_contexts(img, seg, labels, s, scene, rng)
                               for s, (img, seg) in enumerate(images)])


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
