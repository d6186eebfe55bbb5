"""The multi-table study: a policy trained on one table, run on K composed tables (paper Sec. IV-B).

    run_multi_table_episode(agent, envs, task, seed)   one K-table episode -> MultiTableEpisode
    multi_table_replay(agent, task, seed)              the same, recorded as one meshcat page
    run_multi_table(results_dir, data_dir, ...)        the study: train (a Table I cell), evaluate, record

Scene: each table is its own ``Environment`` (its own pybullet world and frame). The target table,
drawn from the seed, is reset to (task, seed): its scene holds what the instruction names. Every
other table is reset to the next seeds of the split whose scenes hold no object with the target's
label (``env.labels``, e.g. "red mug"), so exactly one table holds the named object; the others hold
look-alikes of other colours and a brown box of their own. Each step the agent sees every table
once, side by side (``training.multi_table.decide_tables``), and the action runs on the table of
the union's pick argmax. Reward: the target table's; a step on another table earns nothing and is
counted (``wrong_table``). The episode ends when the target table's episode is done or after its
``max_steps`` steps in all.

Record: ``RESULTS/studies/multi-table.json`` (the cell, per-episode rewards, the tables chosen, the
episodes' CPU and wall seconds and the machine's load).
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..errors import StateError
from ..io import atomic_write_json
from ..relevancy.language import parse_instruction
from ..sim.env import Environment
from ..sim.rollout import seed_everything
from ..sim.seeds import split_seeds
from ..training.agent import load_agent
from ..training.multi_table import decide_tables
from ..viz.recorder import MeshcatRecorder, combined_html
from .runner import DEFAULT_WORK, checkpoint_path, git_commit, load_facts, machine_facts, run_cell, sampled_load
from .studies import StudyConfig, multi_table_cell

MAX_SEARCH = 50  # seeds tried for a table without the target's label


@dataclass
class MultiTableEpisode:
    """One K-table episode. target: the table holding the named object. seeds: each table's scene
    seed. tables: the table each step acted on. place_tables: where each step's unrestricted place
    argmax fell. reward: the target table's total reward in [0, 1]."""

    task: str
    seed: int
    target: int
    seeds: list[int]
    tables: list[int] = field(default_factory=list)
    place_tables: list[int] = field(default_factory=list)
    reward: float = 0.0

    @property
    def wrong_table(self) -> int:
        return sum(t != self.target for t in self.tables)


def reset_tables(envs: list[Environment], task: str, seed: int, split: str = "test") -> tuple[int, list[int]]:
    """Reset every table (see the module docstring); returns (target table, scene seed per table)."""
    target = int(np.random.default_rng([seed, len(envs)]).integers(len(envs)))
    envs[target].reset(task, seed, split)
    label = envs[target].labels[envs[target].task.goals[0].objects[0]]
    seeds, candidate = [], seed
    for k, env in enumerate(envs):
        if k == target:
            seeds.append(seed)
            continue
        for _ in range(MAX_SEARCH):
            candidate += 2  # the split's next seed
            env.reset(task, candidate, split)
            if label not in env.labels.values():
                break
        else:
            raise StateError(f"no {split} seed of the {MAX_SEARCH} after {seed} gives a {task} scene without a "
                             f"{label}; use another seed")
        seeds.append(candidate)
    return target, seeds


def run_multi_table_episode(agent, envs: list[Environment], task: str, seed: int, split: str = "test",
                            on_reset=None, on_step=None) -> MultiTableEpisode:
    """One episode on ``len(envs)`` tables. Hooks (replays): on_reset(), once the tables are built;
    on_step(decision, observations) after each decision, before the action runs."""
    seed_everything(seed)
    target, seeds = reset_tables(envs, task, seed, split)
    if on_reset is not None:
        on_reset()
    episode = MultiTableEpisode(task, seed, target, seeds)
    goal_env = envs[target]
    for _ in range(goal_env.task.max_steps):
        if goal_env.done:
            break
        goals = parse_instruction(goal_env.task.instruction, task)
        observations = [env.render() for env in envs]
        decision = decide_tables(agent, observations, goals.pick, goals.place)
        episode.tables.append(decision.table)
        episode.place_tables.append(decision.place_union_table)
        if on_step is not None:
            on_step(decision, observations)
        chosen = envs[decision.table]
        if not chosen.done:  # a table whose own episode ended takes no more actions
            chosen.step(decision.action)
    episode.reward = float(goal_env.task.total_reward)
    return episode


