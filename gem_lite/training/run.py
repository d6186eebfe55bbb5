"""One training run from stored demonstrations to a self-contained checkpoint, and its evaluation.

    train(spec, data, out)          demos -> relevancy + examples -> Trainer -> out (resumes if out exists)
    evaluate_checkpoint(out, ...)   load_agent(out) -> sim.rollout.evaluate on seeded episodes

The checkpoint carries everything evaluation needs besides the simulator: the policy, the
relevancy settings (with the ablation's switches), and the crop database built from the training
demonstrations, so evaluation never reads the training data again.
"""
from __future__ import annotations

import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from ..errors import InputError, MissingError
from ..models import PlaceConfig, ablation_from_name
from ..clip.backends import BACKENDS, DEFAULT_BACKEND, load_backend
from ..relevancy.extractor import VIEW_ORDER, RelevancyExtractor, first_views
from ..relevancy.visual import database_from_episodes
from ..sim.dataset import Episode, episode_dir, list_episodes, load_episodes
from ..sim.rollout import EvalResult, collect, evaluate
from ..sim.seeds import split_seeds
from ..sim.tasks import make_task
from ..sim.env import Environment
from .agent import Agent, load_agent
from .episodes import refuse_unguarded_script, run_episodes
from .data import examples_from_episodes, relevancy_config
from .policies import make_policy
from .trainer import TrainConfig, Trainer


@dataclass(frozen=True)
class TrainSpec:
    """What to train. tasks: one (single-task) or several (GEM-multi: one model, examples of all
    tasks pooled). n_demos: training demonstrations per task (the first ones by seed). model:
    gem | transporter-lan | cliport. ablation: ``models.ablation_names()`` (GEM only).
    n_val: validation demonstrations per task (collected on val seeds when missing).
    views: camera views of GEM's multi-view relevancy, the first ``views`` of
    ``relevancy.extractor.VIEW_ORDER`` (front first; paper Table V); 3 = all.
    place_crop: the place kernel size k in feature cells, odd (every model's; ``PlaceConfig.crop_size``)."""

    tasks: tuple[str, ...] = ("put-block-in-bowl-seen-colors",)
    n_demos: int = 10
    model: str = "gem"
    ablation: str = "none"
    backend: str = DEFAULT_BACKEND
    n_val: int = 4
    views: int = len(VIEW_ORDER)
    place_crop: int = PlaceConfig.crop_size

    def __post_init__(self):
        if not self.tasks:
            raise InputError("give at least one task to train on")
        for task in self.tasks:
            make_task(task)  # unknown names raise, listing the valid ones
        if self.backend not in BACKENDS:
            raise InputError(f"unknown CLIP backend {self.backend!r}; valid names: {', '.join(BACKENDS)} (--backend)")
        if self.n_demos < 1:
            raise InputError(f"n_demos must be at least 1, got {self.n_demos} (--demos)")
        if self.n_val < 0:
            raise InputError(f"n_val must be at least 0, got {self.n_val} (--val-demos)")
        multi_view = ablation_from_name(self.ablation).relevancy_views == "multi"
        first_views(self.views)  # 1 to 3, else a clear error
        if not isinstance(self.place_crop, int) or self.place_crop < 3 or self.place_crop % 2 == 0:
            raise InputError(f"place_crop must be an odd number of feature cells >= 3 (the rotation pivot is "
                             f"the centre cell), got {self.place_crop!r} (--place-crop, e.g. 21)")
        if self.views != len(VIEW_ORDER) and not (self.model == "gem" and multi_view):
            raise InputError(f"views={self.views} sets the camera views of GEM's multi-view relevancy; model "
                             f"{self.model!r} with ablation {self.ablation!r} reads no per-view relevancy "
                             f"(leave views at {len(VIEW_ORDER)}, --views)")


def training_demos(data: str | Path, task: str, n: int) -> list[Episode]:
    """The first ``n`` stored train demonstrations of ``task``; clear errors when there are fewer."""
    folder = episode_dir(data, task, "train")
    collect_hint = f"gem-lite collect --task {task} --split train --n {n} --data {data}"
    if Path(data).exists() and not Path(data).is_dir():
        raise InputError(f"--data {data} is a file, not a dataset folder; pass the folder given to gem-lite collect")
    if not folder.is_dir():
        raise MissingError(f"no demonstrations of {task} in {data} (missing {folder}); run {collect_hint}")
    if not list_episodes(folder):
        raise MissingError(f"{folder} holds no demonstrations; run {collect_hint}")
    episodes = load_episodes(folder)
    if len(episodes) < n:
        raise InputError(f"asked for {n} demonstrations of {task} but {folder} holds only {len(episodes)}; "
                         f"collect more with {collect_hint} (collection resumes)")
    return sorted(episodes, key=lambda e: e.seed)[:n]


def validation_demos(data: str | Path, task: str, n: int, progress: bool = True) -> list[Episode]:
    """``n`` demonstrations on val seeds, collected into ``data`` on first use (a few seconds each)."""
    if n <= 0:
        return []
    collect(task, "val", n, data, progress=progress)
    return sorted(load_episodes(episode_dir(data, task, "val")), key=lambda e: e.seed)[:n]


