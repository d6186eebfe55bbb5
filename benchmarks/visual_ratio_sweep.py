"""Notebook 03's "When does it help?" sweep at its full settings, printed as numbers.

    python benchmarks/visual_ratio_sweep.py [--demos 10] [--scenes 20] [--backend tiny-sim-v3]

The fused map ``w * R_text + (1 - w) * R_visual`` (paper Eqs. 1-3) for w in 0, 0.2, 0.5, 0.8, 1 on
the first test scenes of put-block-in-bowl, with the crop database of ``--demos`` oracle
demonstrations: the percentage of scenes whose fused pick / place argmax lies on a named object
(``relevancy.metrics.ratio_sweep``), in the notebook's three settings, and the fraction of phrases
that retrieved a crop. The notebook plots these curves; its prose quotes this script's output.
w itself (0.8) was chosen on val scenes (``bench_relevancy.py``), not here.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import torch

from gem_lite.clip.backends import DEFAULT_BACKEND, load_backend
from gem_lite.relevancy import metrics
from gem_lite.relevancy.extractor import RelevancyConfig, RelevancyExtractor
from gem_lite.relevancy.visual import database_from_episodes
from gem_lite.relevancy_report import render_scenes
from gem_lite.sim import Environment, collect
from gem_lite.sim.dataset import load_episodes

TASK, RATIOS = "put-block-in-bowl", (0.0, 0.2, 0.5, 0.8, 1.0)

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=int, default=10)
    parser.add_argument("--scenes", type=int, default=20)
    parser.add_argument("--backend", default=DEFAULT_BACKEND)
    args = parser.parse_args()
    torch.set_num_threads(1)
    t0, c0 = time.perf_counter(), time.process_time()
    backend = load_backend(args.backend)
    with tempfile.TemporaryDirectory(prefix="gem_lite_sweep_") as data:
        paths = collect(f"{TASK}-seen-colors", "train", args.demos, Path(data), progress=False)
        episodes = load_episodes(paths[0].parent, args.demos)
        database = database_from_episodes(backend, episodes, crop_size=32, task=TASK)
    extractor = RelevancyExtractor(backend, RelevancyConfig(), database)
    env = Environment()
    seen = render_scenes(env, f"{TASK}-seen-colors", "test", args.scenes)
    unseen = render_scenes(env, f"{TASK}-unseen-colors", "test", args.scenes)
    env.close()
    print(f"{args.backend}, {args.demos} demos, {args.scenes} test scenes; w = {RATIOS}")
    for name, scenes, multi_view in (("seen colours, multi-view", seen, True),
                                     ("seen colours, top-down only", seen, False),
                                     ("unseen colours, top-down only", unseen, False)):
        r = metrics.ratio_sweep(extractor, scenes, RATIOS, multi_view=multi_view)
        print(f"{name:>30}: pick {[round(100 * x) for x in r.pick]} %, place {[round(100 * x) for x in r.place]} %, "
              f"crop retrieved for {100 * r.retrieved:.0f} % of phrases", flush=True)
    print(f"1 torch thread: {time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} CPU-s, "
          f"load {os.getloadavg()[0]:.1f}")
