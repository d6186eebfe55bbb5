"""How often a relevancy map points at the named object: the hit-rate metrics of paper Sec. III-A.

A map "hits" when its argmax cell lies on a body the phrase names (the top-down segmentation and
the env's ``info['pick_bodies']`` / ``info['place_bodies']``). Where those bodies are outlines
(``info['place_outline']``: separating-piles' zone squares, align-rope's square), the area they
enclose counts too: the phrase "the blue square" names where the pile goes, not the 6 mm line.
Likewise a pile or a ring (``info['pick_outline']``): "the pile of gray blocks" names the area its 50
loose blocks cover, so the gaps between them count, and "the blue ring" its disk, hole included
(a map that finds a Hanoi ring peaks on its centre, where the rod and the stand show).

| function | notebook | what it measures |
|---|---|---|
| ``argmax_on_target`` | 02, 03 | one map: its argmax cell and whether it is on target |
| ``miss_site`` | ``bench_relevancy.py`` | where a missing argmax lies: what is there, how far from the target |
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

from ..errors import InputError
from .extractor import RelevancyExtractor, RelevancyMaps
from .language import Goals, parse_instruction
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


def enclosed_area(mask: np.ndarray) -> np.ndarray:
    """(H, W) bool: the convex hull of ``mask``'s cells, filled (an outline square -> the square)."""
    pts = np.argwhere(mask).astype(float)  # (N, 2) cell centres (row, column)
    if len(pts) < 3:
        return mask.copy()
    hull = _convex_hull(pts)
    if len(hull) < 3:
        return mask.copy()
    rows, cols = np.indices(mask.shape, dtype=float)
    inside = np.ones(mask.shape, bool)
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):  # counter-clockwise: on or left of every edge
        inside &= (b[0] - a[0]) * (cols - a[1]) - (b[1] - a[1]) * (rows - a[0]) >= -1e-9
    return inside | mask


def _convex_hull(pts: np.ndarray) -> np.ndarray:
    """(N, 2) points -> (M, 2) hull vertices in counter-clockwise order (Andrew's monotone chain)."""
    pts = np.unique(pts, axis=0)  # sorted by row, then column

    def turns_left(o, a, b) -> bool:  # the 2-D cross product of o->a and o->b is positive
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]) > 0

    def half(points):
        chain: list[np.ndarray] = []
        for q in points:
            while len(chain) >= 2 and not turns_left(chain[-2], chain[-1], q):
                chain.pop()
            chain.append(q)
        return chain[:-1]

    return np.asarray(half(pts) + half(pts[::-1]))


def argmax_on_target(relevancy: np.ndarray, segmentation: np.ndarray, bodies,
                     outline: bool = False) -> tuple[tuple[int, int], bool]:
    """((row u, column v) of the map's argmax, whether the top-down segmentation there is in ``bodies``).

    A cell no camera saw has segmentation -1 (pinholes at 240 x 320 views, the inside of a mug);
    there the nearest seen cells decide (the smallest square around it that holds one), so a hole
    inside the target does not count as a miss. outline: the bodies are an outline or a pile
    (``info['place_outline']``, ``info['pick_outline']``); the area they enclose
    (``enclosed_area``) is on target too.
    """
    u, v = np.unravel_index(int(np.argmax(relevancy)), relevancy.shape)
    target = target_cells(segmentation, bodies, outline)
    hit = target[u, v] if segmentation[u, v] != -1 else _nearest_seen(segmentation, target, u, v)
    return (int(u), int(v)), bool(hit)


def target_cells(segmentation: np.ndarray, bodies, outline: bool = False) -> np.ndarray:
    """(H, W) bool: the cells on target, the bodies' own or, for an outline, the area it encloses."""
    target = np.isin(segmentation, [int(b) for b in bodies])
    return enclosed_area(target) if outline else target


def miss_site(relevancy: np.ndarray, segmentation: np.ndarray, bodies, labels: dict[int, str],
              cell_m: float, outline: bool = False) -> tuple[str, float]:
    """What lies under a map's argmax and how far it is from the target, in metres to the nearest
    target cell (0 on target). What: the body's label in the task's words (``Environment.labels``:
    "red block", "middle of the stand"), "unnamed body N" for one without (the table is one),
    "unseen" where no camera saw the cell. Tells a colour mix-up (another named body) from a map
    that peaks on empty table. Shapes as ``argmax_on_target``; cell_m: the grid's cell side."""
    u, v = np.unravel_index(int(np.argmax(relevancy)), relevancy.shape)
    cells = np.argwhere(target_cells(segmentation, bodies, outline))
    distance = float(np.hypot(*(cells - (u, v)).T).min()) * cell_m if len(cells) else float("nan")
    body = int(segmentation[u, v])
    what = "unseen" if body == -1 else labels.get(body) or f"unnamed body {body}"
    return what, distance


