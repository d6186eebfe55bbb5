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

``gem_lite.models.pose_to_action`` turns these into (u, v, bin) for any rotation count.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from ..perception.geometry import wrap_angle
from ..relevancy.language import parse_instruction
from ..sim.dataset import Episode
from .augment import SE2, TopDownSample, augment, random_se2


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


def examples_from_episodes(episodes: list[Episode], extractor, progress: bool = True) -> list[Example]:
    """Every step of every episode as an ``Example`` (relevancy from ``extractor.maps``)."""
    examples = []
    for episode in tqdm(episodes, desc="relevancy maps", disable=not progress):
        task = episode.meta["task"]
        for t, (action, instruction) in enumerate(zip(episode.actions, episode.meta["instructions"])):
            obs = episode.observation(t)
            goals = parse_instruction(instruction, task)
            maps = extractor.maps(obs, goals.pick, goals.place)
            grid = obs.top_down.grid
            pick_uv = np.array(grid.xy_to_pix(*action.pick.position[:2]))
            place_uv = np.array(grid.xy_to_pix(*action.place.position[:2]))
            seg = torch.from_numpy(obs.top_down.segmentation.astype(np.int64))
            sample = TopDownSample(torch.from_numpy(obs.top_down.rgbd()).permute(2, 0, 1).contiguous(),
                                   torch.from_numpy(maps.stack()), pick_uv, place_uv, float(action.pick.yaw),
                                   float(wrap_angle(action.place.yaw - action.pick.yaw)), seg)
            text = torch.from_numpy(np.stack([extractor.text_embedding(goals.pick),
                                              extractor.text_embedding(goals.place)])).float()
            examples.append(Example(sample, text, (task, episode.seed, t)))
    return examples


def make_batch(examples: list[Example], rng: np.random.Generator | None = None, max_shift: float = 20.0,
               max_tries: int = 10) -> dict[str, torch.Tensor]:
    """Stack examples into a batch, each moved by its own random SE(2) when ``rng`` is given.

    A transform that would push a label off the grid is redrawn (up to ``max_tries``, then the
    example is used unaugmented). Returns rgbd (B, 4, H, W), relevancy (B, 2, H, W), text (B, 2, D),
    pick_uv / place_uv (B, 2) long, pick_yaw / place_delta (B,) float.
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
    return {
        "rgbd": torch.stack([s.rgbd for s in samples]), "relevancy": torch.stack([s.relevancy for s in samples]),
        "text": torch.stack([ex.text for ex in examples]),
        "pick_uv": torch.tensor(np.stack([np.round(s.pick_uv) for s in samples]), dtype=torch.long),
        "place_uv": torch.tensor(np.stack([np.round(s.place_uv) for s in samples]), dtype=torch.long),
        "pick_yaw": torch.tensor([s.pick_yaw for s in samples]),
        "place_delta": torch.tensor([s.place_delta for s in samples]),
    }


def _on_grid(sample: TopDownSample, shape) -> bool:
    h, w = shape
    return all(0 <= round(uv[0]) < h and 0 <= round(uv[1]) < w for uv in (sample.pick_uv, sample.place_uv))


__all__ = ["SE2", "Example", "examples_from_episodes", "make_batch"]
