"""How much faster ``--workers 2`` evaluates than ``--workers 1``, in one run (``training.episodes``).

    python benchmarks/bench_workers.py --ckpt runs/benchmark/gem_XXXX/model.ckpt
    python benchmarks/bench_workers.py --ckpt CKPT --task put-block-in-bowl-seen-colors --episodes 50

Goal (``gem-lite benchmark --workers 2``): 50 test episodes at least 1.6 x faster with 2 workers
than with 1 on the 2-core machine. Both runs evaluate the same (task, seed) jobs of the
same checkpoint, one after the other in this process, so they see the same machine; the rewards
must match episode by episode (an episode is fixed by its seed), which is checked and printed.
The pool's start-up (forkserver, one agent per worker) is inside the timed region: that is what a
user waits for. Prints wall and CPU seconds and the 1-minute load average; asserts nothing on time.
"""
from __future__ import annotations

import argparse
import os
import time

from gem_lite.training.episodes import run_episodes
from gem_lite.sim.seeds import split_seeds


def timed_run(ckpt: str, jobs: list[tuple[str, int]], workers: int) -> tuple[float, float, dict]:
    """(wall s, CPU s of every episode, {(task, seed): reward}) of one evaluation."""
    t0 = time.perf_counter()
    episodes = list(run_episodes(ckpt, jobs, workers))
    wall = time.perf_counter() - t0
    return wall, sum(e["cpu_s"] for e in episodes), {(e["task"], e["seed"]): e["reward"] for e in episodes}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ckpt", required=True, help="a trained checkpoint (gem-lite train / benchmark)")
    parser.add_argument("--task", default="put-block-in-bowl-seen-colors")
    parser.add_argument("--episodes", type=int, default=50, help="test episodes (seeds 10001, 10003, ...)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    jobs = [(args.task, seed) for seed in split_seeds("test", args.episodes)]
    print(f"{args.episodes} test episodes of {args.task}, {os.cpu_count()} cores")
    print("| workers | wall s | episode CPU s | load at start | speed-up vs first |")
    print("|---|---|---|---|---|")
    first_wall, first_rewards = None, None
    for workers in args.workers:
        load = os.getloadavg()[0]
        wall, cpu, rewards = timed_run(args.ckpt, jobs, workers)
        first_wall, first_rewards = first_wall or wall, first_rewards or rewards
        print(f"| {workers} | {wall:.1f} | {cpu:.1f} | {load:.2f} | {first_wall / wall:.2f} x |", flush=True)
        if rewards != first_rewards:
            print(f"REWARDS DIFFER with {workers} workers: episodes are not independent of the pool")
    print(f"score {100 * sum(first_rewards.values()) / len(first_rewards):.1f} with every worker count")


if __name__ == "__main__":
    main()