def _nearest_seen(segmentation: np.ndarray, target: np.ndarray, u: int, v: int) -> bool:
    """Whether a target cell is among the seen cells nearest to (u, v) (Chebyshev rings)."""
    for k in range(1, max(segmentation.shape)):
        window = np.s_[max(u - k, 0):u + k + 1, max(v - k, 0):v + k + 1]
        seen = segmentation[window] != -1
        if seen.any():
            return bool(target[window][seen].any())
    return False


def role_targets(info: dict) -> tuple[tuple[list, bool], tuple[list, bool]]:
    """((pick bodies, outline), (place bodies, outline)) of the env's info, the arguments of
    ``argmax_on_target`` for the pick and the place map."""
    return ((info["pick_bodies"], bool(info.get("pick_outline", False))),
            (info["place_bodies"], bool(info.get("place_outline", False))))


def scene_targets(info: dict, pick: str, place: str) -> dict[str, tuple[list | None, bool]]:
    """Ground truth per role, for the phrases asked about: {role: (bodies, outline)} as
    ``role_targets`` gives them. The env's bodies name the objects of the scene's own instruction,
    so a role whose phrase differs from that instruction's has no known target (None) and is not
    scored."""
    own = parse_instruction(info["instruction"])
    (pick_bodies, pick_outline), (place_bodies, place_outline) = role_targets(info)
    return {"pick": (pick_bodies if pick == own.pick else None, pick_outline),
            "place": (place_bodies if place == own.place else None, place_outline)}


def score_maps(maps: RelevancyMaps, obs, info: dict) -> dict:
    """Per map (textual / visual / fused, pick / place): its argmax pixel and whether it is on target
    (``on_target`` None where the phrase is not the scene's own, see ``scene_targets``)."""
    seg = obs.top_down.segmentation
    targets = scene_targets(info, maps.pick.phrase, maps.place.phrase)
    out = {}
    for role, pm in (("pick", maps.pick), ("place", maps.place)):
        bodies, outline = targets[role]
        entry = {"phrase": pm.phrase, "target_bodies": None if bodies is None else [int(b) for b in bodies],
                 "retrieved": None if pm.retrieval is None else asdict(pm.retrieval)}
        for kind in ("textual", "visual", "fused"):
            m = getattr(pm, kind)
            if m is None:
                entry[kind] = None
                continue
            pixel, hit = argmax_on_target(m, seg, bodies or [], outline)
            entry[kind] = {"argmax": list(pixel), "on_target": hit if bodies is not None else None}
        out[role] = entry
    return out


def hit_rates(extractor: RelevancyExtractor, scenes_: Sequence[Scene], kind: str = "fused",
              multi_view: bool | None = None) -> tuple[float, float]:
    """(pick rate, place rate): fraction of scenes whose map argmax lies on a named object.

    kind: "textual", "visual" (a retrieval miss counts as a miss) or "fused". multi_view:
    override the extractor's config (both settings share the cached patch embeddings).
    """
    if kind not in ("textual", "visual", "fused"):
        raise InputError(f"kind must be 'textual', 'visual' or 'fused', got {kind!r}")
    hits = []
    for s in scenes_:
        row = []
        for phrase, (bodies, outline) in zip((s.goals.pick, s.goals.place), role_targets(s.info)):
            m = getattr(extractor.phrase_maps(s.obs, phrase, multi_view), kind)
            row.append(False if m is None else argmax_on_target(m, s.obs.top_down.segmentation, bodies, outline)[1])
        hits.append(row)
    if not hits:
        raise InputError("no scenes given")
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
        for role, (phrase, (bodies, outline)) in enumerate(zip((s.goals.pick, s.goals.place), role_targets(s.info))):
            textual = extractor.textual_map(s.obs, phrase, multi_view)
            visual, _ = extractor.visual_map(s.obs, phrase)
            found.append((phrase, visual is not None))
            for j, w in enumerate(ratios):
                fused = fuse_relevancy(textual, visual, float(w))
                hits[j, role] += argmax_on_target(fused, s.obs.top_down.segmentation, bodies, outline)[1]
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
        raise InputError("the crop database is empty; build it from demonstrations first")
    embeddings = encode_phrases(backend, list(queries), warn_unknown=False)  # (Q, D)
    out = []
    for query, e in zip(queries, embeddings):
        sims = database.text_embeddings @ e  # (N,) cosines against every key
        best = int(np.argmax(sims))
        out.append(Match(query, database.phrases[best], float(sims[best]),
                         query_crop(database, e, threshold) is not None))
    return out


__all__ = ["Match", "Scene", "SweepResult", "argmax_on_target", "best_matches", "enclosed_area", "hit_rates",
           "miss_site", "ratio_sweep", "role_targets", "scene_targets", "score_maps", "target_cells"]
