"""Sample efficiency on put-block-in-bowl (paper Table I): GEM vs Transporter-Lan vs CLIPort-style.

Each model is trained on the first N seen-colours train demonstrations (N in --demos) with the
same step budget, batch, learning rate and seed, then evaluated on the same test seeds with seen
and with unseen colours. (The benchmark's seen and unseen variants share their train
distribution: both train on TRAIN_COLORS, so one model per N serves both test sets, as in CLIPort.)

Writes OUT/results.json (resumable: finished runs are skipped, checkpoints resume; use a new --out
for a smaller step budget) and prints a
markdown table next to the paper's numbers (Table I has 10, 20 and 100 demos; 1 and 5 are ours).

    OPENBLAS_NUM_THREADS=1 python benchmarks/sample_efficiency.py [--demos 1 5 10] [--episodes 50]
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import torch

from gem_lite.io import atomic_write_json
from gem_lite.sim.colors import UNSEEN_MEANING
from gem_lite.sim.rollout import collect
from gem_lite.training.policies import POLICIES
from gem_lite.training.run import TrainSpec, evaluate_checkpoint, train
from gem_lite.training.trainer import TrainConfig

TASK = "put-block-in-bowl"
VARIANTS = ("seen-colors", "unseen-colors")
PAPER_10_DEMOS = {"gem": (94.0, 87.7), "transporter-lan": (42.7, 12.0), "cliport": (37.2, 50.8)}  # Table I
NAMES = {"gem": "GEM", "transporter-lan": "Transporter-Lan", "cliport": "CLIPort-style"}


def run_one(model: str, n_demos: int, args, data: Path, results: dict) -> dict:
    key = f"{model}-{n_demos}"
    done = results.get(key)
    if done and done["steps"] == args.steps and done["episodes"] == args.episodes:
        return done
    ckpt = args.out / f"{key}.ckpt"
    t0, c0 = time.perf_counter(), time.process_time()
    trainer = train(TrainSpec((f"{TASK}-seen-colors",), n_demos, model, n_val=args.val_demos), data, ckpt,
                    TrainConfig(steps=args.steps, batch_size=args.batch_size, lr=args.lr, seed=args.seed))
    entry = {"train_s": time.perf_counter() - t0, "train_cpu_s": time.process_time() - c0, "steps": trainer.step,
             "episodes": args.episodes, "final_loss": trainer.history[-1]["loss"], "scores": {}, "eval_s": {}}
    for variant in VARIANTS:
        t0 = time.perf_counter()
        result = evaluate_checkpoint(ckpt, f"{TASK}-{variant}", "test", args.episodes)
        entry["scores"][variant], entry["eval_s"][variant] = result.score, time.perf_counter() - t0
        print(f"{NAMES[model]} {n_demos} demos, {variant}: {result.score:.1f}")
    results[key] = entry
    atomic_write_json(args.out / "results.json", results)
    return entry


def table(results: dict, demos: list[int], models: list[str]) -> str:
    """Markdown: one row per (model, demos). Train time is wall (CPU seconds of this process in brackets:
    the figure that does not grow when other jobs share the machine)."""
    lines = ["put-block-in-bowl, score = 100 x mean reward over the test episodes of each variant; "
             "paper = Table I (10 demos)", "", UNSEEN_MEANING,
             "", "| model | demos | episodes | seen | unseen | paper seen | paper unseen | train time (CPU) | "
             "eval time (both) |", "|---|---|---|---|---|---|---|---|---|"]
    for model in models:
        for n in demos:
            e = results.get(f"{model}-{n}")
            if e is None:
                continue
            paper = PAPER_10_DEMOS[model] if n == 10 else ("-", "-")
            s = e["scores"]
            lines.append(f"| {NAMES[model]} | {n} | {e['episodes']} | {s['seen-colors']:.1f} | {s['unseen-colors']:.1f} | "
                         f"{paper[0]} | {paper[1]} | {e['train_s'] / 60:.1f} min ({e['train_cpu_s'] / 60:.1f}) | "
                         f"{sum(e['eval_s'].values()) / 60:.1f} min |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=int, nargs="+", default=[1, 5, 10])
    parser.add_argument("--models", nargs="+", default=list(POLICIES), choices=POLICIES)
    parser.add_argument("--episodes", type=int, default=50, help="test episodes per variant")
    parser.add_argument("--steps", type=int, default=TrainConfig.steps)
    parser.add_argument("--batch-size", type=int, default=TrainConfig.batch_size)
    parser.add_argument("--lr", type=float, default=TrainConfig.lr)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--val-demos", type=int, default=4)
    parser.add_argument("--out", type=Path, default=Path("runs/sample_efficiency"))
    parser.add_argument("--report", action="store_true", help="only print the table of the stored results")
    args = parser.parse_args()
    results_file = args.out / "results.json"
    if args.report:
        print(table(json.loads(results_file.read_text()), args.demos, args.models))
        return

    args.out.mkdir(parents=True, exist_ok=True)
    data = args.out / "data"
    collect(f"{TASK}-seen-colors", "train", max(args.demos), data)
    results = json.loads(results_file.read_text()) if results_file.exists() else {}
    print(f"torch threads {torch.get_num_threads()}, load average {os.getloadavg()[0]:.1f}")
    for n in args.demos:
        for model in args.models:
            run_one(model, n, args, data, results)
    print(table(results, args.demos, args.models))
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
