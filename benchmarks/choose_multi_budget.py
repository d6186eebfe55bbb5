"""Choose GEM-multi's step budget on val seeds (README "Protocol": settings by val, figures on test).

    python benchmarks/choose_multi_budget.py [--steps 800 7200] [--episodes 10] [--workers 2]

One val cell per budget (``experiments.cells.multi_cell``: one GEM on the 10 demos of every task,
checkpoint selection on 10 val episodes per task at every quarter of the budget), its kept
checkpoint scored on the first ``--episodes`` val seeds of every variant. The candidates: one
single-task cell's 800 steps in all (the budget Table I was first measured with), and a single-task
cell's steps for each of the 9 tasks (9 x 800 = 7200), so every task's examples get the gradient
steps of its own GEM cell. Prints one row per budget and the budget with the best mean; Table I's
``multi_cell`` default is set to it by hand (its docstring has the figures: 800 kept).

A val cell shares its checkpoint with the test cell of the same training settings
(``Cell.train_name``), so a budget already trained for Table I is not trained again. Records:
RESULTS/cells/*.json (default results/recipe).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

import torch

from gem_lite.experiments.cells import multi_cell
from gem_lite.experiments.pool import run_local


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, nargs="+", default=[800, 7200], help="budgets, steps in all")
    ap.add_argument("--episodes", type=int, default=10, help="val episodes per variant")
    ap.add_argument("--workers", type=int, default=1, help="selection and evaluation processes")
    ap.add_argument("--results", type=Path, default=Path("results/recipe"))
    ap.add_argument("--data", type=Path, default=Path("data"))
    ap.add_argument("--work", type=Path, default=Path("runs/benchmark"))
    args = ap.parse_args()
    print(f"torch threads {torch.get_num_threads()}, workers {args.workers}, load average {os.getloadavg()[0]:.2f}")
    cells = [multi_cell(10, steps, split="val", episodes=args.episodes) for steps in args.steps]
    records = run_local(cells, args.results, args.data, workers=args.workers, work_dir=args.work, progress=True)
    print(f"\nGEM-multi, 10 demos of each of {len(cells[0].train_tasks)} tasks; {args.episodes} val episodes "
          f"per variant ({len(cells[0].eval_tasks)} variants)\n")
    print("| steps | val mean | kept step (val curve) | train wall (CPU) min | load start / end |")
    print("|---|---|---|---|---|")
    means = {}
    for cell, r in zip(cells, records):
        means[cell.steps] = sum(r["scores"].values()) / len(r["scores"])
        sel = r["train"]["selection"]
        curve = " ".join(f"{p['score']:.1f}" for p in sel["curve"])
        print(f"| {cell.steps} | {means[cell.steps]:.1f} | {sel['best_step']} ({curve}) | "
              f"{r['train']['wall_s'] / 60:.1f} ({r['train']['cpu_s'] / 60:.1f}) | "
              f"{r['machine']['load_average_start']} / {r['machine']['load_average_end']} |")
    print(f"\nbest on val: {max(means, key=means.get)} steps")


if __name__ == "__main__":
    main()
