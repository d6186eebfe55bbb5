"""Relevancy benchmark (paper Sec. III-A): caption accuracy, argmax-on-target rates, time per observation.

    python benchmarks/bench_relevancy.py [--scenes 30] [--demos 20] [--split val] [--tasks T ...]
                                         [--compare "no smoothing,views p=24 s=16"] [--no-vit]
                                         [--backend tiny-sim --checkpoint PATH]

Prints, with the bundled default CLIP (or --backend / --checkpoint):
1. held-out caption accuracy (``clip.pretrain.train.evaluate``);
2. for every task (--tasks; default one variant of each registered task, plus put-block-in-bowl
   with unseen colours), on the first N seeds of --split (val by default: settings are chosen on
   val seeds; run --split test to report, never to tune), the fraction of scenes whose map argmax lies
   on a body the phrase names (pick: the first goal's objects, place: its target bodies;
   ``relevancy.metrics.argmax_on_target``) for single-view textual, multi-view textual, single-view fused
   and multi-view fused (textual + visual, crop database from that task's oracle demos on train seeds);
3. where the default multi-view fused map's misses land (``relevancy.metrics.miss_site``): on
   another named body (a mix-up of colour or kind), on an unnamed one (empty table) or unseen, and
   the median distance to the target;
4. the time of ``RelevancyExtractor.maps`` on a fresh observation (three views + top-down, two
   phrases, cache empty), median over scenes, and once with random-init ViT-B-32 (real-CLIP CPU cost);
5. with --compare: the same rates and times for other settings (``VARIANTS``: patch sizes,
   strides, P^-1, view merges, smoothing sigma, w, tau; "A+B" combines two; "all" runs every one).
Single torch thread (the 2-core machine is shared); the load average is printed with the times.

What "seen" and "unseen" mean here: tiny-sim was pretrained on the kit's own renders with all 11
colours (``gem-lite clip-pretrain``), so an unseen colour is unseen only in the demonstrations
(the crop database), as in the paper, whose CLIP saw every colour on the internet.
"""
from __future__ import annotations

import argparse
import os
import time
import warnings
from collections import Counter
from dataclasses import replace

import numpy as np
import torch

from gem_lite.clip.backends import BACKENDS, DEFAULT_BACKEND, load_backend
from gem_lite.relevancy.extractor import RelevancyConfig, RelevancyExtractor
from gem_lite.relevancy.language import parse_instruction
from gem_lite.relevancy.metrics import argmax_on_target, miss_site, role_targets
from gem_lite.relevancy_report import oracle_database
from gem_lite.sim import TASKS
from gem_lite.sim.env import Environment
from gem_lite.sim.seeds import split_seeds

DEFAULT_TASKS = ["put-block-in-bowl-unseen-colors"] + [
    name + ("-seen-colors" if cls.variants else "") for name, cls in TASKS.items()]
MAPS = ("single textual", "multi textual", "single fused", "multi fused")


def load_avg() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def caption_accuracy(backend, n_scenes: int) -> dict:
    from gem_lite.clip.pretrain.train import EVAL_SCENE_OFFSET, evaluate
    from gem_lite.clip.pretrain.scenes import render_pool

    pool = render_pool(n_scenes, seed=0, progress=False, first_scene=EVAL_SCENE_OFFSET)
    return evaluate(backend, pool)


VARIANTS = {
    # name -> the settings it changes; "--compare A+B" applies both
    "no smoothing": dict(smooth_sigma=0.0),
    "smoothing sigma=3": dict(smooth_sigma=3.0),
    "smoothing sigma=8": dict(smooth_sigma=8.0),
    "top-down p=32": dict(patch_size=32),
    "top-down p=40": dict(patch_size=40),
    "w=0.6": dict(text_visual_ratio=0.6),
    "w=1 (textual only)": dict(text_visual_ratio=1.0),
    "tau=0.975": dict(retrieval_threshold=0.975),
    "tau=0.99": dict(retrieval_threshold=0.99),
    "views p=16 s=8": dict(view_patch_size=16, view_stride=8),
    "views p=16 s=16": dict(view_patch_size=16, view_stride=16),
    "views p=24 s=24": dict(view_patch_size=24, view_stride=24),
    "views p=32 s=32": dict(view_patch_size=32, view_stride=32),
    "unpatchify mean": dict(unpatchify="mean"),
    "view merge mean": dict(view_merge="mean"),
    "top-down s=32": dict(stride=32),
    "top-down s=12": dict(stride=12),
    "front view only": dict(view_names=("front",)),
    "top-down only": dict(multi_view=False),
}


