"""Small experiments the notebooks run, as functions that return numbers (plots: ``viz.plots``).

Each one only strings together calls of the layers below (sim, relevancy, models), so a notebook
cell stays one call and a unit test can check the same numbers the notebook shows.

| function | notebook | what it measures |
|---|---|---|
| ``render_scenes`` | 02, 03 | first observations of N seeds, with their info and parsed goals |
| ``find_scene`` | 03 | the first seed whose scene passes a test (e.g. its phrase is retrievable) |
| ``hit_rates`` | 02, 03 | argmax-on-target rate of the pick / place maps over scenes |
| ``ratio_sweep`` | 03 | the same rate as the text-visual ratio w varies (Sec. III-A fusion) |
| ``best_matches`` | 03 | Eq. 2 for several phrases: best key, its cosine, retrieved or not |
| ``track_argmax`` | 04 | where a kernel stack's argmax lands as one object moves and turns |
| ``AngleOffsetKernel``, ``with_angle_offset`` | 04 | mutation control: a constant angle offset |
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import torch

from ..models import PickModule, decode_action, scenes
from ..models.rotation import correlate
from ..models.steerable_kernel import SteerableKernel
from ..relevancy.extractor import RelevancyExtractor
from ..relevancy.language import Goals, parse_instruction
from ..relevancy_report import argmax_on_target
from ..relevancy.textual import encode_phrases
from ..relevancy.visual import CropDatabase, fuse_relevancy, query_crop
from ..sim.env import Environment
from ..sim.seeds import split_seeds


# ----------------------------------------------------------------------------- relevancy
@dataclass
class Scene:
    """One first observation: obs (``Observation``), info (env info dict), goals (parsed phrases)."""

    obs: object
    info: dict
    goals: Goals

    @property
    def seed(self) -> int:
        return int(self.info["seed"])


def render_scenes(env: Environment, task: str, split: str, n: int, first_seed: int | None = None) -> list[Scene]:
    """The first observation of the first ``n`` seeds of ``split`` (test: 10001, 10003, ...)."""
    out = []
    for seed in split_seeds(split, n, first_seed):
        obs, info = env.reset(task, seed, split)
        out.append(Scene(obs, info, parse_instruction(info["instruction"], task)))
    return out


def find_scene(env: Environment, task: str, split: str, accept: Callable[[Scene], bool],
               max_seeds: int = 50, first_seed: int | None = None) -> Scene:
    """The first scene of ``split`` (in seed order) for which ``accept(scene)`` is true.

    Raises ValueError after ``max_seeds`` seeds, naming the task and split.
    """
    for seed in split_seeds(split, max_seeds, first_seed):
        obs, info = env.reset(task, seed, split)
        scene = Scene(obs, info, parse_instruction(info["instruction"], task))
        if accept(scene):
            return scene
    raise ValueError(f"no scene of {task!r} ({split}) among the first {max_seeds} seeds is accepted")


def hit_rates(extractor: RelevancyExtractor, scenes_: Sequence[Scene], kind: str = "fused",
              multi_view: bool | None = None) -> tuple[float, float]:
    """(pick rate, place rate): fraction of scenes whose map argmax lies on a named object.

    kind: "textual", "visual" (a retrieval miss counts as a miss) or "fused". multi_view:
    override the extractor's config (both settings share the cached patch embeddings).
    """
    if kind not in ("textual", "visual", "fused"):
        raise ValueError(f"kind must be 'textual', 'visual' or 'fused', got {kind!r}")
    hits = []
    for s in scenes_:
        row = []
        for phrase, bodies in ((s.goals.pick, s.info["pick_bodies"]), (s.goals.place, s.info["place_bodies"])):
            m = getattr(extractor.phrase_maps(s.obs, phrase, multi_view), kind)
            row.append(False if m is None else argmax_on_target(m, s.obs.top_down.segmentation, bodies)[1])
        hits.append(row)
    if not hits:
        raise ValueError("no scenes given")
    rates = np.mean(hits, axis=0)
    return float(rates[0]), float(rates[1])


@dataclass(frozen=True)
class SweepResult:
    """ratios (R,); pick, place (R,) hit rates; retrieved: fraction of phrases with a crop (both roles);
    lookups: (phrase, retrieved) for every pick and place phrase, in scene order."""

    ratios: np.ndarray
    pick: np.ndarray
    place: np.ndarray
    retrieved: float
    lookups: tuple[tuple[str, bool], ...] = ()


def ratio_sweep(extractor: RelevancyExtractor, scenes_: Sequence[Scene], ratios: Sequence[float],
                multi_view: bool | None = None) -> SweepResult:
    """Argmax-on-target rates of ``w * R_text + (1 - w) * R_visual`` for each ratio w.

    The textual and visual maps are computed once per phrase and re-fused per w
    (``visual.fuse_relevancy``); where no crop is retrieved the fused map is the textual one for
    every w, exactly as in the extractor. w = 1 is the textual map, w = 0 the visual one.
    """
    ratios = np.asarray(ratios, float)
    hits = np.zeros((len(ratios), 2))
    found = []
    for s in scenes_:
        for role, (phrase, bodies) in enumerate(((s.goals.pick, s.info["pick_bodies"]),
                                                 (s.goals.place, s.info["place_bodies"]))):
            textual = extractor.textual_map(s.obs, phrase, multi_view)
            visual, _ = extractor.visual_map(s.obs, phrase)
            found.append((phrase, visual is not None))
            for j, w in enumerate(ratios):
                fused = fuse_relevancy(textual, visual, float(w))
                hits[j, role] += argmax_on_target(fused, s.obs.top_down.segmentation, bodies)[1]
    n = max(len(scenes_), 1)
    rate = float(np.mean([hit for _, hit in found])) if found else float("nan")
    return SweepResult(ratios, hits[:, 0] / n, hits[:, 1] / n, rate, tuple(found))


@dataclass(frozen=True)
class Match:
    """Eq. 2 for one query: the closest stored phrase, its text-text cosine, and whether it passes tau."""

    query: str
    phrase: str
    score: float
    retrieved: bool


def best_matches(database: CropDatabase, backend, queries: Sequence[str], threshold: float) -> list[Match]:
    """For each query phrase, the database key (K_crop row) closest to E_l and whether
    ``query_crop`` retrieves it at ``threshold``. Unknown words are not warned about here."""
    if len(database) == 0:
        raise ValueError("the crop database is empty; build it from demonstrations first")
    embeddings = encode_phrases(backend, list(queries), warn_unknown=False)  # (Q, D)
    out = []
    for query, e in zip(queries, embeddings):
        sims = database.text_embeddings @ e  # (N,) cosines against every key
        best = int(np.argmax(sims))
        out.append(Match(query, database.phrases[best], float(sims[best]),
                         query_crop(database, e, threshold) is not None))
    return out


# ----------------------------------------------------------------------------- equivariance
@torch.no_grad()
def track_argmax(stack: torch.Tensor, obj: scenes.Blobs, poses: Sequence[tuple[float, float, float]],
                 shape: tuple[int, int], background: scenes.Blobs | None = None) -> np.ndarray:
    """Render ``obj`` at each pose (x, y, theta) on ``background``, correlate with the kernel stack,
    and return the argmax of each map: (P, 3) int array of (row u, column v, bin i).

    stack: (1, n, C, k, k) from ``rotation_stack``. Coordinates as everywhere in the kit:
    x = column, y = row, theta counter-clockwise in (col, row); bin i is the yaw 2 pi i / n.
    """
    images = []
    for x, y, theta in poses:
        blobs = scenes.posed(obj, x, y, theta)
        images.append(scenes.render(blobs if background is None else background + blobs, shape))
    maps = correlate(torch.stack(images), stack.expand(len(images), -1, -1, -1, -1))  # (P, n, H, W)
    u, v, i = decode_action(maps)
    return np.stack([u.numpy(), v.numpy(), i.numpy()], 1)


class AngleOffsetKernel(SteerableKernel):
    """A deliberately wrong kappa: the correct stack rolled by ``bins`` along the angle axis.

    Every bin still holds an exact rotation of psi(l) one step apart, so every *relative*
    equivariance measure passes; the reported angle is off by the constant 2 pi bins / n, which
    only an absolute test (known pose -> known argmax) sees.
    """

    def __init__(self, inner: SteerableKernel, bins: int):
        torch.nn.Module.__init__(self)
        self.n_rotations, self.rotate, self.interpolation = inner.n_rotations, inner.rotate, inner.interpolation
        self.psi, self.bins = inner.psi, int(bins)

    def steer(self, base: torch.Tensor) -> torch.Tensor:
        return torch.roll(super().steer(base), self.bins, 1)


def with_angle_offset(model: PickModule, bins: int) -> PickModule:
    """A copy of ``model`` whose kernel stack is rolled by ``bins`` (the mutation control)."""
    mutant = copy.deepcopy(model)
    mutant.kappa = AngleOffsetKernel(mutant.kappa, bins)
    return mutant


def small_pick_config(n_rotations: int = 24, kernel_size: int = 15, **kw):
    """The head configuration the equivariance lessons use: full resolution (map_stride 1), a
    15-cell kernel, 15 degree bins, a small UNet (the check feeds features straight to the head)."""
    from ..models import PickConfig

    return PickConfig(n_rotations=n_rotations, kernel_size=kernel_size, map_stride=1, unet_widths=(8, 8), **kw)


def small_place_config(n_rotations: int = 24, crop_size: int = 15, **kw):
    """The place-module counterpart of ``small_pick_config``."""
    from ..models import PlaceConfig

    return PlaceConfig(n_rotations=n_rotations, crop_size=crop_size, map_stride=1, unet_widths=(8, 8), **kw)


__all__ = ["AngleOffsetKernel", "Match", "Scene", "SweepResult", "best_matches", "find_scene", "hit_rates", "ratio_sweep", "render_scenes",
           "small_pick_config", "small_place_config", "track_argmax", "with_angle_offset"]
