"""Choose GEM's learning rate on val seeds (README "Protocol": settings by val, figures on test).

    python benchmarks/choose_recipe.py [--lrs 0.001 0.002 0.004] [--episodes 20] [--workers 2]

One benchmark cell per learning rate (``experiments.cells.Cell``: put-block-in-bowl, GEM, 10
demos, the 800-step budget, checkpoint selection on 10 val episodes every 200 steps), each scored
on the first ``--episodes`` val seeds of the seen and of the unseen variant. Prints one row per
rate and the rate with the best mean of the two; ``TrainConfig.lr`` is set to it by hand. The
step budget is not chosen here: it is the cost limit (README "Goals": a 10-demo model in <= 10
minutes on 2 cores), and the val curve in each record shows where within it the kept checkpoint lies.

A val cell shares its checkpoint with the test cell of the same training settings
(``Cell.train_name``), so the chosen rate's Table I cell evaluates the model chosen here without
training it again. Records: RESULTS/cells/*.json (default results/recipe).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

import torch

from gem_lite.experiments.cells import BOWL, Cell, task_variants
from gem_lite.experiments.pool import run_local


def recipe_cells(lrs: list[float], episodes: int) -> list[Cell]:
    train, evals = task_variants()[BOWL]
    return [Cell((train,), evals, "gem", 10, lr=lr, episodes=episodes, split="val") for lr in lrs]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lrs", type=float, nargs="+", default=[1e-3, 2e-3, 4e-3])
    ap.add_argument("--episodes", type=int, default=20, help="val episodes per variant")
    ap.add_argument("--workers", type=int, default=1, help="evaluation processes")
    ap.add_argument("--results", type=Path, default=Path("results/recipe"))
    ap.add_argument("--data", type=Path, default=Path("data"))
    ap.add_argument("--work", type=Path, default=Path("runs/benchmark"))
    args = ap.parse_args()
    print(f"torch threads {torch.get_num_threads()}, eval workers {args.workers}, load average {os.getloadavg()[0]:.2f}")
    cells = recipe_cells(args.lrs, args.episodes)
    records = run_local(cells, args.results, args.data, workers=args.workers, work_dir=args.work, progress=True)
    print(f"\nGEM, put-block-in-bowl, 10 demos, {cells[0].steps} steps; {args.episodes} val episodes per variant\n")
    print("| lr | val seen | val unseen | mean | kept step (val curve) | train wall (CPU) min | load start / end |")
    print("|---|---|---|---|---|---|---|")
    means = {}
    for cell, r in zip(cells, records):
        seen, unseen = (r["scores"][t] for t in cell.eval_tasks)
        means[cell.lr] = (seen + unseen) / 2
        sel = r["train"]["selection"]
        curve = " ".join(f"{p['score']:.0f}" for p in sel["curve"])
        print(f"| {cell.lr:g} | {seen:.1f} | {unseen:.1f} | {means[cell.lr]:.1f} | {sel['best_step']} ({curve}) | "
              f"{r['train']['wall_s'] / 60:.1f} ({r['train']['cpu_s'] / 60:.1f}) | "
              f"{r['machine']['load_average_start']} / {r['machine']['load_average_end']} |")
    print(f"\nbest on val: lr {max(means, key=means.get):g}")


if __name__ == "__main__":
    main()
