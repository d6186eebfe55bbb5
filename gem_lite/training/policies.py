"""Trainable policies: a pick module and a place module with one loss and one ``maps``.

GEM and the two Table I baselines share this interface, so the trainer, the agent and the CLI
treat them alike (the agent turns the two maps into an ``Action``, ``models.maps_to_action``).
A policy only says how to get its two maps from a batch (keys of
``data.make_batch``); everything else lives once in ``Policy``:

    loss(batch) -> (scalar, {"pick": float, "place": float})   cross-entropy over each whole map
    maps(inputs) -> (pick (n, H, W), place (n, H, W))            of one sample, place at the pick argmax
    describe() -> dict                                          what a checkpoint must match

| policy | pick map | place map | extra input |
|---|---|---|---|
| ``gem`` | language steerable kernel on UNet features x R^pick | key x R^place, kernel from the RGB-D window at the pick | relevancy |
| ``transporter-lan`` | UNet(o, l) logits, one bin | query UNet on n rotated RGB-D crops | - |
| ``cliport`` | two-stream (RGB-D + dense CLIP) logits, one bin | two-stream key; query on n rotated windows | dense CLIP |
"""
from __future__ import annotations

import torch
from torch import nn

from ..errors import InputError
from ..models import (Ablation, BaselineConfig, CLIPortPick, CLIPortPlace, PickConfig, PickModule, PlaceConfig,
                      PlaceModule, TransporterLanPick, TransporterLanPlace, action_map_loss, decode_action,
                      symmetric_bins)
from ..models.core import to_action_grid
from ..perception.geometry import yaw_to_bin


class Policy(nn.Module):
    """Base class: subclasses set ``kind``, ``needs_dense``, ``self.pick``, ``self.place`` and
    implement ``pick_logits`` / ``place_logits`` on native (stride-s) maps."""

    kind = "policy"
    needs_relevancy = False  # whether batches must carry the relevancy maps R^pick, R^place
    needs_dense = False  # whether batches must carry the dense CLIP grid (data.dense_clip)

    def __init__(self, backend: str):
        super().__init__()
        self.backend = backend

    def pick_logits(self, batch: dict) -> torch.Tensor:
        """(B, n_pick, H/s, W/s) native pick logits."""
        raise NotImplementedError

    def place_logits(self, batch: dict, pick_uv: torch.Tensor) -> torch.Tensor:
        """(B, n_place, H/s, W/s) native place logits given the (B, 2) full-resolution pick pixels."""
        raise NotImplementedError

    def describe(self) -> dict:
        return {"kind": self.kind, "backend": self.backend, "pick": self.pick.config.to_dict(),
                "place": self.place.config.to_dict()}

    def loss(self, batch: dict) -> tuple[torch.Tensor, dict]:
        pc, qc = self.pick.config, self.place.config
        pick = action_map_loss(self.pick_logits(batch), batch["pick_uv"], self.pick_targets(batch), pc.map_stride)
        place = action_map_loss(self.place_logits(batch, batch["pick_uv"]), batch["place_uv"],
                                yaw_to_bin(batch["place_delta"], qc.n_rotations), qc.map_stride)
        return pick + place, {"pick": pick.item(), "place": place.item()}

    def pick_targets(self, batch: dict) -> torch.Tensor:
        """(B, n_pick) mask of the pick bins equivalent under the picked object's symmetry
        (``symmetric_bins``); (B,) demonstrated bins for a batch without ``pick_symmetry``."""
        if "pick_symmetry" not in batch:
            return yaw_to_bin(batch["pick_yaw"], self.pick_bins)
        return symmetric_bins(batch["pick_yaw"], batch["pick_symmetry"], self.pick_bins)

    @property
    def pick_bins(self) -> int:
        """Rotation bins of the pick map (1 for the baselines: a suction pick has no angle)."""
        c = self.pick.config
        return getattr(c, "pick_rotations", None) or c.n_rotations

    @torch.no_grad()
    def maps(self, inputs: dict) -> tuple[torch.Tensor, torch.Tensor]:
        """One sample's inputs (each key with a leading batch dim of 1) -> the full-resolution
        pick map (n_pick, H, W) and the place map (n, H, W) conditioned on the pick argmax."""
        self.eval()
        pick = to_action_grid(self.pick_logits(inputs), self.pick.config.map_stride)[0]
        u, v, _ = decode_action(pick)
        pick_uv = torch.tensor([[u, v]], device=pick.device)
        place = to_action_grid(self.place_logits(inputs, pick_uv), self.place.config.map_stride)[0]
        return pick, place


