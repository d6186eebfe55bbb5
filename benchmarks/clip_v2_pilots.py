"""Short pilot trainings of tiny-sim v1 vs the v2 recipe's changes, one change at a time.

    python benchmarks/clip_v2_pilots.py [--steps 300] [--n-scenes 200] [--val-scenes 30] [--only P0 P1 ...]

Every pilot trains ``--steps`` steps (batch 128, 40 warm-up steps, cosine) on the same rendered
training scenes (seed 0; the balanced pilots on scenes drawn with ``SceneConfig(balance=0.5)``) and
is scored on the same held-out val scenes (seed 1, scene indices from ``EVAL_SCENE_OFFSET``, every
kind equally often: ``balance=1``) with ``train.evaluate``: 313-way caption accuracy, the kind right
(colour ignored), the kind right among a task's kinds, and per kind. One torch thread. Writes
one JSON record per pilot to ``--out`` (default benchmarks/clip_v2_pilots.jsonl), with CPU
seconds, wall seconds and the load average, so the numbers can be compared honestly.
"""
from __future__ import annotations

import argparse
import json
import os
import pickle
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from gem_lite.clip import tiny_clip
from gem_lite.clip.backends import BACKENDS, ClipBackend
from gem_lite.clip.pretrain.data import OBJECT_KINDS, BatchConfig, CropConfig, SceneConfig, vocabulary
from gem_lite.clip.pretrain.scenes import render_pool
from gem_lite.clip.pretrain.train import EVAL_SCENE_OFFSET, EXTRACTOR_CROPS, PretrainConfig, evaluate, train
from gem_lite.sim.shapes import SHAPE_NAMES

BALANCED = SceneConfig(balance=0.5)
V2_BATCH = BatchConfig(balance=0.5, p_lookalike=0.3, n_captions=2)


def pilots(steps: int) -> dict[str, PretrainConfig]:
    """P0 (v1) then one change at a time towards the v2 recipe (``train.V2``)."""
    base = PretrainConfig(steps=steps, warmup=40)
    p1 = replace(base, model="tiny-sim-v2")
    p2 = replace(p1, scenes=BALANCED, batch=BatchConfig(balance=0.5))
    p3 = replace(p2, batch=V2_BATCH)
    p4 = replace(p3, crops=CropConfig(rotate=True, brightness=0.1))
    return {"P0 v1 recipe (32 px)": base, "P1 48 px": p1, "P2 48 px + balanced kinds": p2,
            "P3 P2 + lookalikes 0.3 + 2 captions": p3, "P4 P3 + any-angle turns + lighting 0.1 (v2)": p4,
            "P5 v1 recipe (32 px) + P4's data changes": replace(p4, model="tiny-sim"),
            "P7 P4 with a ResNet tower (48 px, width 24; v3)": replace(p4, model="tiny-sim-v3")}


def cached_pool(n: int, seed: int, scenes: SceneConfig, first: int, cache: Path):
    path = cache / f"pool_{n}_{seed}_{scenes.balance}_{first}.pkl"
    if path.exists():
        return pickle.loads(path.read_bytes())
    pool = render_pool(n, seed, scenes, progress=False, first_scene=first)
    path.write_bytes(pickle.dumps(pool))
    return pool


def summary(m: dict) -> dict:
    """The headline numbers of one ``evaluate`` result (fractions)."""
    def mean(names):
        vals = [m[f"kind/{n}"] for n in names if m.get(f"n_kind/{n}", 0)]
        return float(np.mean(vals)) if vals else float("nan")

    holes = [k.name for k in OBJECT_KINDS if k.name.endswith(" hole")]
    letters = [n for n in SHAPE_NAMES if n.startswith("letter")]
    out = {k: m[k] for k in ("n", "all", "kind_only", "colour_only", "label_in_kind", "block_bowl")}
    out.update({k: v for k, v in m.items() if k.startswith("kind_in_task/")})
    out.update({f"kind/{n}": m[f"kind/{n}"] for n in ("block", "bowl", "ring", "square", "box", "pile", "rope",
                                                       "stand tile", "hanoi side", "mug", "mug handle")})
    out["kind/mean of 20 holes"] = mean(holes)
    out["kind/mean of 18 shapes"] = mean([n for n in SHAPE_NAMES if n not in ("ring", "square")])
    out["kind/mean of 8 letters"] = mean(letters)
    return out


