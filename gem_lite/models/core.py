"""Shared pieces of the models: input checks and moving maps between resolutions.

Every model reads the same inputs (fixed interface, see ``gem_lite.models``):

| Symbol    | Shape        | Description                                                       |
|-----------|--------------|-------------------------------------------------------------------|
| rgbd      | (B, 4, H, W) | float32 top-down RGB in [0, 1] then height in metres              |
| text      | (B, D)       | float32 L2-normalised CLIP sentence embedding, D = ``text_dim``   |
| relevancy | (B, H, W)    | float32 relevancy map in [0, 1] on the same grid                  |
| logits    | (B, n, h, w) | native action map, h = H/s; ``forward`` upsamples it to (H, W)  |
"""
from __future__ import annotations

import torch
import torch.nn.functional as F


def check_inputs(rgbd: torch.Tensor, text: torch.Tensor | None, relevancy: torch.Tensor | None,
                 text_dim: int, multiple: int) -> None:
    """Raise a ValueError that says what is wrong with the model inputs and how to fix it."""
    if rgbd.dim() != 4 or rgbd.shape[1] != 4:
        raise ValueError(f"rgbd must be (B, 4, H, W) (RGB then height), got {tuple(rgbd.shape)}; "
                         "from TopDown.rgbd() (H, W, 4) use torch.from_numpy(x).permute(2, 0, 1)[None]")
    B, _, H, W = rgbd.shape
    if H % multiple or W % multiple:
        raise ValueError(f"H and W must be multiples of {multiple} (map stride x UNet downsampling), "
                         f"got {(H, W)}; pad or crop the top-down image, or use fewer UNet levels")
    if text is not None and (text.dim() != 2 or text.shape != (B, text_dim)):
        raise ValueError(f"text must be (B={B}, D={text_dim}) sentence embeddings, got {tuple(text.shape)}; "
                         "set text_dim in the config to the CLIP backend's embedding width")
    if relevancy is not None and relevancy.shape != (B, H, W):
        raise ValueError(f"relevancy must be (B, H, W) = {(B, H, W)}, got {tuple(relevancy.shape)}")


def gate_by_relevancy(features: torch.Tensor, relevancy: torch.Tensor | None, stride: int, multiply: bool,
                      name: str) -> torch.Tensor:
    """A (x) R of Fig. 3: (B, C, h, w) features times the (B, H, W) relevancy map averaged to (h, w).

    ``multiply=False`` is the "w.o Relevancy Map" ablation: the features pass unchanged.
    """
    if not multiply:
        return features
    if relevancy is None:
        raise ValueError(f"relevancy is None but the model multiplies by it; pass {name} "
                         "or build the model with Ablation(no_relevancy=True)")
    return features * to_feature_grid(relevancy, stride)


def to_feature_grid(relevancy: torch.Tensor, stride: int) -> torch.Tensor:
    """(B, H, W) map -> (B, 1, H/s, W/s) by averaging each s x s block (the cells a feature covers)."""
    return F.avg_pool2d(relevancy[:, None], stride) if stride > 1 else relevancy[:, None]


def to_action_grid(logits: torch.Tensor, stride: int) -> torch.Tensor:
    """(B, n, H/s, W/s) -> (B, n, H, W) bilinear upsampling of the logits.

    With ``align_corners=False`` and an integer factor the fine and coarse cell centres are placed
    symmetrically, so this commutes exactly with rot90 and flips: the C4 case of Eq. 4 survives
    the upsampling (the C4 test covers it).
    """
    if stride == 1:
        return logits
    return F.interpolate(logits, scale_factor=stride, mode="bilinear", align_corners=False)


def feature_pixel(uv: torch.Tensor, stride: int) -> torch.Tensor:
    """Action-grid pixels -> the native (feature-grid) cell that contains them: (u // s, v // s).

    | Symbol | Shape  | Description                                             |
    |--------|--------|---------------------------------------------------------|
    | uv     | (B, 2) | int pixels (row u, col v) on the full (H, W) action grid |
    | return | (B, 2) | cells (row, col) on the native (H/s, W/s) grid           |

    Pixel mapping: native cell a covers full-resolution pixels s a .. s a + s - 1 and its centre
    is pixel s a + (s - 1) / 2 (rows and columns alike). That is the geometry of
    ``to_action_grid`` (align_corners=False), so a one-hot native cell upsamples to a bump whose
    maximum lies inside those s x s pixels: the training label cell (``action_map_loss``), the
    argmax of the upsampled map and the place crop pivot all agree.
    """
    return torch.div(uv, stride, rounding_mode="floor")
