"""Choose the place crop on val seeds (README "Protocol": settings by val, figures on test).

    python benchmarks/choose_place_crop.py [--crops 11 21] [--tasks towers-of-hanoi-seq ...]
                                           [--steps 400] [--episodes 10] [--workers 1]

One val cell per task and crop (``experiments.cells.Cell`` with ``place_crop``: GEM, 10 demos,
``--steps`` steps without checkpoint selection, a screening budget), scored on the first
``--episodes`` val seeds of each variant. Prints one row per cell and, per crop, the mean over the
tasks; ``PlaceConfig.crop_size`` is set by hand to the crop the val rows favour.

Why the crop: the place kernel is the picked object as the place module sees it. A Hanoi ring of
radius 3-4 cm grasped on its rim has its hole 2-4 cm from the pick, at the edge of an 11-cell
kernel (22 px, 6.9 cm wide, its soft disk fading to the rim); GEM trained with it put the grasped
point, not the hole, over the rod. The tasks default to those whose objects outgrow 7 cm (rings,
boxes, kit shapes) and put-block-in-bowl as the control. Records: RESULTS/cells/*.json (default
results/place_crop).

The rows behind the README's table ("What differs from the CLIPort benchmark", place crop) are in
``choose_place_crop.jsonl`` beside this file: measured with the same training and evaluation calls
from a session driver, including Hanoi with the benchmark's oracle (demos collected before the
round-object rule), which this script cannot reproduce.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
import torch

from gem_lite.experiments.cells import Cell, task_variants
from gem_lite.experiments.pool import run_local

TASKS = ("towers-of-hanoi-seq", "packing-boxes-pairs", "assembling-kits-seq", "put-block-in-bowl")


def crop_cells(tasks: list[str], crops: list[int], steps: int, episodes: int) -> list[Cell]:
    variants = task_variants()
    return [Cell((variants[t][0],), variants[t][1], "gem", 10, steps=steps, select_every=0, episodes=episodes,
                 split="val", place_crop=k) for t in tasks for k in crops]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--crops", type=int, nargs="+", default=[11, 21])
    ap.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(task_variants()))
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--episodes", type=int, default=10, help="val episodes per variant")
    ap.add_argument("--workers", type=int, default=1, help="evaluation processes")
    ap.add_argument("--results", type=Path, default=Path("results/place_crop"))
    ap.add_argument("--data", type=Path, default=Path("data"))
    ap.add_argument("--work", type=Path, default=Path("runs/benchmark"))
    args = ap.parse_args()
    print(f"torch threads {torch.get_num_threads()}, eval workers {args.workers}, "
          f"load average {os.getloadavg()[0]:.2f}")
    cells = crop_cells(args.tasks, args.crops, args.steps, args.episodes)
    records = run_local(cells, args.results, args.data, workers=args.workers, work_dir=args.work, progress=True)
    print(f"\nGEM, 10 demos, {args.steps} steps, no selection; {args.episodes} val episodes per variant\n")
    print("| task | crop | val scores (seen / unseen) | train CPU-s | eval CPU-s | load start / end |")
    print("|---|---|---|---|---|---|")
    means: dict[int, list[float]] = {k: [] for k in args.crops}
    for cell, r in zip(cells, records):
        scores = [r["scores"][t] for t in cell.eval_tasks]
        means[cell.place_crop].append(float(np.mean(scores)))
        print(f"| {cell.train_tasks[0]} | {cell.place_crop} | {' / '.join(f'{s:.1f}' for s in scores)} | "
              f"{r['train']['cpu_s']:.0f} | {r['eval']['cpu_s']:.0f} | "
              f"{r['machine']['load_average_start']} / {r['machine']['load_average_end']} |")
    print("\nmean over the tasks: " + ", ".join(f"crop {k}: {np.mean(v):.1f}" for k, v in means.items()))


if __name__ == "__main__":
    main()