class GemPolicy(Policy):
    """GEM: ``PickModule`` (language steerable kernel) + ``PlaceModule`` (kernel from the pick window)."""

    kind = "gem"
    needs_relevancy = True

    def __init__(self, pick: PickConfig, place: PlaceConfig, backend: str):
        super().__init__(backend)
        if pick.text_dim != place.text_dim:
            raise InputError(f"pick and place text_dim differ ({pick.text_dim} vs {place.text_dim})")
        self.pick, self.place = PickModule(pick), PlaceModule(place)

    def pick_logits(self, batch):
        return self.pick.logits(batch["rgbd"], batch["text"][:, 0], batch["relevancy"][:, 0])

    def place_logits(self, batch, pick_uv):
        return self.place.logits(batch["rgbd"], batch["text"][:, 1], batch["relevancy"][:, 1], pick_uv)


class TransporterLanPolicy(Policy):
    """Transporter-Lan (Table I): text at the UNet bottleneck, no relevancy, no steerable kernel."""

    kind = "transporter-lan"

    def __init__(self, config: BaselineConfig, backend: str):
        super().__init__(backend)
        self.pick, self.place = TransporterLanPick(config), TransporterLanPlace(config)

    def pick_logits(self, batch):
        return self.pick.logits(batch["rgbd"], batch["text"][:, 0])

    def place_logits(self, batch, pick_uv):
        return self.place.logits(batch["rgbd"], batch["text"][:, 1], None, pick_uv)


class CLIPortPolicy(Policy):
    """CLIPort-style two-stream model (Table I): dense CLIP patch features instead of relevancy."""

    kind = "cliport"
    needs_dense = True

    def __init__(self, config: BaselineConfig, backend: str):
        super().__init__(backend)
        self.pick, self.place = CLIPortPick(config), CLIPortPlace(config)

    def pick_logits(self, batch):
        return self.pick.logits(batch["rgbd"], batch["text"][:, 0], _dense(batch))

    def place_logits(self, batch, pick_uv):
        return self.place.logits(batch["rgbd"], batch["text"][:, 1], _dense(batch), pick_uv)


def _dense(batch: dict) -> torch.Tensor:
    if "dense" not in batch:
        raise InputError("the CLIPort-style policy needs the dense CLIP grid: build examples with dense=True")
    return batch["dense"]


POLICIES = ("gem", "transporter-lan", "cliport")


def make_policy(kind: str, text_dim: int, backend: str, ablation: Ablation = Ablation(),
                n_rotations: int = 16, place_crop: int = PlaceConfig.crop_size) -> Policy:
    """A fresh policy of ``kind`` at the kit's CPU defaults. ``ablation`` (Table III) applies to GEM
    only; ``place_crop``: the place kernel size k in feature cells, every model's."""
    if kind == "gem":
        return GemPolicy(PickConfig(text_dim=text_dim, n_rotations=n_rotations, ablation=ablation),
                         PlaceConfig(text_dim=text_dim, n_rotations=n_rotations, ablation=ablation,
                                     crop_size=place_crop), backend)
    if ablation != Ablation():
        raise InputError(f"ablations are switches of GEM; the {kind!r} baseline takes none")
    config = BaselineConfig(text_dim=text_dim, clip_dim=text_dim, n_rotations=n_rotations, crop_size=place_crop)
    if kind == "transporter-lan":
        return TransporterLanPolicy(config, backend)
    if kind == "cliport":
        return CLIPortPolicy(config, backend)
    raise InputError(f"unknown model {kind!r}; choose one of {', '.join(POLICIES)}")


def policy_from_description(description: dict) -> Policy:
    """Rebuild a policy (untrained) from ``describe()``, e.g. to load a checkpoint."""
    kind, backend = description["kind"], description["backend"]
    if kind == "gem":
        return GemPolicy(PickConfig.from_dict(description["pick"]), PlaceConfig.from_dict(description["place"]),
                         backend)
    config = BaselineConfig.from_dict(description["pick"])
    if kind == "transporter-lan":
        return TransporterLanPolicy(config, backend)
    if kind == "cliport":
        return CLIPortPolicy(config, backend)
    raise InputError(f"unknown model {kind!r} in the checkpoint; known: {', '.join(POLICIES)}")
