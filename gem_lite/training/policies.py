"""Trainable policies: a pick module and a place module with one loss and one ``act``.

Each policy exposes the same three methods, so the trainer, the agent and the CLI treat GEM and
the baselines alike:

    loss(batch) -> (scalar, {"pick": float, "place": float})   cross-entropy over each whole map
    act(rgbd, text, relevancy, heightmap, grid) -> Action       argmax of both maps
    describe() -> dict                                          what a checkpoint must match

Batch keys are those of ``data.make_batch``.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ..models import PickConfig, PickModule, PlaceConfig, PlaceModule, action_map_loss, maps_to_action
from ..perception.geometry import DEFAULT_GRID, Grid


def yaw_bins(yaw: torch.Tensor, n: int) -> torch.Tensor:
    """(B,) yaw in rad -> (B,) nearest rotation bin of n (bin i = 2 pi i / n, see perception.geometry)."""
    return torch.round(torch.remainder(yaw, 2 * np.pi) / (2 * np.pi / n)).long() % n


class GemPolicy(nn.Module):
    """GEM: ``PickModule`` (language steerable kernel) + ``PlaceModule`` (rotated pick crop)."""

    kind = "gem"

    def __init__(self, pick: PickConfig, place: PlaceConfig, backend: str):
        super().__init__()
        if pick.text_dim != place.text_dim:
            raise ValueError(f"pick and place text_dim differ ({pick.text_dim} vs {place.text_dim})")
        self.pick, self.place, self.backend = PickModule(pick), PlaceModule(place), backend

    def describe(self) -> dict:
        return {"kind": self.kind, "backend": self.backend, "pick": self.pick.config.to_dict(),
                "place": self.place.config.to_dict()}

    def loss(self, batch: dict) -> tuple[torch.Tensor, dict]:
        rgbd, text, rel = batch["rgbd"], batch["text"], batch["relevancy"]
        pc, qc = self.pick.config, self.place.config
        pick = action_map_loss(self.pick.logits(rgbd, text[:, 0], rel[:, 0]), batch["pick_uv"],
                               yaw_bins(batch["pick_yaw"], pc.n_rotations), pc.map_stride)
        place = action_map_loss(self.place.logits(rgbd, text[:, 1], rel[:, 1], batch["pick_uv"]), batch["place_uv"],
                                yaw_bins(batch["place_delta"], qc.n_rotations), qc.map_stride)
        return pick + place, {"pick": pick.item(), "place": place.item()}

    @torch.no_grad()
    def act(self, rgbd: torch.Tensor, text: torch.Tensor, relevancy: torch.Tensor, heightmap: np.ndarray,
            grid: Grid = DEFAULT_GRID):
        """One sample: rgbd (1, 4, H, W), text (1, 2, D), relevancy (1, 2, H, W) -> ``Action``."""
        self.eval()
        pick_map = self.pick(rgbd, text[:, 0], relevancy[:, 0])[0]  # (n, H, W)
        flat = int(pick_map.flatten().argmax())
        h, w = pick_map.shape[-2:]
        pick_uv = torch.tensor([[(flat % (h * w)) // w, flat % w]])
        place_map = self.place(rgbd, text[:, 1], relevancy[:, 1], pick_uv)[0]
        return maps_to_action(pick_map, place_map, heightmap, grid)
