"""Simulator speed on this machine: reset, one oracle pick-and-place step (with the new
observation), one observation (three views + fusion), and collecting 10 demonstrations.

    python benchmarks/bench_sim.py [--episodes 10] [--faithful]

Goals on 2 CPU cores: reset <= 1 s, step <= 1.5 s, 10 demonstrations <= 60 s.
"""
from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time

import numpy as np

from gem_lite.perception.cameras import FAITHFUL_SIZE, FAST_SIZE
from gem_lite.sim import EnvConfig, Environment, collect, oracle_action

TASK = "put-block-in-bowl-seen-colors"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--faithful", action="store_true", help="480 x 640 views instead of 240 x 320")
    args = parser.parse_args()
    config = EnvConfig(image_size=FAITHFUL_SIZE if args.faithful else FAST_SIZE)
    resets, steps, renders, sim_steps = [], [], [], []
    with Environment(config) as env:
        for seed in range(10001, 10001 + 2 * args.episodes, 2):
            t = time.perf_counter()
            env.reset(TASK, seed, "test")
            resets.append(time.perf_counter() - t)
            while not env.done:
                n0, t = env.sim_steps, time.perf_counter()
                env.step(oracle_action(env))
                steps.append(time.perf_counter() - t)
                sim_steps.append(env.sim_steps - n0)
            t = time.perf_counter()
            env.render()
            renders.append(time.perf_counter() - t)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        collect(TASK, "train", 10, tmp, config, progress=False)
        collect_s = time.perf_counter() - t
        size = sum(f.stat().st_size for f in os.scandir(os.path.join(tmp, f"{TASK}-train")))
    print(f"views {config.image_size[0]}x{config.image_size[1]}, load average {os.getloadavg()[0]:.2f}")
    print("| measure | median | goal |\n|---|---|---|")
    print(f"| reset (scene + settle + first observation) | {np.median(resets):.2f} s | <= 1 s |")
    print(f"| oracle pick-and-place step incl. observation | {np.median(steps):.2f} s | <= 1.5 s |")
    print(f"| observation (3 views + fusion) | {np.median(renders):.2f} s | - |")
    print(f"| physics steps per pick-and-place | {np.median(sim_steps):.0f} | - |")
    print(f"| 10 demonstrations collected | {collect_s:.1f} s ({size / 1e6:.1f} MB on disk) | <= 60 s |")


if __name__ == "__main__":
    main()
