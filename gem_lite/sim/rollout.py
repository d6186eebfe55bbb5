"""Running policies in the simulator: episodes, evaluation (the benchmark score) and demo collection.

A policy is any callable ``policy(obs, info) -> Action | None`` (None = give up, the episode ends);
one with an ``episode()`` method (a context manager, e.g. ``training.agent.Agent``) runs each
episode inside it.
The score of a run is 100 x the mean total episode reward; partial credit counts.
"""
from __future__ import annotations

import itertools
import random
import time
import warnings
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from tqdm.auto import tqdm

from ..errors import InputError, StateError, WriteError
from ..perception.observation import Observation
from .dataset import (CorruptEpisodeError, episode_dir, list_episodes, load_episode, read_last_attempt, save_episode,
                      set_aside, write_last_attempt)
from .env import EnvConfig, Environment, SceneError
from .oracle import OracleFailure, oracle_action
from ..perception.action import Action
from .seeds import FIRST_SEED, check_split, split_seeds
from .tasks import make_task

Policy = Callable[[Observation, dict], "Action | None"]


class Oracle:
    """The scripted expert as a policy; it reads the simulator state of ``env``."""

    def __init__(self, env: Environment):
        self.env = env

    def __call__(self, obs: Observation, info: dict) -> Action | None:
        try:
            return oracle_action(self.env)
        except OracleFailure:
            return None


@dataclass
class EpisodeRecord:
    """What happened in one episode. observations has one more entry than actions (if kept)."""

    task: str
    split: str
    seed: int
    actions: list[Action] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    infos: list[dict] = field(default_factory=list)
    observations: list[Observation] = field(default_factory=list)

    @property
    def total_reward(self) -> float:
        return float(sum(self.rewards))

    def summary(self) -> dict:
        """JSON-friendly per-episode record (no arrays)."""
        return {"task": self.task, "split": self.split, "seed": self.seed, "total_reward": self.total_reward,
                "steps": len(self.actions), "instructions": [i["instruction"] for i in self.infos[:-1]],
                "actions": [a.to_dict() for a in self.actions], "rewards": self.rewards,
                "failures": [i["failure"] for i in self.infos[1:]]}