TABLE_SPACING = 1.2  # m between the tables of a replay page (along world y): a view offset only


def multi_table_replay(agent, task: str, seed: int, n_tables: int = 2, split: str = "test"):
    """One K-table episode recorded as one meshcat page, table k shifted by k x ``TABLE_SPACING``
    along y. Returns (page, episode, [(decision, observations) per step])."""
    envs = [Environment() for _ in range(n_tables)]
    steps, recorders = [], []

    def attach():
        fps = envs[0].config.hz / envs[0].config.frame_every  # real time
        recorders.extend(MeshcatRecorder(env.client, fps, root=f"table{k}") for k, env in enumerate(envs))
        capture()
        for env in envs:  # a step on any table moves the clock of all: one frame of every table
            env.frame_callbacks.append(capture)

    def capture(*_):
        for recorder in recorders:
            recorder.capture()

    try:
        episode = run_multi_table_episode(agent, envs, task, seed, split, on_reset=attach,
                                          on_step=lambda d, obs: steps.append((d, obs)))
        capture()
        page = combined_html(recorders, [(0.0, k * TABLE_SPACING, 0.0) for k in range(n_tables)],
                             title=f"gem_lite multi-table replay: {task} seed {seed}, {n_tables} tables")
    finally:
        for env in envs:
            env.close()
    return page, episode, steps


def multi_table_record_path(results_dir: str | Path) -> Path:
    return Path(results_dir) / "studies" / "multi-table.json"


def run_multi_table(results_dir: str | Path, data_dir: str | Path, work_dir: str | Path = DEFAULT_WORK,
                    config: StudyConfig = StudyConfig(), progress: bool = False) -> dict:
    """Train (or reuse) the single-table cell, run ``config.multi_table_episodes`` test episodes on
    ``config.tables`` tables, and write the record; returns it."""
    cell = multi_table_cell()
    single = run_cell(cell, results_dir, data_dir, work_dir=work_dir, progress=progress)
    agent = load_agent(checkpoint_path(work_dir, cell))
    task = cell.eval_tasks[0]
    machine = machine_facts(workers=1)
    with sampled_load() as load:
        t0, c0 = time.perf_counter(), time.process_time()
        envs = [Environment() for _ in range(config.tables)]
        try:
            episodes = []
            for seed in split_seeds("test", config.multi_table_episodes):
                episodes.append(run_multi_table_episode(agent, envs, task, seed))
                if progress:
                    e = episodes[-1]
                    print(f"multi-table seed {seed}: target table {e.target}, acted on {e.tables}, "
                          f"reward {e.reward:.2f}")
        finally:
            for env in envs:
                env.close()
        eval_time = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}
    machine.update(load_facts(load))
    record = {"cell": cell.name, "task": task, "tables": config.tables, "commit": git_commit(),
              "eval": eval_time, "machine": machine,
              "single_table_score": single["scores"][task],
              "score": 100.0 * float(np.mean([e.reward for e in episodes])),
              "right_table_steps": sum(len(e.tables) - e.wrong_table for e in episodes),
              "steps": sum(len(e.tables) for e in episodes),
              "episodes": [{**asdict(e), "wrong_table": e.wrong_table} for e in episodes]}
    atomic_write_json(multi_table_record_path(results_dir), record)
    return record


def load_multi_table(results_dir: str | Path) -> dict | None:
    path = multi_table_record_path(results_dir)
    return json.loads(path.read_text()) if path.exists() else None


__all__ = ["MultiTableEpisode", "load_multi_table", "multi_table_record_path", "multi_table_replay", "reset_tables",
           "run_multi_table", "run_multi_table_episode"]