def variant(base: RelevancyConfig, name: str) -> RelevancyConfig:
    """``base`` with the settings of every ``VARIANTS`` entry in ``name`` ("A+B": both)."""
    changes = {}
    for part in name.split("+"):
        if part not in VARIANTS:
            raise SystemExit(f"unknown --compare variant {part!r}; known: {', '.join(VARIANTS)}")
        changes.update(VARIANTS[part])
    return replace(base, **changes)


def render_scenes(env, tasks: list[str], n: int, split: str) -> dict[str, list]:
    """{task: [(obs, info, goals, labels), ...]} for the first n seeds of ``split`` (test: 10001, 10003,
    ...); labels: the scene's ``Environment.labels`` and the table's."""
    out = {}
    for task in tasks:
        out[task] = []
        for seed in split_seeds(split, n):
            obs, info = env.reset(task, seed, split)
            labels = {**env.labels, env.workspace: "table", env.ground: "ground"}
            out[task].append((obs, info, parse_instruction(info["instruction"]), labels))
    return out


def score_scene(ex: RelevancyExtractor, obs, info, goals, labels) -> tuple[dict[str, tuple[bool, bool]], list, float]:
    """Per map kind (pick on target, place on target); the misses of the multi-view fused map as
    (role, what is there, metres to the target); the seconds of the default ``maps`` call."""
    t0 = time.perf_counter()
    maps = ex.maps(obs, goals.pick, goals.place)  # multi-view + visual, fresh cache: the timed call
    seconds = time.perf_counter() - t0
    seg = obs.top_down.segmentation
    hits = {}
    for name in MAPS:
        multi = name.startswith("multi")
        row = []
        for pm, (bodies, outline) in zip((maps.pick, maps.place), role_targets(info)):
            if multi:
                m = pm.fused if name.endswith("fused") else pm.textual
            else:
                alt = ex.phrase_maps(obs, pm.phrase, multi_view=False)
                m = alt.fused if name.endswith("fused") else alt.textual
            row.append(argmax_on_target(m, seg, bodies, outline)[1])
        hits[name] = tuple(row)
    misses = []
    for role, pm, (bodies, outline), hit in zip(("pick", "place"), (maps.pick, maps.place), role_targets(info),
                                                hits["multi fused"]):
        if not hit:
            misses.append((role, *miss_site(pm.fused, seg, bodies, labels, obs.top_down.grid.pixel_size, outline)))
    return hits, misses, seconds


def evaluate_config(backend, cfg: RelevancyConfig, scenes: dict, databases: dict) -> dict:
    out = {}
    for key, items in scenes.items():
        ex = RelevancyExtractor(backend, cfg, databases[key])
        per_map = {name: [] for name in MAPS}
        times, misses = [], []
        for obs, info, goals, labels in items:
            hits, missed, sec = score_scene(ex, obs, info, goals, labels)
            times.append(sec)
            misses += missed
            for name in MAPS:
                per_map[name].append(hits[name])
        out[key] = {name: np.asarray(v).mean(0) for name, v in per_map.items()}  # (pick rate, place rate)
        out[key]["time"] = float(np.median(times))
        out[key]["misses"] = misses
    return out


def print_rates(title: str, res: dict) -> None:
    """Markdown table: one row per task, (pick, place) argmax-on-target rate per map kind."""
    print(f"\n{title}\n")
    print("| task | " + " | ".join(f"{name} pick / place" for name in MAPS) + " | s / obs |")
    print("|---|" + "---|" * (len(MAPS) + 1))
    for task, r in res.items():
        cells = " | ".join(f"{r[name][0]:.0%} / {r[name][1]:.0%}" for name in MAPS)
        print(f"| {task} | {cells} | {r['time']:.2f} |")


def print_misses(res: dict) -> None:
    """Markdown table: per task and role with misses, what the argmax lay on (count) and how far."""
    print("\nwhere the multi-view fused misses land (what is under the argmax: count; distance to the target)\n")
    print("| task | role | misses | on | cm to target (median / max) |")
    print("|---|---|---|---|---|")
    for task, r in res.items():
        for role in ("pick", "place"):
            sites = [(what, d) for rl, what, d in r["misses"] if rl == role]
            if sites:
                on = ", ".join(f"{what}: {k}" for what, k in Counter(w for w, _ in sites).most_common())
                cm = 100 * np.asarray([d for _, d in sites])
                print(f"| {task} | {role} | {len(sites)} | {on} | {np.median(cm):.1f} / {cm.max():.1f} |")