TABLE_KEYS = (("all", "all 313"), ("kind_only", "kind"), ("colour_only", "colour"),
              ("kind_in_task/towers-of-hanoi-seq", "kind in hanoi"), ("kind_in_task/assembling-kits-seq", "kind in kits"),
              ("kind_in_task/packing-shapes", "kind in packing-shapes"), ("kind_in_task/separating-piles", "kind in piles"),
              ("kind_in_task/align-rope", "kind in rope"), ("kind/ring", "ring"), ("kind/pile", "pile"),
              ("kind/rope", "rope"), ("kind/square", "square"), ("kind/block", "block"),
              ("kind/mean of 20 holes", "holes (mean)"), ("kind/mean of 8 letters", "letters (mean)"))


def table(records: list[dict], crops: str = "mixed") -> str:
    """Markdown table of pilot records (``crops``: "mixed" training-like or "extractor" crops)."""
    head = "| pilot | loss | CPU-s | " + " | ".join(t for _, t in TABLE_KEYS) + " |"
    rows = [head, "|" + "---|" * (3 + len(TABLE_KEYS))]
    for r in records:
        m = r[crops]
        cells = " | ".join("n/a" if m[k] != m[k] else f"{100 * m[k]:.1f}" for k, _ in TABLE_KEYS)
        rows.append(f"| {r['pilot']} | {r['final_loss']:.2f} | {r['train_cpu_s']:.0f} | {cells} |")
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--n-scenes", type=int, default=200)
    ap.add_argument("--val-scenes", type=int, default=30)
    ap.add_argument("--only", nargs="+", default=None, help="pilot ids to run (P0 ... P5)")
    ap.add_argument("--cache", default="/tmp/clip2_cache", help="rendered pools are pickled here")
    ap.add_argument("--out", default="benchmarks/clip_v2_pilots.jsonl")
    ap.add_argument("--save", default=None, help="folder for each pilot's checkpoint (P0.pt, ...), e.g. for "
                                                 "bench_relevancy.py --checkpoint")
    ap.add_argument("--table", action="store_true", help="print the markdown tables of --out's records and stop")
    args = ap.parse_args()
    if args.table:
        records = [json.loads(line) for line in Path(args.out).read_text().splitlines() if line.strip()]
        records.sort(key=lambda r: r["pilot"])
        for crops in ("mixed", "extractor"):
            print(f"\n{crops} crops (% of val crops)\n\n{table(records, crops)}")
        return
    torch.set_num_threads(1)
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    val = cached_pool(args.val_scenes, 1, SceneConfig(balance=1.0), EVAL_SCENE_OFFSET, cache)
    for name, cfg in pilots(args.steps).items():
        if args.only and name.split()[0] not in args.only:
            continue
        cfg = replace(cfg, n_scenes=args.n_scenes)
        pool = cached_pool(cfg.n_scenes, cfg.seed, cfg.scenes, 0, cache)
        model = tiny_clip.create(cfg.seed, cfg.table_seed, cfg.model)
        cpu, wall, load0 = time.process_time(), time.perf_counter(), os.getloadavg()
        log = train(model, pool, cfg, progress=False)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
        backend = ClipBackend(cfg.model, model, tiny_clip.tokenizer(cfg.model), BACKENDS[cfg.model])
        if args.save:
            tiny_clip.save(Path(args.save) / f"{name.split()[0]}.pt", model, vocabulary=vocabulary(),
                           table_seed=cfg.table_seed, meta={"config": cfg.to_dict(), "pilot": name}, name=cfg.model)
        record = {"pilot": name, "config": cfg.to_dict(), "final_loss": log["final_loss"], "train_cpu_s": cpu,
                  "train_wall_s": wall, "threads": 1, "load_avg_start": load0, "load_avg_end": os.getloadavg(),
                  "val_scenes": args.val_scenes, "val_contexts": len(val), "train_contexts": len(pool),
                  "mixed": summary(evaluate(backend, val, 1)),
                  "extractor": summary(evaluate(backend, val, 1, EXTRACTOR_CROPS)),
                  "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        with open(args.out, "a") as f:
            f.write(json.dumps(record) + "\n")
        m = record["mixed"]
        print(f"{name}: loss {log['final_loss']:.3f}, {cpu:.0f} CPU-s / {wall:.0f} s wall; val all {m['all']:.1%} "
              f"kind {m['kind_only']:.1%} colour {m['colour_only']:.1%} ring {m['kind/ring']:.1%} "
              f"holes {m['kind/mean of 20 holes']:.1%} letters {m['kind/mean of 8 letters']:.1%} "
              f"pile {m['kind/pile']:.1%} rope {m['kind/rope']:.1%}", flush=True)


if __name__ == "__main__":
    main()
