"""Does a trained GEM turn its pick with the object? (paper Eq. 4, measured in the simulator)

    python benchmarks/pick_follows_rotation.py CKPT [--task put-block-in-bowl-seen-colors]
                                              [--scenes 20] [--angles 20 40 60 80] [--split test]

For each of the first ``--scenes`` seeds of ``--split``, the picked object (the pick body under the
model's pick in the scene as reset, else the first pick body) is turned in place about world z by
each angle (no physics step; cameras re-rendered) and the model acts again. Per (scene, angle):

- on object: the predicted pick pixel lies on the turned object (top-down segmentation);
- follows: the pick yaw changed by the turn, modulo the object's symmetry (``Goal.pick_symmetries``;
  block 90 deg), within one pick-angle bin;
- aligned: the pick yaw equals the object's yaw modulo its symmetry, within one bin (the oracle's grasp).
Round objects (symmetry 0) are skipped: any yaw is right. Prints the fractions, the episodes,
threads and CPU seconds. (Notebook 07 makes the same check on one mug, ``viz.playground.check_turn``;
here it runs over many scenes without the widget's figures.)
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
import pybullet as p
import torch

from gem_lite.perception.geometry import quat_to_yaw, yaw_to_quat
from gem_lite.sim.env import Environment
from gem_lite.sim.oracle import grasp_yaw
from gem_lite.sim.seeds import split_seeds
from gem_lite.training.agent import load_agent


def pick_of(agent, obs, info):
    """(pick yaw rad, body under the pick pixel, pick rotation bins) of the agent's action in ``obs``."""
    decision = agent.decide(obs, info["instruction"], info["task"])
    grid = obs.top_down.grid
    u, v = grid.xy_to_pix(*decision.action.pick.position[:2])
    return decision.action.pick.yaw, int(obs.top_down.segmentation[u, v]), decision.pick_map.shape[0]


def measure(agent, env, task: str, seed: int, split: str, angles: list[float]) -> list[dict]:
    obs, info = env.reset(task, seed, split)
    yaw0, under, n = pick_of(agent, obs, info)
    bodies, symmetries = list(info["pick_bodies"]), list(info["pick_symmetries"])
    body = under if under in bodies else bodies[0]
    symmetry = symmetries[bodies.index(body)]
    if symmetry == 0:
        return []
    position, orientation = p.getBasePositionAndOrientation(body, physicsClientId=env.client)
    object_yaw0, bin_width = quat_to_yaw(orientation), 2 * np.pi / n
    rows = []
    for degrees in angles:
        turn = np.deg2rad(degrees)
        p.resetBasePositionAndOrientation(body, position, yaw_to_quat(object_yaw0 + turn), physicsClientId=env.client)
        yaw, on, _ = pick_of(agent, env.render(), env.info())
        rows.append({"seed": seed, "angle": degrees, "on_object": on == body,
                     "follows": abs(grasp_yaw(yaw - yaw0 - turn, symmetry)) <= bin_width,
                     "aligned": abs(grasp_yaw(yaw - (object_yaw0 + turn), symmetry)) <= bin_width})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ckpt")
    ap.add_argument("--task", default="put-block-in-bowl-seen-colors")
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--angles", type=float, nargs="+", default=[20.0, 40.0, 60.0, 80.0])
    ap.add_argument("--split", default="test", choices=("val", "test"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    agent = load_agent(args.ckpt)
    t0, c0, load0 = time.perf_counter(), time.process_time(), os.getloadavg()[0]
    with Environment() as env:
        rows = [r for seed in split_seeds(args.split, args.scenes)
                for r in measure(agent, env, args.task, seed, args.split, args.angles)]
    print(f"{args.ckpt}: {args.task}, {args.scenes} {args.split} scenes x {len(args.angles)} turns "
          f"({', '.join(f'{a:g}' for a in args.angles)} deg) = {len(rows)} cases")
    for key in ("on_object", "follows", "aligned"):
        print(f"  {key}: {np.mean([r[key] for r in rows]):.0%}")
    both = np.mean([r["on_object"] and r["follows"] for r in rows])
    print(f"  on object and follows: {both:.0%}")
    print(f"1 torch thread, {time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} CPU-s, "
          f"load average {load0:.2f} -> {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
