"""Visual relevancy (paper Eqs. 2-3) and its fusion with the textual map.

Crop database D, built from demonstrations: for every pick and place event, the crop of the
top-down colormap centred on the event pixel, the phrase naming the object (l^p or l^q), its text
embedding (a row of K_crop) and the crop's image embedding (E_crop).

    Eq. 2  QueriedCrop(D, l) = argmax_crop (E_l . K_crop^T)      None when the max is < tau
    Eq. 3  R_visual(P(o), l, D) = P^-1(E_patch . E_crop^T)

tau is per backend (``RETRIEVAL_THRESHOLDS``): text-text cosines live on a different scale for
every text encoder. Fusion (Sec. III-A, last paragraph): pixel-wise weighted average of the two
normalised maps, ``w * text + (1 - w) * visual`` with the text-visual ratio w (paper: 0.8);
the textual map alone when nothing was retrieved.

Saved files (``CropDatabase.save(stem)``):

| file | key | content |
|---|---|---|
| stem.npz | crops | (N, c, c, 3) uint8 top-down crops |
| stem.npz | text_embeddings | (N, D) float32, K_crop |
| stem.npz | image_embeddings | (N, D) float32, E_crop per entry |
| stem.json | backend, embed_dim, crop_size | str, int, int: must match the backend at load time |
| stem.json | phrases | N strings |
| stem.json | sources | N dicts, e.g. {"seed": 3, "step": 0, "event": "pick"} |
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from gem_lite.io import atomic_save_npz, atomic_write_json
from gem_lite.perception.geometry import Grid

from ..errors import InputError
from .textual import PatchEmbeddings, _to_numpy, patch_scores
from .patches import unpatchify

RETRIEVAL_THRESHOLDS = {"tiny-sim": 0.983, "tiny-sim-v3": 0.99, "tiny-sim-v4": 0.96}
"""tau per backend name (Eq. 2). tiny-sim (bundled 32 px checkpoint, 313 classes), against the 42
keys "{colour} {block|bowl|ring|mug|box|square}" of the train colours: every paraphrase ("the red
block", "a red bowl", "the red boxes") retrieves its own key with cosine >= 0.9891 (>= 0.9924 with
the 14 block/bowl keys alone); the closest wrong phrases score "a red" 0.9735, "red" 0.9720, "red
pentagon" 0.9689, "the red mug handle" 0.938 (-> red mug), "red pile" 0.921, "middle brown block"
0.911 (-> brown block), unseen colours <= 0.67. tau sits midway: margins 0.006-0.009 above, 0.0095
below (the previous 2-kind checkpoint had 0.9992 with margins of 0.0001-0.0002). "red and blue
block" scores 0.9977 with "red block" and is retrieved: it names red blocks (packing-boxes-pairs).
tiny-sim's text tower still leans on the colour word, so recalibrate after retraining.
tiny-sim-v3 (the default, `benchmarks/calibrate_tau.py`): paraphrases >= 0.9994 to their key, the
closest wrong phrase "red" 0.9386; 0.99 lies in that gap. tiny-sim-v4 (same script): paraphrases
>= 0.9999, the closest wrong phrase "a red" 0.9202; 0.96 is the midpoint. Other models:
DEFAULT_RETRIEVAL_THRESHOLD until calibrated."""
DEFAULT_RETRIEVAL_THRESHOLD = 0.95

CALIBRATION_KINDS = ("block", "bowl", "ring", "mug", "box", "square")
"""The kinds of the calibration keys "{train colour} {kind}" (the demonstrations' objects)."""
CALIBRATION_WRONG = ("banana", "the hammer", "a red", "red", "orange block", "purple bowl", "white ring",
                     "pink mug", "red pentagon", "the red mug handle", "red pile", "middle brown block",
                     "pentagon hole", "the rope")
"""Phrases no calibration key names: tau must reject every one (unknown words, a colour alone,
another kind or a part in a stored colour, unseen colours)."""


def retrieval_threshold(backend) -> float:
    """tau for a backend: its own ``retrieval_threshold`` attribute, the table, or the default."""
    own = getattr(backend, "retrieval_threshold", None)
    if own is not None:
        return float(own)
    return RETRIEVAL_THRESHOLDS.get(getattr(backend, "name", ""), DEFAULT_RETRIEVAL_THRESHOLD)


def crop_at(colormap: np.ndarray, pixel: tuple[int, int], size: int) -> np.ndarray:
    """The (size, size, 3) crop of an (H, W, 3) image centred on pixel (row u, column v); edges replicated."""
    u, v = int(pixel[0]), int(pixel[1])
    h, w = colormap.shape[:2]
    if not (0 <= u < h and 0 <= v < w):
        raise InputError(f"pixel {(u, v)} lies outside the {h} x {w} image")
    half = size // 2
    padded = np.pad(colormap, ((half, size), (half, size), (0, 0)), mode="edge")
    return padded[u:u + size, v:v + size].copy()


@dataclass
class Retrieval:
    """Result of Eq. 2. index: row of D; score: text-text cosine; phrase: the stored phrase."""

    index: int
    score: float
    phrase: str


@dataclass
class CropDatabase:
    """D of Eq. 2. Arrays grow with ``add``; see the module docstring for the saved layout."""

    backend: str
    embed_dim: int
    crop_size: int
    crops: np.ndarray = None
    text_embeddings: np.ndarray = None
    image_embeddings: np.ndarray = None
    phrases: list[str] = field(default_factory=list)
    sources: list[dict] = field(default_factory=list)

    def __post_init__(self):
        c, d = self.crop_size, self.embed_dim
        if self.crops is None:
            self.crops = np.zeros((0, c, c, 3), np.uint8)
            self.text_embeddings = np.zeros((0, d), np.float32)
            self.image_embeddings = np.zeros((0, d), np.float32)

    def __len__(self) -> int:
        return len(self.phrases)

    def add(self, backend, crops: np.ndarray, phrases: Sequence[str], sources: Sequence[dict] | None = None) -> None:
        """Embed and append events. crops: (N, c, c, 3) uint8 (``crop_at``); phrases: N names."""
        if backend.name != self.backend or backend.embed_dim != self.embed_dim:
            raise InputError(f"database is for backend {self.backend!r} (D={self.embed_dim}), "
                             f"got {backend.name!r} (D={backend.embed_dim})")
        crops = np.asarray(crops, np.uint8)
        if crops.shape[1:] != (self.crop_size, self.crop_size, 3) or len(crops) != len(phrases):
            raise InputError(f"expected ({len(phrases)}, {self.crop_size}, {self.crop_size}, 3) crops, got {crops.shape}")
        if len(crops) == 0:
            return
        self.crops = np.concatenate([self.crops, crops])
        self.text_embeddings = np.concatenate([self.text_embeddings, _to_numpy(backend.encode_text(list(phrases)))])
        self.image_embeddings = np.concatenate([self.image_embeddings, _to_numpy(backend.encode_images(crops))])
        self.phrases += list(phrases)
        self.sources += [dict(s) for s in sources] if sources is not None else [{} for _ in phrases]

    def add_events(self, backend, colormap: np.ndarray, events: Sequence[tuple[tuple[int, int], str]],
                   source: dict | None = None) -> None:
        """Add the pick/place events of one demo step: events = [((u, v), phrase), ...] on ``colormap``."""
        crops = np.stack([crop_at(colormap, pix, self.crop_size) for pix, _ in events]) if events else None
        sources = [dict(source or {}, event=i) for i in range(len(events))]
        if events:
            self.add(backend, crops, [p for _, p in events], sources)

    def to_state(self) -> dict:
        """The database as checkpoint-safe values (torch tensors, strings) for ``torch.save`` with
        ``weights_only`` loading; ``from_state`` inverts it (sources are not kept)."""
        import torch

        return {"backend": self.backend, "embed_dim": self.embed_dim, "crop_size": self.crop_size,
                "crops": torch.from_numpy(self.crops), "text_embeddings": torch.from_numpy(self.text_embeddings),
                "image_embeddings": torch.from_numpy(self.image_embeddings), "phrases": list(self.phrases)}

    @staticmethod
    def from_state(state: dict) -> "CropDatabase":
        arrays = {k: state[k].numpy() for k in ("crops", "text_embeddings", "image_embeddings")}
        return CropDatabase(state["backend"], int(state["embed_dim"]), int(state["crop_size"]),
                            phrases=list(state["phrases"]), **arrays)


    def save(self, stem: str | Path) -> tuple[Path, Path]:
        """Atomically write stem.npz (arrays) and stem.json (metadata). Returns both paths."""
        stem = Path(stem)
        npz = atomic_save_npz(stem.with_suffix(".npz"), crops=self.crops, text_embeddings=self.text_embeddings,
                              image_embeddings=self.image_embeddings)
        meta = {"backend": self.backend, "embed_dim": self.embed_dim, "crop_size": self.crop_size,
                "phrases": self.phrases, "sources": self.sources}
        return npz, atomic_write_json(stem.with_suffix(".json"), meta)

    @staticmethod
    def load(stem: str | Path, backend=None) -> "CropDatabase":
        """Read stem.npz + stem.json; with ``backend`` given, check it is the one that built it."""
        stem = Path(stem)
        meta = json.loads(stem.with_suffix(".json").read_text())
        with np.load(stem.with_suffix(".npz"), allow_pickle=False) as z:
            arrays = {k: z[k] for k in ("crops", "text_embeddings", "image_embeddings")}
        if len(meta["phrases"]) != len(arrays["crops"]):
            raise InputError(f"{stem}: {len(meta['phrases'])} phrases but {len(arrays['crops'])} crops")
        if backend is not None and (backend.name != meta["backend"] or backend.embed_dim != meta["embed_dim"]):
            raise InputError(f"{stem} was built with backend {meta['backend']!r}; embeddings of "
                             f"{backend.name!r} are not comparable. Rebuild the database.")
        return CropDatabase(meta["backend"], int(meta["embed_dim"]), int(meta["crop_size"]), phrases=meta["phrases"],
                            sources=meta["sources"], **arrays)


def database_from_steps(backend, steps: Iterable[tuple], crop_size: int = 32, task: str | None = None) -> CropDatabase:
    """D from demonstration steps, the one builder: each step is (colormap (H, W, 3) uint8 before
    the step, its ``Grid``, the ``Action``, the instruction, a source dict such as {"seed": 3,
    "step": 0}); it adds the crops at the action's pick and place pixels (``Grid.xy_to_pix``),
    named by the instruction's pick and place phrases.

    crop_size: side of the stored crops; keep it equal to the extractor's top-down p so that
    E_crop and E_patch see the same scale. task: restrict instruction parsing to that template.
    """
    from .language import parse_instruction

    db = CropDatabase(backend.name, backend.embed_dim, crop_size)
    for colormap, grid, action, instruction, source in steps:
        goals = parse_instruction(instruction, task)
        events = [(grid.xy_to_pix(*pose.position[:2]), phrase)
                  for pose, phrase in ((action.pick, goals.pick), (action.place, goals.place))]
        db.add_events(backend, colormap, events, source)
    return db


def database_from_episodes(backend, episodes, crop_size: int = 32, task: str | None = None) -> CropDatabase:
    """D from stored demonstrations (``gem_lite.sim.dataset.Episode``): ``database_from_steps`` of
    every step t of each episode (the colormap before t, its action and instruction)."""
    def steps():
        for ep in episodes:
            grid = Grid.from_dict(ep.meta["grid"])
            for t, action in enumerate(ep.actions):
                yield ep.arrays["colormap"][t], grid, action, ep.meta["instructions"][t], {"seed": ep.seed, "step": t}

    return database_from_steps(backend, steps(), crop_size, task)


def query_crop(database: CropDatabase, text_embedding: np.ndarray, threshold: float) -> Retrieval | None:
    """Eq. 2: the entry whose phrase embedding is closest (cosine) to E_l; None if below tau or D empty."""
    if len(database) == 0:
        return None
    sims = database.text_embeddings @ np.asarray(text_embedding, np.float32).reshape(-1)  # (N,)
    best = int(np.argmax(sims))  # ties: the earliest event
    if sims[best] < threshold:
        return None
    return Retrieval(best, float(sims[best]), database.phrases[best])


def visual_relevancy(patches: PatchEmbeddings, crop_embedding: np.ndarray, unpatchify_mode: str = "bilinear") -> np.ndarray:
    """Eq. 3: raw cosine map between E_crop (D,) and every patch embedding of the top-down image -> (H, W)."""
    return unpatchify(patch_scores(patches, crop_embedding)[0], patches.grid, unpatchify_mode)


def fuse_relevancy(textual: np.ndarray, visual: np.ndarray | None, text_visual_ratio: float = 0.8) -> np.ndarray:
    """Pixel-wise w * textual + (1 - w) * visual of two [0, 1] maps; the textual map when visual is None."""
    if not 0.0 <= text_visual_ratio <= 1.0:
        raise InputError(f"text_visual_ratio must be in [0, 1], got {text_visual_ratio}")
    if visual is None:
        return np.asarray(textual, np.float32)
    if visual.shape != textual.shape:
        raise InputError(f"textual {textual.shape} and visual {visual.shape} maps differ in shape")
    return (text_visual_ratio * textual + (1.0 - text_visual_ratio) * visual).astype(np.float32)