def time_vit(scenes: dict) -> None:
    backend = load_backend("ViT-B-32/openai", pretrained=False)
    obs, info, goals, _ = next(iter(scenes.values()))[0]
    ex = RelevancyExtractor(backend, RelevancyConfig(), None)
    t0 = time.perf_counter()
    ex.maps(obs, goals.pick, goals.place)
    t_text = time.perf_counter() - t0
    t0 = time.perf_counter()
    ex.patch_features(obs)  # the top-down crops the visual map would add
    n = sum(int(p.encoded.sum()) for p in ex.patch_embeddings(obs).views)
    print(f"\nrandom-init ViT-B-32, one observation: multi-view textual {t_text:.1f} s ({n} view crops at 224 px), "
          f"+ top-down crops for visual {time.perf_counter() - t0:.1f} s; {load_avg()}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=30, help="seeds of --split per variant (default 30)")
    ap.add_argument("--demos", type=int, default=20, help="oracle demos for the crop database (default 20)")
    ap.add_argument("--caption-scenes", type=int, default=10, help="held-out scenes for caption accuracy")
    ap.add_argument("--split", default="val", choices=("val", "test"),
                    help="scene seeds (default val: choose settings there; test only to report)")
    ap.add_argument("--tasks", nargs="+", default=DEFAULT_TASKS, help="task variants (default: one of each task)")
    ap.add_argument("--compare", default="", help="comma-separated variants of the default config, or 'all'")
    ap.add_argument("--no-vit", action="store_true", help="skip the random-init ViT-B-32 timing (~1-2 min)")
    ap.add_argument("--backend", default=DEFAULT_BACKEND, choices=[k for k, b in BACKENDS.items() if b.tag is None],
                    help=f"the kit's own CLIP (default {DEFAULT_BACKEND})")
    ap.add_argument("--checkpoint", default=None, help="its weights file (default: the backend's own)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    warnings.simplefilter("ignore", UserWarning)
    weights = args.checkpoint or BACKENDS[args.backend].checkpoint
    if not os.path.isfile(weights):
        raise SystemExit(f"no {args.backend} checkpoint at {weights}; run `gem-lite clip-pretrain --model "
                         f"{args.backend} --out {weights}` first")
    base = RelevancyConfig()
    names = list(VARIANTS) if args.compare == "all" else [n for n in args.compare.split(",") if n]
    configs = {name: variant(base, name) for name in names}  # unknown names fail before the slow work
    backend = load_backend(args.backend, checkpoint=args.checkpoint)
    print(f"bench_relevancy: {args.backend} ({weights}), {args.scenes} {args.split} scenes per task, {args.demos} "
          f"demos each; {load_avg()}")
    print("tiny-sim was pretrained on the kit's renders with all 11 colours: 'unseen' colours are unseen "
          "only in the demonstrations (crop database), as in the paper")

    acc = caption_accuracy(backend, args.caption_scenes)
    print(f"caption accuracy ({acc['n']} held-out crops): all {acc['all']:.1%}, seen colours "
          f"{acc['seen_colours']:.1%}, unseen colours {acc['unseen_colours']:.1%}, top-down {acc['top_down']:.1%}, "
          f"views {acc['views']:.1%}")

    with Environment() as env:
        t0 = time.perf_counter()
        # The unseen-colours variant trains on the seen colours: its database comes from those demos.
        databases = {task: oracle_database(env, backend, task.replace("unseen-colors", "seen-colors"), args.demos,
                                           steps_per_demo=1) for task in args.tasks}
        print(f"crop databases: {sum(map(len, databases.values()))} events from {args.demos} demos per task "
              f"({time.perf_counter() - t0:.0f} s)")
        scenes = render_scenes(env, args.tasks, args.scenes, args.split)

    default = evaluate_config(backend, base, scenes, databases)
    print_rates(f"default {base}; {load_avg()}", default)
    print_misses(default)
    for name, cfg in configs.items():
        rates = evaluate_config(backend, cfg, scenes, databases)
        print_rates(f"{name}; {load_avg()}", rates)  # the load while it ran, as for the default row
    if not args.no_vit:
        time_vit(scenes)


if __name__ == "__main__":
    main()
