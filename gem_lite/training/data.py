"""Training examples from stored demonstrations, in the simulator's exact conventions.

Each step of a demonstration becomes one example: the top-down RGB-D before the step, the pick and
place relevancy maps of its instruction (computed once per observation here, then reused by every
epoch and augmentation), the CLIP embeddings of the two phrases, and the labels:

| label | from the oracle's action | convention |
|---|---|---|
| pick_uv | pick position | (row, column) cell, ``Grid.xy_to_pix`` |
| pick_yaw | pick tool yaw | rad, world |
| place_uv | place position | (row, column) cell |
| place_delta | place yaw - pick yaw | rad, the rotation applied to the object |
| pick_symmetry | the picked object's shape symmetry | rad, ``pick_symmetry``; the pick yaws equivalent under it are all correct |

``gem_lite.models.pose_to_action`` turns these into (u, v, bin) for any rotation count.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from tqdm.auto import tqdm

from ..perception.geometry import wrap_angle
from ..perception.observation import Observation
from ..models import Ablation
from ..relevancy.extractor import VIEW_ORDER, RelevancyConfig, first_views
from ..relevancy.language import parse_instruction
from ..sim.dataset import Episode
from .augment import SE2, TopDownSample, augment, random_se2


DENSE_STRIDE = 4
"""The dense CLIP input of the CLIPort-style baseline is kept at 1/4 of the top-down grid (80 x 40):
fine enough to warp with the augmentation, coarse enough to store (1.6 MB per example at D = 128)."""


@dataclass
class Example:
    """One (observation, instruction, action) tuple ready for training.

    sample: the top-down maps, relevancy and labels (``augment.TopDownSample``).
    text: (2, D) float32 CLIP embeddings of the pick and place phrases.
    source: (task, seed, step) for bookkeeping.
    """

    sample: TopDownSample
    text: torch.Tensor
    source: tuple[str, int, int]


def dense_clip(extractor, obs: Observation, stride: int = DENSE_STRIDE) -> torch.Tensor:
    """(D, H/stride, W/stride) float32: the top-down patch embeddings E_patch (D, m, n), spread to
    pixels by inverse patchification (bilinear) and average-pooled to 1/stride, so that the grid is
    aligned with the top-down maps and can be warped like them."""
    return F.avg_pool2d(torch.from_numpy(extractor.dense_features(obs))[None], stride)[0]


def relevancy_config(ablation: Ablation, views: int = len(VIEW_ORDER)) -> RelevancyConfig:
    """The kit's relevancy settings with the Table III relevancy switches of ``ablation`` applied;
    views: the multi-view textual map uses the first ``views`` camera views, front first (Table V)."""
    return RelevancyConfig(multi_view=ablation.relevancy_views == "multi", use_visual=ablation.use_visual_relevancy,
                           view_names=first_views(views))


def phrase_inputs(obs: Observation, pick: str, place: str, extractor, relevancy: bool = True,
                  dense: bool = False) -> tuple[dict, object]:
    """The model inputs of one observation and a (pick, place) phrase pair, the same for training
    and acting.

    Returns ({rgbd (4, H, W), relevancy (2, H, W), text (2, D), dense (D, H/4, W/4) if asked},
    the ``RelevancyMaps`` or None). Relevancy is ``extractor.maps`` of the two phrases; a policy
    that does not read it (the baselines) gets an empty (0, H, W) tensor instead, which skips the
    costly multi-view maps.
    """
    maps = extractor.maps(obs, pick, place) if relevancy else None
    h, w = obs.top_down.grid.shape
    inputs = {"rgbd": torch.from_numpy(obs.top_down.rgbd()).permute(2, 0, 1).contiguous(),
              "relevancy": torch.from_numpy(maps.stack()) if relevancy else torch.zeros(0, h, w),
              "text": torch.from_numpy(np.stack([extractor.text_embedding(pick),
                                                 extractor.text_embedding(place)])).float()}
    if dense:
        inputs["dense"] = dense_clip(extractor, obs)
    return inputs, maps


def observation_inputs(obs: Observation, instruction: str, task: str | None, extractor,
                       relevancy: bool = True, dense: bool = False) -> tuple[dict, object]:
    """``phrase_inputs`` of the instruction's parsed pick and place phrases."""
    goals = parse_instruction(instruction, task)
    return phrase_inputs(obs, goals.pick, goals.place, extractor, relevancy, dense)


