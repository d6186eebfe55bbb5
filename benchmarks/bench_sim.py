"""Simulator speed on this machine: reset, one oracle pick-and-place step (with the new
observation), one observation (three views + fusion), and collecting 10 demonstrations of
put-block-in-bowl; then reset and step times of every registered task.

    python benchmarks/bench_sim.py [--episodes 3] [--faithful] [--tasks put-block-in-bowl ...]

Goals on 2 CPU cores: reset <= 1 s, step <= 1.5 s, 10 demonstrations <= 60 s (put-block-in-bowl).
With the default 3 episodes per task the whole run takes about 5 minutes.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from gem_lite.perception.cameras import FAITHFUL_SIZE, FAST_SIZE
from gem_lite.sim import TASKS, EnvConfig, Environment, collect, oracle_action

TASK = "put-block-in-bowl-seen-colors"


def time_episodes(env: Environment, task: str, episodes: int) -> dict:
    """Oracle episodes on the first test seeds: lists of reset and step seconds, physics steps
    per step, and each episode's total reward."""
    out = {"reset": [], "step": [], "sim_steps": [], "reward": []}
    for seed in range(10001, 10001 + 2 * episodes, 2):
        t = time.perf_counter()
        env.reset(task, seed, "test")
        out["reset"].append(time.perf_counter() - t)
        while not env.done:
            n0, t = env.sim_steps, time.perf_counter()
            env.step(oracle_action(env))
            out["step"].append(time.perf_counter() - t)
            out["sim_steps"].append(env.sim_steps - n0)
        out["reward"].append(env.task.total_reward)
    return out


def first_variant(name: str) -> str:
    """'towers-of-hanoi-seq' -> 'towers-of-hanoi-seq-seen-colors' (the name itself if it has none)."""
    variants = TASKS[name].variants
    return f"{name}-{variants[0]}" if variants else name


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=3, help="oracle episodes per task")
    parser.add_argument("--faithful", action="store_true", help="480 x 640 views instead of 240 x 320")
    parser.add_argument("--tasks", nargs="*", default=list(TASKS), help="task names (default: all registered)")
    args = parser.parse_args()
    config = EnvConfig(image_size=FAITHFUL_SIZE if args.faithful else FAST_SIZE)
    per_task = {}
    with Environment(config) as env:
        headline = time_episodes(env, TASK, args.episodes)
        renders = []
        for _ in range(3):
            t = time.perf_counter()
            env.render()
            renders.append(time.perf_counter() - t)
        for name in args.tasks:
            per_task[first_variant(name)] = time_episodes(env, first_variant(name), args.episodes)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        collect(TASK, "train", 10, tmp, config, progress=False)
        collect_s = time.perf_counter() - t
        size = sum(f.stat().st_size for f in os.scandir(os.path.join(tmp, f"{TASK}-train")))

    print(f"views {config.image_size[0]}x{config.image_size[1]}, load average {os.getloadavg()[0]:.2f}, "
          f"{args.episodes} test episodes per task\n")
    print(f"{TASK}\n\n| measure | median | goal |\n|---|---|---|")
    print(f"| reset (scene + settle + first observation) | {np.median(headline['reset']):.2f} s | <= 1 s |")
    print(f"| oracle pick-and-place step incl. observation | {np.median(headline['step']):.2f} s | <= 1.5 s |")
    print(f"| observation (3 views + fusion) | {np.median(renders):.2f} s | - |")
    print(f"| physics steps per pick-and-place | {np.median(headline['sim_steps']):.0f} | - |")
    print(f"| 10 demonstrations collected | {collect_s:.1f} s ({size / 1e6:.1f} MB on disk) | <= 60 s |")
    print("\n| task | reset (median) | step (median) | physics steps per step | steps per episode | oracle score |")
    print("|---|---|---|---|---|---|")
    for task, m in per_task.items():
        print(f"| {task} | {np.median(m['reset']):.2f} s | {np.median(m['step']):.2f} s | "
              f"{np.median(m['sim_steps']):.0f} | {len(m['step']) / len(m['reset']):.1f} | "
              f"{100 * np.mean(m['reward']):.1f} |")


if __name__ == "__main__":
    main()
