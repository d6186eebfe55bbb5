"""Sample efficiency on put-block-in-bowl (paper Table I): GEM vs Transporter-Lan vs CLIPort-style.

    python benchmarks/sample_efficiency.py [--demos 1 5 10] [--workers 2] [--report]

Each model is trained on the first N seen-colours train demonstrations (N in --demos) with the
same step budget, batch, learning rate, val checkpoint selection and seed, then evaluated on the
same test seeds with seen and with unseen colours: 50 per variant at 10 demos, 20 at 1 and 5.
(The seen and unseen variants share their train distribution: both train on the seen colours, so
one model per N serves both test sets, as in CLIPort.)

Every (model, N) is one benchmark cell (``experiments.cells.sample_efficiency_cells``; run, skipped
when done and resumed by ``experiments.runner.run_cell``): the 10-demo cells are Table I's own, so
``gem-lite benchmark --report`` shows them too. Prints a markdown table next to the paper's numbers
(Table I has 10, 20 and 100 demos; 1 and 5 are ours).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

import torch

from gem_lite.experiments.cells import MODEL_NAMES, Cell, sample_efficiency_cells
from gem_lite.experiments.paper import TABLE_I
from gem_lite.experiments.pool import run_local
from gem_lite.sim.colors import UNSEEN_MEANING
from gem_lite.training.policies import POLICIES


def table(pairs: list[tuple[Cell, dict]]) -> str:
    """Markdown: one row per cell. Times: wall minutes (CPU minutes of the cell's process in brackets:
    the figure that does not grow when other jobs share the machine) and the load average at the
    start and end. "shared checkpoint": the model was trained by a val cell of the same training
    settings (``Cell.train_name``; its own record has the training time)."""
    lines = ["put-block-in-bowl, score = 100 x mean reward over the test episodes of each variant; "
             "paper = Table I (10 demos)", "", UNSEEN_MEANING, "",
             "| model | demos | episodes | seen | unseen | paper seen | paper unseen | kept step | "
             "train wall (CPU) min | eval wall (CPU) min | threads / workers | load |", "|---" * 12 + "|"]
    for cell, r in pairs:
        seen, unseen = cell.eval_tasks
        paper = [TABLE_I[(v, cell.model)][0] if cell.demos == 10 else "-" for v in (seen, unseen)]
        m, tr, ev = r["machine"], r["train"], r["eval"]
        trained = "shared checkpoint" if tr["resumed"] else f"{tr['wall_s'] / 60:.1f} ({tr['cpu_s'] / 60:.1f})"
        lines.append(
            f"| {MODEL_NAMES[cell.model]} | {cell.demos} | {cell.episodes} | {r['scores'][seen]:.1f} | "
            f"{r['scores'][unseen]:.1f} | {paper[0]} | {paper[1]} | {tr['selection']['best_step']} | "
            f"{trained} | {ev['wall_s'] / 60:.1f} ({ev['cpu_s'] / 60:.1f}) | "
            f"{m['torch_threads']} / {m['eval_workers']} | {m['load_average_start']} - {m['load_average_end']} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demos", type=int, nargs="+", default=[1, 5, 10])
    ap.add_argument("--models", nargs="+", default=list(POLICIES), choices=POLICIES)
    ap.add_argument("--workers", type=int, default=1, help="evaluation processes per cell")
    ap.add_argument("--results", type=Path, default=Path("results"))
    ap.add_argument("--data", type=Path, default=Path("data"))
    ap.add_argument("--work", type=Path, default=Path("runs/benchmark"))
    ap.add_argument("--report", action="store_true", help="only print the table of the cells already measured")
    args = ap.parse_args()
    todo = sample_efficiency_cells(tuple(args.models), tuple(args.demos))
    if args.report:
        from gem_lite.experiments.runner import finished_record
        pairs = [(c, r) for c in todo if (r := finished_record(args.results, c)) is not None]
    else:
        print(f"torch threads {torch.get_num_threads()}, eval workers {args.workers}, "
              f"load average {os.getloadavg()[0]:.2f}")
        pairs = list(zip(todo, run_local(todo, args.results, args.data, workers=args.workers, work_dir=args.work,
                                         progress=True)))
    print(table(pairs))


if __name__ == "__main__":
    main()