def examples_from_episodes(episodes: list[Episode], extractor, relevancy: bool = True, dense: bool = False,
                           progress: bool = True) -> list[Example]:
    """Every step of every episode as an ``Example`` (inputs from ``observation_inputs``; relevancy
    and dense say which optional inputs the policy reads, see ``Policy.needs_relevancy``)."""
    examples = []
    for episode in tqdm(episodes, desc="relevancy maps", disable=not progress):
        task = episode.meta["task"]
        with extractor.episode():  # each crop of the episode encoded once
            for t, (action, instruction) in enumerate(zip(episode.actions, episode.meta["instructions"])):
                obs = episode.observation(t)
                inputs, _ = observation_inputs(obs, instruction, task, extractor, relevancy, dense)
                grid = obs.top_down.grid
                pick_uv = np.array(grid.xy_to_pix(*action.pick.position[:2]))
                seg = obs.top_down.segmentation
                sample = TopDownSample(inputs["rgbd"], inputs["relevancy"], pick_uv,
                                       np.array(grid.xy_to_pix(*action.place.position[:2])), float(action.pick.yaw),
                                       float(wrap_angle(action.place.yaw - action.pick.yaw)),
                                       torch.from_numpy(seg.astype(np.int64)), inputs.get("dense"),
                                       pick_symmetry(episode, t, int(seg[tuple(pick_uv)])))
                examples.append(Example(sample, inputs["text"], (task, episode.seed, t)))
    return examples


def pick_symmetry(episode: Episode, t: int, body: int) -> float:
    """Shape symmetry (rad) of the object picked at step t: the goal's ``pick_symmetries`` entry of
    ``body`` (the body under the pick cell), or the common value when every goal object shares it.
    Episodes recorded before the field existed, or a pick off every goal object, give 2 pi: the
    one demonstrated bin."""
    symmetries = episode.meta.get("pick_symmetries", [])
    if t >= len(symmetries) or not symmetries[t]:
        return 2 * np.pi
    values = symmetries[t]
    if len(set(values)) == 1:
        return float(values[0])
    bodies = episode.meta["pick_bodies"][t]
    return float(values[bodies.index(body)]) if body in bodies else 2 * np.pi


def make_batch(examples: list[Example], rng: np.random.Generator | None = None, max_shift: float = 20.0,
               max_tries: int = 10) -> dict[str, torch.Tensor]:
    """Stack examples into a batch, each moved by its own random SE(2) when ``rng`` is given.

    A transform that would push a label off the grid is redrawn (up to ``max_tries``, then the
    example is used unaugmented). Returns rgbd (B, 4, H, W), relevancy (B, 2, H, W), text (B, 2, D),
    pick_uv / place_uv (B, 2) long, pick_yaw / place_delta / pick_symmetry (B,) float.
    """
    samples = []
    for ex in examples:
        s = ex.sample
        if rng is not None:
            for _ in range(max_tries):
                moved = augment(s, random_se2(rng, max_shift))
                if _on_grid(moved, s.rgbd.shape[-2:]):
                    s = moved
                    break
        samples.append(s)
    batch = {
        "rgbd": torch.stack([s.rgbd for s in samples]), "relevancy": torch.stack([s.relevancy for s in samples]),
        "text": torch.stack([ex.text for ex in examples]),
        "pick_uv": torch.tensor(np.stack([np.round(s.pick_uv) for s in samples]), dtype=torch.long),
        "place_uv": torch.tensor(np.stack([np.round(s.place_uv) for s in samples]), dtype=torch.long),
        "pick_yaw": torch.tensor([s.pick_yaw for s in samples]),
        "place_delta": torch.tensor([s.place_delta for s in samples]),
        "pick_symmetry": torch.tensor([s.pick_symmetry for s in samples]),
    }
    if all(s.dense is not None for s in samples):
        batch["dense"] = torch.stack([s.dense for s in samples])
    return batch


def _on_grid(sample: TopDownSample, shape) -> bool:
    h, w = shape
    return all(0 <= round(uv[0]) < h and 0 <= round(uv[1]) < w for uv in (sample.pick_uv, sample.place_uv))


__all__ = ["SE2", "Example", "dense_clip", "examples_from_episodes", "make_batch", "observation_inputs", "phrase_inputs",
           "relevancy_config"]