def seed_everything(seed: int) -> None:
    """Seed Python's and numpy's global generators. gem_lite itself draws only from the episode's
    own Generator; this is for any third-party code that reads the globals (the benchmark's eval
    forgot ``random`` and got different colours than its demos)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)


def run_episode(env: Environment, policy: Policy, task: str, seed: int, split: str,
                keep_observations: bool = False) -> EpisodeRecord:
    """Reset ``env`` to (task, seed, split) and run ``policy`` until done or it gives up."""
    seed_everything(seed)
    obs, info = env.reset(task, seed, split)
    record = EpisodeRecord(task, split, seed, infos=[info], observations=[obs] if keep_observations else [])
    with getattr(policy, "episode", nullcontext)():
        while not env.done:
            action = policy(obs, info)
            if action is None:
                break
            obs, reward, done, info = env.step(action)
            record.actions.append(action)
            record.rewards.append(reward)
            record.infos.append(info)
            if keep_observations:
                record.observations.append(obs)
    return record


@dataclass
class EvalResult:
    """rewards: total reward per episode in [0, 1]. score: 100 x mean reward (the benchmark's)."""

    task: str
    split: str
    seeds: list[int]
    rewards: list[float]
    records: list[dict]

    @property
    def score(self) -> float:
        return 100.0 * float(np.mean(self.rewards)) if self.rewards else float("nan")

    @property
    def success_rate(self) -> float:
        return float(np.mean([r > 0.99 for r in self.rewards])) if self.rewards else float("nan")


def evaluate(policy: Policy | None, task: str, split: str, n_episodes: int, first_seed: int | None = None,
             env: Environment | None = None, env_config: EnvConfig = EnvConfig(), progress: bool = True) -> EvalResult:
    """Roll ``policy`` out on ``n_episodes`` seeds of ``split`` (policy None = the oracle)."""
    make_task(task)  # fail fast on an unknown name
    if n_episodes < 1:
        raise InputError(f"asked for {n_episodes} episodes; a score needs at least 1 (--episodes 1)")
    seeds = split_seeds(split, n_episodes, first_seed)
    own_env = env is None
    env = Environment(env_config) if own_env else env
    policy = Oracle(env) if policy is None else policy
    rewards, records = [], []
    try:
        bar = tqdm(seeds, desc=f"evaluate {task} {split}", disable=not progress)
        for seed in bar:
            record = run_episode(env, policy, task, seed, split)
            rewards.append(record.total_reward)
            records.append(record.summary())
            bar.set_postfix(score=f"{100 * np.mean(rewards):.1f}")
    finally:
        if own_env:
            env.close()
    return EvalResult(task, split, seeds[:len(rewards)], rewards, records)


def collect(task: str, split: str, n: int, data_dir: str | Path, env_config: EnvConfig = EnvConfig(),
            store_views: bool = True, max_attempts: int | None = None, progress: bool = True) -> list[Path]:
    """Collect oracle demonstrations until ``data_dir/{task}-{split}`` holds ``n`` of them.

    Only episodes whose total reward exceeds 0.99 are kept. Resumes after the last seed tried, so
    an interrupted run (Ctrl-C) loses at most the episode in progress. Returns the episode paths.
    """
    make_task(task)
    check_split(split)
    if n < 1:
        raise InputError(f"asked for {n} demonstrations; ask for at least 1 (--n 1)")
    folder = episode_dir(data_dir, task, split)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:  # --data is a file, or the folder cannot be made
        raise WriteError(f"cannot make the dataset folder {folder} ({e.strerror}); choose another --data folder") from e
    existing, redo = checked_episodes(folder)
    last = read_last_attempt(folder)
    first = FIRST_SEED[split] if last is None else last + 2
    max_attempts = 10 * n if max_attempts is None else max_attempts
    seeds = itertools.chain(redo, itertools.count(first, 2))  # corrupt episodes' seeds first, then new ones
    bar = tqdm(total=n, initial=min(len(existing), n), desc=f"collect {task}-{split}", disable=not progress)
    cpu0 = time.process_time()  # the first episode's cost includes starting the simulator
    with Environment(env_config) as env:
        attempts = 0
        while len(existing) < n and attempts < max_attempts:
            seed = next(seeds)
            if split == "val" and seed >= 10000:
                raise InputError("val seeds reached 10000, where test seeds begin; collect fewer val episodes")
            try:
                record = run_episode(env, Oracle(env), task, seed, split, keep_observations=True)
            except SceneError as e:  # an unplaceable scene is a failed attempt, like a failed demo
                warnings.warn(str(e), stacklevel=2)
                record = None
            if record is not None and record.total_reward > 0.99:
                existing.append(save_episode(folder, seed, task, split, record.observations, record.actions,
                                             record.rewards, record.infos, store_views,
                                             collect_cpu_s=time.process_time() - cpu0))
                bar.update(1)
                cpu0 = time.process_time()  # the next episode's cost starts here, its failed attempts included
            if last is None or seed > last:
                write_last_attempt(folder, seed)
                last = seed
            attempts += 1
    bar.close()
    if len(existing) < n:
        raise StateError(f"only {len(existing)} of {n} demonstrations succeeded in {max_attempts} attempts "
                         f"in {folder}; the oracle fails too often on this task")
    return sorted(existing)[:n]


def checked_episodes(folder: Path) -> tuple[list[Path], list[int]]:
    """(JSON paths of the readable episodes in ``folder``, seeds of the unreadable ones). Each
    unreadable episode is set aside as ``*.corrupt`` with a warning, so that its seed is collected
    again; an episode of another task, split or format raises (``load_episode``)."""
    good, redo = [], []
    for path in list_episodes(folder):
        try:
            load_episode(path)
            good.append(path)
        except CorruptEpisodeError as e:
            set_aside(path)
            redo.append(int(path.stem))
            warnings.warn(f"{e}: set aside as {path.name}.corrupt, seed {int(path.stem)} is collected again",
                          stacklevel=3)
    return good, redo