def train(spec: TrainSpec, data: str | Path, out: str | Path, config: TrainConfig = TrainConfig(),
          device: str = "cpu", progress: bool = True, workers: int = 1) -> Trainer:
    """Train ``spec`` on the demonstrations in ``data`` into checkpoint ``out`` (see module docstring).
    An existing ``out`` of the same run is resumed; of another run, refused. workers: processes that
    play the val episodes of checkpoint selection (the same scores for any number). Returns the trainer."""
    out = Path(out)
    if workers < 1:  # before any slow work
        raise InputError(f"workers must be at least 1, got {workers} (--workers)")
    if workers > 1:
        refuse_unguarded_script(f"train(workers={workers})")
    if out.is_dir():
        raise InputError(f"--out {out} is a folder; give a checkpoint file path such as {out / 'gem.ckpt'}")
    backend = load_backend(spec.backend, device)  # before any slow work: an unavailable backend fails at once
    train_eps = [ep for task in spec.tasks for ep in training_demos(data, task, spec.n_demos)]
    val_eps = [ep for task in spec.tasks for ep in validation_demos(data, task, spec.n_val, progress)]

    ablation = ablation_from_name(spec.ablation)
    rel_config = relevancy_config(ablation, spec.views)
    database = database_from_episodes(backend, train_eps) if rel_config.use_visual else None
    extractor = RelevancyExtractor(backend, rel_config, database)

    torch.manual_seed(config.seed)  # the initial weights
    policy = make_policy(spec.model, backend.embed_dim, backend.name, ablation, place_crop=spec.place_crop)
    run = {**asdict(spec), "tasks": list(spec.tasks), "data": str(data), "relevancy": asdict(rel_config),
           "train_seeds": [ep.seed for ep in train_eps], "database": None if database is None else database.to_state()}
    scorer = None
    if config.select_every:
        scorer = (val_scorer(extractor, spec.tasks, config.select_episodes, progress) if workers == 1 else
                  pooled_val_scorer(run, spec.tasks, config.select_episodes, workers))
    trainer = Trainer(policy, [], config, [], out, run, device, scorer)
    if trainer.resume() and progress:
        print(f"resuming {out} at step {trainer.step}")
    # A run already at config.steps (a cell resumed for its evaluation) trains on nothing: its demos'
    # relevancy maps (minutes for a long task) are made only when steps are left.
    if trainer.step < config.steps:
        needs = {"relevancy": policy.needs_relevancy, "dense": policy.needs_dense, "progress": progress}
        trainer.examples = examples_from_episodes(train_eps, extractor, **needs)
        trainer.val_examples = examples_from_episodes(val_eps, extractor, **needs)
    trainer.train(progress)
    return trainer


def val_scorer(extractor: RelevancyExtractor, tasks: tuple[str, ...], n_episodes: int, progress: bool = True):
    """``scorer(policy)``: the mean score of the policy on the first ``n_episodes`` val seeds of each
    task, in the simulator (the checkpoint selection of ``TrainConfig.select_every``; never test seeds)."""
    env = None

    def scorer(policy) -> float:
        nonlocal env
        env = env or Environment()  # one simulator for every check of the run
        agent = Agent(policy, extractor, tasks)
        scores = [evaluate(agent, task, "val", n_episodes, env=env, progress=progress).score for task in tasks]
        return float(sum(scores) / len(scores))

    return scorer


def pooled_val_scorer(run: dict, tasks: tuple[str, ...], n_episodes: int, workers: int):
    """``val_scorer``'s scores with the episodes shared by ``workers`` processes (one torch thread
    each, ``training.episodes``), returned with the CPU seconds they spent (``Trainer``'s scorer).
    The policy goes to them as a checkpoint of the run. Selection took 8 to 73 % of the training wall time
    of the committed GEM cells (packing-shapes to align-rope, ``results/cells``), and the training
    process only waits meanwhile."""
    jobs = [(task, seed) for task in tasks for seed in split_seeds("val", n_episodes)]

    def scorer(policy) -> tuple[float, float]:
        rewards: dict[str, list[float]] = {task: [] for task in tasks}
        cpu_s = 0.0
        with tempfile.TemporaryDirectory() as folder:
            ckpt = Path(folder) / "select.ckpt"
            weights = {k: v.detach().cpu() for k, v in policy.state_dict().items()}
            torch.save({"model": weights, "policy": policy.describe(), "run": run}, ckpt)
            for episode in run_episodes(str(ckpt), jobs, workers, "val"):
                rewards[episode["task"]].append(episode["reward"])
                cpu_s += episode["cpu_s"]
        scores = [100.0 * float(np.mean(rewards[task])) for task in tasks]  # as EvalResult.score, then val_scorer
        return float(sum(scores) / len(scores)), cpu_s

    return scorer


def evaluate_checkpoint(ckpt: str | Path, task: str, split: str = "test", n_episodes: int = 50,
                        first_seed: int | None = None, device: str = "cpu", progress: bool = True) -> EvalResult:
    """Score the agent in ``ckpt`` on ``n_episodes`` seeded episodes of ``task`` (100 x mean reward)."""
    agent = load_agent(ckpt, device)
    agent.check_task(task)  # before the first episode, not in the middle of the run
    return evaluate(agent, task, split, n_episodes, first_seed, progress=progress)


__all__ = ["TrainSpec", "evaluate_checkpoint", "train", "training_demos", "validation_demos"]
