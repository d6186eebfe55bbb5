"""Evaluation episodes of one checkpoint in parallel worker processes.

Every episode is fixed by its (task, seed) (``sim.rollout.run_episode`` seeds everything from
it), so the rewards do not depend on how many workers share the episodes or in which order they
finish. Each worker has one torch thread, its own pybullet ``Environment`` and its own loaded
agent; ``workers=1`` runs the same code in this process (no start-up cost).
"""
from __future__ import annotations

import ast
import multiprocessing
import sys
import time
from typing import Iterator

import torch

from ..errors import InputError
from ..sim.env import Environment
from ..sim.rollout import run_episode
from .agent import load_agent

_worker: dict = {}  # this process's agent and environment, set by ``_start``


def refuse_unguarded_script(what: str) -> None:
    """Raise InputError when ``what`` (work that starts worker processes) is called from the top
    level of a script outside ``if __name__ == "__main__":``. Each worker imports the script as it
    starts (forkserver and spawn do), so an unguarded call would run the whole job again inside every
    worker, silently, at the cost of minutes of duplicated CPU before anything fails. Interactive
    sessions and notebooks (no script file) pass."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    frame = sys._getframe(1)
    while frame is not None and not (frame.f_code.co_name == "<module>" and frame.f_globals is vars(main)):
        frame = frame.f_back
    if frame is None or path is None or not path.endswith(".py"):
        return
    line = frame.f_lineno
    with open(path, encoding="utf-8") as f:
        tree = ast.parse(f.read())
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "__main__" in ast.unparse(node.test) and "__name__" in ast.unparse(node.test):
            if node.body[0].lineno <= line <= node.body[-1].end_lineno:
                return
    raise InputError(f"{what} starts worker processes, and each of them imports {path}: its call at line {line} "
                     "would run again in every worker. Put the script's top-level work under "
                     "`if __name__ == \"__main__\":`, or use one worker")


def _start(ckpt: str, agent=None) -> None:
    torch.set_num_threads(1)  # one core per worker: N workers use N cores, no oversubscription
    _worker["agent"] = agent or load_agent(ckpt)
    _worker["env"] = Environment()


def _episode(job: tuple[str, int, str]) -> dict:
    """One episode (task, seed, split): {task, seed, reward, steps, cpu_s, wall_s, actions}."""
    task, seed, split = job
    t0, c0 = time.perf_counter(), time.process_time()
    record = run_episode(_worker["env"], _worker["agent"], task, seed, split)
    return {"task": task, "seed": seed, "reward": record.total_reward, "steps": len(record.actions),
            "cpu_s": time.process_time() - c0, "wall_s": time.perf_counter() - t0,
            "actions": [a.to_dict() for a in record.actions]}


def run_episodes(ckpt: str, jobs: list[tuple[str, int]], workers: int = 1, split: str = "test") -> Iterator[dict]:
    """Yield ``_episode`` results of the checkpoint on each (task, seed) job of ``split``, as they
    finish (any order when workers > 1). The agent is checked against every task before the first episode."""
    if workers < 1:
        raise InputError(f"workers must be at least 1, got {workers}")
    if not jobs:
        return
    if workers > 1:
        refuse_unguarded_script(f"run_episodes(workers={workers})")
    agent = load_agent(ckpt)
    for task in dict.fromkeys(task for task, _ in jobs):
        agent.check_task(task)  # a wrong task fails here, not inside a worker
    jobs = [(task, seed, split) for task, seed in jobs]
    if workers == 1:
        threads = torch.get_num_threads()
        _start(str(ckpt), agent)
        try:
            yield from map(_episode, jobs)
        finally:
            _worker.pop("env").close()
            _worker.clear()
            torch.set_num_threads(threads)
        return
    # forkserver (spawn where there is none), not fork: a worker forked from this process could
    # inherit locks its threads hold (torch, pybullet). The server imports the kit once, so the
    # workers of every later pool start without importing torch again.
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    context = multiprocessing.get_context(method)
    if method == "forkserver":
        context.set_forkserver_preload([__name__])
    with context.Pool(min(workers, len(jobs)), _start, (str(ckpt),)) as pool:
        yield from pool.imap_unordered(_episode, jobs)
