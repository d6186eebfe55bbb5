"""Time per observation of the relevancy extractor (issue goal: <= 1 s with two threads).

    python benchmarks/bench_observation.py [--threads 1 2] [--per-task 3] [--backend tiny-sim-v3] [--paired] [--episodes]

One observation's work as an agent step does it: ``RelevancyExtractor.maps`` for the pick and the
place phrase on a fresh observation (Eq. 1 on the three camera views, fused top-down) plus the
top-down crops that the visual map (Eq. 3) reads, cache empty. Val scenes of four tasks
(``--per-task`` seeds each), median over them, for each thread count in turn, after one warm-up
observation. Each row splits the time into its stages: encoding the view crops, encoding the
top-down crops, and the rest (P^-1, the multi-view fusion, smoothing, normalisation; the text
tower is cached after the warm-up). The load average is printed with every row: on a shared
machine the figures are only as good as the cores are free.

``--paired`` also times every observation a second time with each crop encoded, repeats included
(``textual.distinct_crops`` switched off), alternating the order, and prints the median ratio of
the pairs: the two halves of a pair run seconds apart, so the host's drift from minute to minute
hardly enters it.

``--episodes`` times every observation of oracle val episodes of the same tasks in order, once with
the crops shared among an episode's observations (``RelevancyExtractor.episode``, as evaluation and
training run them) and once with each observation on its own, alternating which runs first, and
prints the median ratio of the episodes' totals.
"""
from __future__ import annotations

import argparse
import os
import time
import warnings
from contextlib import nullcontext
from unittest import mock

import numpy as np
import torch

from bench_relevancy import render_scenes  # the same scenes, seeds and goals as the relevancy bench
from gem_lite.clip.backends import BACKENDS, DEFAULT_BACKEND, load_backend
from gem_lite.relevancy import textual
from gem_lite.relevancy.extractor import RelevancyConfig, RelevancyExtractor
from gem_lite.relevancy.language import parse_instruction
from gem_lite.sim.env import Environment
from gem_lite.sim.rollout import Oracle, run_episode
from gem_lite.sim.seeds import split_seeds

TASKS = ("put-block-in-bowl-seen-colors", "towers-of-hanoi-seq-seen-colors", "align-rope",
         "assembling-kits-seq-seen-colors")


def observation_seconds(backend, obs, pick: str, place: str, ex: RelevancyExtractor | None = None
                        ) -> tuple[float, float, float]:
    """(view crops, top-down crops, the rest) seconds of one observation new to ``ex`` (default: a
    fresh extractor), in that order."""
    ex = ex or RelevancyExtractor(backend, RelevancyConfig(), None)
    t0 = time.perf_counter()
    patches = ex.patch_embeddings(obs)
    patches.views  # noqa: B018  (the property encodes on first use)
    t1 = time.perf_counter()
    patches.top_down  # noqa: B018
    t2 = time.perf_counter()
    ex.maps(obs, pick, place)
    return t1 - t0, t2 - t1, time.perf_counter() - t2


def every_crop(crops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``distinct_crops`` that treats every crop as distinct (the encoder sees the repeats too)."""
    return np.arange(len(crops)), np.arange(len(crops))


def paired_ratio(backend, scenes) -> tuple[float, float, float]:
    """(median seconds reusing identical crops, median encoding every crop, median ratio of the pairs)."""
    reuse, every = [], []
    for i, scene in enumerate(scenes):
        for encode_all in ((False, True) if i % 2 == 0 else (True, False)):  # alternate which runs first
            if encode_all:
                with mock.patch.object(textual, "distinct_crops", every_crop):
                    every.append(sum(observation_seconds(backend, *scene)))
            else:
                reuse.append(sum(observation_seconds(backend, *scene)))
    reuse, every = np.asarray(reuse), np.asarray(every)
    return float(np.median(reuse)), float(np.median(every)), float(np.median(reuse / every))


def episode_steps(env, tasks, per_task: int) -> dict[str, list[list[tuple]]]:
    """{task: [[(obs, pick, place) for each step] for each oracle val episode]}, ``per_task`` seeds each."""
    episodes = {}
    for task in tasks:
        episodes[task] = []
        for seed in split_seeds("val", per_task):
            record = run_episode(env, Oracle(env), task, seed, "val", keep_observations=True)
            goals = [parse_instruction(i["instruction"]) for i in record.infos[:len(record.actions)]]
            episodes[task].append([(o, g.pick, g.place) for o, g in zip(record.observations, goals)])
    return episodes


def episode_ratio(backend, episodes: list[list[tuple]]) -> tuple[float, float, float]:
    """(median seconds per observation sharing crops within the episode, median each on its own,
    median ratio of the pairs of episode totals)."""
    shared, alone, ratios = [], [], []
    for i, steps in enumerate(episodes):
        totals = {}
        for share in ((True, False) if i % 2 == 0 else (False, True)):  # alternate which runs first
            ex = RelevancyExtractor(backend, RelevancyConfig(), None)
            with ex.episode() if share else nullcontext():
                seconds = [sum(observation_seconds(backend, *step, ex=ex)) for step in steps]
            (shared if share else alone).extend(seconds)
            totals[share] = sum(seconds)
        ratios.append(totals[True] / totals[False])
    return float(np.median(shared)), float(np.median(alone)), float(np.median(ratios))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--per-task", type=int, default=3, help="val seeds per task (default 3)")
    ap.add_argument("--backend", default=DEFAULT_BACKEND, choices=[k for k, b in BACKENDS.items() if b.tag is None])
    ap.add_argument("--paired", action="store_true", help="also time each observation encoding every crop (see above)")
    ap.add_argument("--episodes", action="store_true", help="also time oracle episodes with and without shared crops")
    args = ap.parse_args()
    warnings.simplefilter("ignore", UserWarning)
    backend = load_backend(args.backend)
    with Environment() as env:
        rendered = render_scenes(env, list(TASKS), args.per_task, "val")
        episodes = episode_steps(env, TASKS, args.per_task) if args.episodes else {}
    scenes = [(obs, goals.pick, goals.place) for task in TASKS for obs, _, goals, _ in rendered[task]]
    print(f"bench_observation: {args.backend}, {len(scenes)} val observations ({', '.join(TASKS)}), "
          "two phrases, three views + top-down, fresh cache")
    for threads in args.threads:
        torch.set_num_threads(threads)
        observation_seconds(backend, *scenes[0])  # warm-up: kernels, the text tower
        parts = np.asarray([observation_seconds(backend, *s) for s in scenes])  # (N, 3)
        total = parts.sum(1)
        views, top, rest = np.median(parts, 0)
        print(f"threads {threads}: median {np.median(total):.2f} s per observation (min {total.min():.2f}, "
              f"max {total.max():.2f}); stages (medians): view crops {views:.2f} s, top-down crops {top:.2f} s, "
              f"fusion and the rest {rest:.2f} s; load average {os.getloadavg()[0]:.1f}")
        if args.paired:
            reuse, every, ratio = paired_ratio(backend, scenes)
            print(f"  paired, {len(scenes)} pairs: identical crops encoded once {reuse:.2f} s, every crop "
                  f"{every:.2f} s, median ratio {ratio:.2f}; load average {os.getloadavg()[0]:.1f}")
        for task, runs in episodes.items():
            shared, alone, ratio = episode_ratio(backend, runs)
            print(f"  {task}, {len(runs)} oracle episodes ({sum(map(len, runs))} observations): crops shared "
                  f"within the episode {shared:.2f} s per observation, each on its own {alone:.2f} s (medians), "
                  f"median ratio of the episode totals {ratio:.2f}; load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
