"""The multi-table trick (paper Sec. IV-B, the Spot experiment): a policy trained on one table acts
on several, because its actions are pixels.

    union = concat_tables([inputs of table 0, inputs of table 1, ...])   side by side
    pick, place = policy.maps(union)                                     one forward pass
    table, (u, v, bin) = union_argmax(pick, width)                       back to one table

Every table's inputs are computed in its own frame (its top-down grid, its cameras' relevancy
maps), then placed side by side along the image's column axis: table k fills columns
[k W, (k + 1) W) of a (C, H, K W) union (H rows along world y, W columns along world x, the
``Grid`` convention). The fully convolutional policy runs once on the union; the union's argmax
falls in the columns of one table, and subtracting that table's offset k W gives the pixel in the
table's own grid, so the pose is in that table's frame (``maps_to_action`` with its heightmap and
grid). Training never saw a union: the equivariant maps are local, so a table next to another
looks like a table next to empty floor, which is what lets the trick work at all.

Place: the place map is conditioned on the pick over the whole union (the policy's own ``maps``),
and read on the pick's table only: here each table is its own simulator and
an arm cannot carry an object from one to another (the paper's Spot walks; ours does not). Where
the unrestricted argmax would have fallen is kept (``place_union_table``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..errors import InputError
from ..models import maps_to_action
from ..perception.action import Action
from ..perception.observation import Observation
from .data import phrase_inputs

SPATIAL_KEYS = ("rgbd", "relevancy", "dense")
"""Inputs laid out on the top-down grid (concatenated); the others (text) are shared by all tables."""


def concat_tables(inputs: list[dict]) -> dict:
    """Per-table model inputs (``data.phrase_inputs``: rgbd (4, H, W), relevancy (2, H, W), dense
    (D, H/4, W/4), text (2, D)) -> one input whose spatial maps are the tables side by side along
    the last (column) axis: (C, H, K W); text is the first table's (the same instruction)."""
    if not inputs:
        raise InputError("concat_tables needs the inputs of at least one table")
    shapes = {tuple(x["rgbd"].shape) for x in inputs}
    if len(shapes) != 1:
        raise InputError(f"every table must have the same top-down grid; got rgbd shapes {sorted(shapes)}")
    union = {k: torch.cat([x[k] for x in inputs], dim=-1) for k in SPATIAL_KEYS if k in inputs[0]}
    return {**inputs[0], **union}


def table_of(column: int, width: int, n_tables: int) -> tuple[int, int]:
    """A union column -> (table index, column in that table's grid)."""
    if not 0 <= column < width * n_tables:
        raise InputError(f"column {column} is outside a union of {n_tables} tables of width {width}")
    return column // width, column % width


def union_argmax(union_map: torch.Tensor, width: int, table: int | None = None) -> tuple[int, tuple[int, int, int]]:
    """argmax of an (n, H, K W) union map -> (table, (u, v, bin)) with (u, v) in that table's grid.
    table: search that table's columns only (None: the whole union)."""
    n, h, total = union_map.shape
    if total % width:
        raise InputError(f"a union of width {total} is not a whole number of tables of width {width}")
    scores = union_map
    if table is not None:
        scores = torch.full_like(union_map, -torch.inf)
        scores[..., table * width:(table + 1) * width] = union_map[..., table * width:(table + 1) * width]
    flat = int(scores.reshape(-1).argmax())
    i, u, column = flat // (h * total), (flat // total) % h, flat % total
    k, v = table_of(column, width, total // width)
    return k, (u, v, i)


def table_slice(union_map: torch.Tensor, table: int, width: int) -> torch.Tensor:
    """Table ``table``'s (n, H, W) part of an (n, H, K W) union map."""
    return union_map[..., table * width:(table + 1) * width]


@dataclass
class MultiTableDecision:
    """One decision over K tables. table: where the pick (and so the action) is. action: the pick
    and place poses in that table's frame. pick_map, place_map: (n, H, K W) union logits.
    place_union_table: the table of the unrestricted place argmax. inputs: the union input."""

    table: int
    action: Action
    pick_map: torch.Tensor
    place_map: torch.Tensor
    place_union_table: int
    inputs: dict


def decide_tables(agent, observations: list[Observation], pick: str, place: str) -> MultiTableDecision:
    """Run ``agent``'s policy once on the K tables' observations side by side (see the module
    docstring); returns the table of the union's pick argmax and the action in its frame."""
    policy = agent.policy
    inputs = concat_tables([phrase_inputs(obs, pick, place, agent.extractor, policy.needs_relevancy,
                                          policy.needs_dense)[0] for obs in observations])
    pick_map, place_map = policy.maps({k: v[None].to(agent.device) for k, v in inputs.items()})
    pick_map, place_map = pick_map.cpu(), place_map.cpu()
    width = observations[0].top_down.grid.shape[1]
    table, _ = union_argmax(pick_map, width)
    place_union_table, _ = union_argmax(place_map, width)
    top = observations[table].top_down
    action = maps_to_action(table_slice(pick_map, table, width), table_slice(place_map, table, width),
                            top.heightmap, top.grid)
    return MultiTableDecision(table, action, pick_map, place_map, place_union_table, inputs)


def union_image(images: list[np.ndarray]) -> np.ndarray:
    """(H, W, ...) per-table top-down images -> the (H, K W, ...) union, for drawing."""
    return np.concatenate(images, axis=1)


__all__ = ["MultiTableDecision", "concat_tables", "decide_tables", "table_of", "table_slice", "union_argmax",
           "union_image"]
