"""``gem-lite quickstart``: the kit's main job on embedded defaults (bundled tiny-sim-v3 CLIP, no
network, CPU).

    [1/4] collect 10 oracle demonstrations of put-block-in-bowl (seen colours, train seeds)
    [2/4] train GEM on them (relevancy maps, SE(2) augmentation, Adam; validation on val seeds)
    [3/4] evaluate it on test seeds with seen and with unseen colours (paper numbers alongside)
    [4/4] write an HTML replay of the first unseen-colours evaluation episode

Each stage prints its wall time; everything lands in ``out`` (data/, gem.ckpt, eval JSONs,
replay.html, summary.json). Rerunning resumes: stored demos and a finished checkpoint are reused.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from .io import atomic_write_json
from .perception.action import Action
from .sim.colors import UNSEEN_MEANING
from .sim.rollout import collect
from .training.run import TrainSpec, evaluate_checkpoint, train
from .training.trainer import TrainConfig
from .viz.replay import replay_html

TASK = "put-block-in-bowl"


@dataclass(frozen=True)
class QuickstartConfig:
    """n_demos: training demonstrations. steps: optimiser steps (the learning rate decays to 0 over
    them; 600 keeps the whole job within 15 minutes on 2 cores, the benchmark trains 800).
    n_eval: test episodes per variant."""

    n_demos: int = 10
    steps: int = 600
    n_eval: int = 20


def quickstart(out: Path, config: QuickstartConfig = QuickstartConfig(), progress: bool = True) -> dict:
    """Run the main job into ``out``; returns the summary (also written to summary.json)."""
    out, c = Path(out), config
    summary: dict = {"config": vars(c).copy()}
    clock = time.perf_counter()

    def stage(name: str) -> float:
        nonlocal clock
        now = time.perf_counter()
        summary[f"{name}_s"], clock = now - clock, now
        return summary[f"{name}_s"]

    train_task = f"{TASK}-seen-colors"
    collect(train_task, "train", c.n_demos, out / "data", progress=progress)
    print(f"[1/4] {c.n_demos} demonstrations of {train_task} in {out / 'data'} ({stage('collect'):.0f} s)")

    ckpt = out / "gem.ckpt"
    trainer = train(TrainSpec((train_task,), c.n_demos), out / "data", ckpt, TrainConfig(steps=c.steps),
                    progress=progress)
    val = [h["val_loss"] for h in trainer.history if "val_loss" in h]
    summary["final_val_loss"] = val[-1] if val else None
    val_text = f", val loss {val[-1]:.2f}" if val else ""
    print(f"[2/4] GEM trained for {trainer.step} steps{val_text}: {ckpt} ({stage('train'):.0f} s)")

    rows, results = [], {}
    for variant in ("seen-colors", "unseen-colors"):
        task, t0 = f"{TASK}-{variant}", time.perf_counter()
        results[variant] = evaluate_checkpoint(ckpt, task, "test", c.n_eval, progress=progress)
        atomic_write_json(out / f"eval_{variant}.json", {"task": task, "score": results[variant].score,
                                                          "episodes": results[variant].records})
        rows.append((variant, results[variant].score, 100 * results[variant].success_rate, time.perf_counter() - t0))
    summary["gem"] = {v: s for v, s, _, _ in rows}
    stage("evaluate")
    print(f"[3/4] GEM ({c.n_demos} demos) on {c.n_eval} test seeds per variant:")
    print("| variant | score | success | paper (GEM, 10 demos) | wall time |\n|---|---|---|---|---|")
    for (variant, score, success, seconds), paper in zip(rows, ("94.0", "87.7")):
        print(f"| {variant} | {score:.1f} | {success:.0f}% | {paper} | {seconds:.0f} s |")
    print(UNSEEN_MEANING)

    first = results["unseen-colors"].records[0]
    html = out / "replay.html"
    replay_html(f"{TASK}-unseen-colors", first["seed"], "test", [Action.from_dict(a) for a in first["actions"]],
                html)
    print(f"[4/4] replay of unseen-colours test seed {first['seed']} (reward {first['total_reward']:.2f}): "
          f"{html} ({stage('replay'):.0f} s)")
    atomic_write_json(out / "summary.json", summary)
    return summary
