"""How often a relevancy map points at the named object: the hit-rate metrics of paper Sec. III-A.

A map "hits" when its argmax cell lies on a body the phrase names (the top-down segmentation and
the env's ``info['pick_bodies']`` / ``info['place_bodies']``).

| function | notebook | what it measures |
|---|---|---|
| ``argmax_on_target`` | 02, 03 | one map: its argmax cell and whether it is on target |
| ``score_maps`` | ``gem-lite relevancy`` | every map of one scene (textual / visual / fused, pick / place) |
| ``hit_rates`` | 02, 03 | argmax-on-target rate of the pick / place maps over scenes |
| ``ratio_sweep`` | 03 | the same rate as the text-visual ratio w varies (Sec. III-A fusion) |
| ``best_matches`` | 03 | Eq. 2 for several phrases: best key, its cosine, retrieved or not |

Scenes come from the simulator (``gem_lite.relevancy_report.render_scenes``); this module only
reads them.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Sequence

import numpy as np

from .extractor import RelevancyExtractor, RelevancyMaps
from .language import Goals
from .textual import encode_phrases
from .visual import CropDatabase, fuse_relevancy, query_crop


@dataclass
class Scene:
    """One first observation: obs (``Observation``), info (env info dict), goals (parsed phrases)."""

    obs: object
    info: dict
    goals: Goals

    @property
    def seed(self) -> int:
        return int(self.info["seed"])


def argmax_on_target(relevancy: np.ndarray, segmentation: np.ndarray, bodies) -> tuple[tuple[int, int], bool]:
    """((row u, column v) of the map's argmax, whether the top-down segmentation there is in ``bodies``).

    A cell no camera saw has segmentation -1 (pinholes at 240 x 320 views); there the 3 x 3
    neighbourhood decides, so a hole inside the target does not count as a miss.
    """
    u, v = np.unravel_index(int(np.argmax(relevancy)), relevancy.shape)
    bodies = [int(b) for b in bodies]
    label = segmentation[u, v]
    if label == -1:
        label = segmentation[max(u - 1, 0):u + 2, max(v - 1, 0):v + 2]
    return (int(u), int(v)), bool(np.isin(label, bodies).any())


def score_maps(maps: RelevancyMaps, obs, info: dict) -> dict:
    """Per map (textual / visual / fused, pick / place): its argmax pixel and whether it is on target."""
    seg = obs.top_down.segmentation
    out = {}
    for role, pm, bodies in (("pick", maps.pick, info["pick_bodies"]), ("place", maps.place, info["place_bodies"])):
        entry = {"phrase": pm.phrase, "target_bodies": [int(b) for b in bodies],
                 "retrieved": None if pm.retrieval is None else asdict(pm.retrieval)}
        for kind in ("textual", "visual", "fused"):
            m = getattr(pm, kind)
            if m is None:
                entry[kind] = None
                continue
            pixel, hit = argmax_on_target(m, seg, bodies)
            entry[kind] = {"argmax": list(pixel), "on_target": hit}
        out[role] = entry
    return out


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


__all__ = ["Match", "Scene", "SweepResult", "argmax_on_target", "best_matches", "hit_rates", "ratio_sweep",
           "score_maps"]
