"""The generalisation studies of paper Sec. IV-C (Fig. 7) as benchmark cells, and their curves.

    study_cells("spatial" | "objects" | "multi-table")   the cells of one study, in run order
    spatial_curve(records), object_curve(records)        score against training poses / objects

| study | testbed | points | demos per cell |
|---|---|---|---|
| spatial | ``spatial-mug-in-box-{axis}-n{n}-s{s}`` | n = 12, 6, 3, 1 training poses per axis | n x ``demos_per_pose`` |
| objects | ``novel-object-in-box-n{n}-s{s}`` | n = 12, 9, 6, 3 training objects | n x ``demos_per_object`` |
| multi-table | two composed tables (``multi_table``) | - | Table I's GEM cell, 10 |

A cell trains one model, then evaluates ``episodes`` test seeds: every spatial pose in turn, or the
12 - n objects training never named in turn; the multi-table study runs Table I's GEM cell on
pick-object-part-in-box (one table), then two-table episodes.

Models: GEM, Transporter-Lan and the CLIPort-style model. The paper's baseline in Fig. 7 is
OpenVLA fine-tuned on the same demonstrations; a 7 B-parameter model with its pretraining data is
out of reach of an offline CPU kit, so the kit's curves compare GEM with the Table I baselines.

A spatial cell is scored separately on the test episodes whose pose training saw and on the others
(``spatial_mug_in_box.pose_index``, ``seen_poses``): with 12 training poses every pose is seen, with
one pose 11 of 12 are unseen. An object cell's score is on unseen objects only (all 12 seen at n = 12).
Subset seeds: each seed is one draw of which poses / objects training sees (``sim.tasks.study``);
the curves average the cells of every subset seed run.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ConfigBase
from ..errors import InputError
from ..sim.tasks.novel_object_in_box import N_TRAIN_POINTS
from ..sim.tasks.spatial_mug_in_box import AXES, POSE_POINTS, pose_index, seen_poses
from .cells import Cell, record_of, task_variants
from .runner import cell_cpu_s

STUDIES = ("spatial", "objects", "multi-table")
STUDY_MODELS = ("gem", "transporter-lan", "cliport")
SPATIAL, OBJECTS = "spatial-mug-in-box", "novel-object-in-box"
MULTI_TABLE_TASK = "pick-object-part-in-box"


@dataclass(frozen=True)
class StudyConfig(ConfigBase):
    """Budgets of the studies. pose_subset_seeds / object_subset_seeds: draws of the training subset
    per point (two for objects: at n_train = 9 only 3 objects are held out, so one draw decides a
    point; more pose draws are the cheapest next gain for the spatial curve).
    demos_per_pose / demos_per_object: demonstrations per training item. spatial_episodes: test
    episodes per spatial cell (12 = every pose once; a pose's scene has nothing random, so a second
    episode of it would repeat the first); object_episodes: per object cell (36 = each of 9 unseen
    objects 4 times at n_train = 3). val_demos: ``Cell``'s. steps: half of Table I's 800, a cost cap
    and not a tuned setting: at 400 the 48 cells took 3.4 CPU h (``results/README.md``; 800 steps
    would about double the training part, which is linear in steps), and Table I's GEM cells kept step 200 or 400 on val.
    multi_table_episodes: two-table test episodes on ``tables`` tables (its model is Table I's cell,
    800 steps)."""

    models: tuple[str, ...] = STUDY_MODELS
    pose_subset_seeds: tuple[int, ...] = (0,)
    object_subset_seeds: tuple[int, ...] = (0, 1)
    demos_per_pose: int = 1
    demos_per_object: int = 2
    spatial_episodes: int = 12
    object_episodes: int = 36
    steps: int = 400
    val_demos: int = Cell.val_demos
    multi_table_episodes: int = 20
    tables: int = 2


def spatial_cells(config: StudyConfig = StudyConfig()) -> list[Cell]:
    """One cell per (model, axis, training poses, subset seed); the fewest poses first within a
    model (the points where the models differ most)."""
    return [Cell((task,), (task,), model, n * config.demos_per_pose, steps=config.steps,
                 episodes=config.spatial_episodes, val_demos=config.val_demos)
            for model in config.models for axis in AXES for s in config.pose_subset_seeds
            for n in sorted(POSE_POINTS) for task in [f"{SPATIAL}-{axis}-n{n}-s{s}"]]


def object_cells(config: StudyConfig = StudyConfig()) -> list[Cell]:
    """One cell per (model, training objects, subset seed), the fewest objects first."""
    return [Cell((task,), (task,), model, n * config.demos_per_object, steps=config.steps,
                 episodes=config.object_episodes, val_demos=config.val_demos)
            for model in config.models for s in config.object_subset_seeds for n in sorted(N_TRAIN_POINTS)
            for task in [f"{OBJECTS}-n{n}-s{s}"]]


def multi_table_cell() -> Cell:
    """The single-table model the multi-table study runs on two tables: Table I's GEM cell on
    pick-object-part-in-box at 10 demos (shared with Table I, so measured once)."""
    train, evals = task_variants()[MULTI_TABLE_TASK]
    return Cell((train,), evals, "gem", 10)


def study_cells(study: str, config: StudyConfig = StudyConfig()) -> list[Cell]:
    if study == "spatial":
        return spatial_cells(config)
    if study == "objects":
        return object_cells(config)
    if study == "multi-table":
        return [multi_table_cell()]
    raise InputError(f"unknown study {study!r}; valid: {', '.join(STUDIES)}")


def _records_of(records: dict[str, dict], cells: list[Cell] | None, testbed: str) -> list[tuple[Cell, dict]]:
    """(cell, record) for the ``cells`` with a record (``cells.record_of``: these settings, or the same
    with an earlier CLIP); cells None: every record of ``testbed`` (a study run at other budgets, e.g. a
    notebook's)."""
    if cells is None:
        cells = [Cell(**{**r["cell"], "train_tasks": tuple(r["cell"]["train_tasks"]),
                         "eval_tasks": tuple(r["cell"]["eval_tasks"])})
                 for r in records.values() if r["cell"]["train_tasks"][0].startswith(testbed + "-")]
    return [(c, r) for c in cells if (r := record_of(records, c)) is not None]


def _mean(rewards: list[float]) -> float | None:
    return 100.0 * float(np.mean(rewards)) if rewards else None


def _add_cost(row: dict, record: dict) -> None:
    """Add a record's CPU seconds, torch threads, load averages and CLIP backend to a curve row."""
    row["cpu_s"] = row.get("cpu_s", 0.0) + cell_cpu_s(record)
    m = record["machine"]
    row["threads"] = sorted(set(row.get("threads", [])) | {m["torch_threads"]})
    row["load"] = sorted(set(row.get("load", [])) | {m["load_average_start"], m["load_average_end"]})
    row["clip"] = sorted(set(row.get("clip", [])) | {record["cell"]["backend"]})


def spatial_curve(records: dict[str, dict], config: StudyConfig | None = StudyConfig()) -> list[dict]:
    """One row per (model, axis, training poses) with a record: the score on the test episodes of
    seen poses and of unseen poses (None where there are none), pooled over subset seeds, with the
    cells' CPU seconds, torch threads, load averages and CLIP backends (``cpu_s``, ``threads``, ``load``,
    ``clip``).
    config: the study's cells to read (None: every spatial-mug-in-box record)."""
    rows: dict[tuple, dict] = {}
    for cell, record in _records_of(records, None if config is None else spatial_cells(config), SPATIAL):
        variant = cell.train_tasks[0][len(SPATIAL) + 1:]
        axis, n = variant.split("-")[0], int(variant.split("-")[1][1:])
        row = rows.setdefault((cell.model, axis, n), {"model": cell.model, "axis": axis, "poses": n,
                                                      "seen": [], "unseen": [], "cells": 0})
        row["cells"] += 1
        _add_cost(row, record)
        seen = set(seen_poses(variant))
        for ep in record["episodes"]:
            row["seen" if pose_index(variant, ep["seed"], "test") in seen else "unseen"].append(ep["reward"])
    return [{**r, "episodes": (len(r["seen"]), len(r["unseen"])), "seen": _mean(r["seen"]),
             "unseen": _mean(r["unseen"])} for r in rows.values()]


def object_curve(records: dict[str, dict], config: StudyConfig | None = StudyConfig()) -> list[dict]:
    """One row per (model, training objects) with a record: the score on its test objects, with
    ``cpu_s``, ``threads``, ``load`` and ``clip`` as ``spatial_curve``.
    config: the study's cells to read (None: every novel-object-in-box record)."""
    rows: dict[tuple, dict] = {}
    for cell, record in _records_of(records, None if config is None else object_cells(config), OBJECTS):
        n = int(cell.train_tasks[0][len(OBJECTS) + 1:].split("-")[0][1:])
        row = rows.setdefault((cell.model, n), {"model": cell.model, "objects": n, "rewards": [], "cells": 0})
        row["cells"] += 1
        _add_cost(row, record)
        row["rewards"] += [ep["reward"] for ep in record["episodes"]]
    return [{**{k: v for k, v in r.items() if k != "rewards"}, "episodes": len(r["rewards"]),
             "score": _mean(r["rewards"])} for r in rows.values()]


__all__ = ["STUDIES", "StudyConfig", "multi_table_cell", "object_cells", "object_curve", "spatial_cells",
           "spatial_curve", "study_cells"]
