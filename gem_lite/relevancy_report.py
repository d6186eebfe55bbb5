"""Relevancy of simulated scenes (``gem-lite relevancy``, notebooks 02-03, ``bench_relevancy``).

It sits above the layers because it joins them: the simulator renders the scenes and runs the
oracle, ``relevancy`` computes and scores the maps, ``viz.figures`` draws them.

    render_scenes / find_scene      first observations of seeded scenes, with their parsed goals
    oracle_database                 Eq. 2's crop database from oracle episodes run now
    run_relevancy                   one scene: maps, scores, figure, JSON (the CLI subcommand)

For a task and seed ``run_relevancy`` renders the first observation, parses the instruction into
(pick, place) phrases, computes the maps of paper Sec. III-A and reports, per map, its argmax pixel
and whether that pixel lies on an object the phrase names (ground truth: the top-down segmentation
and the env's ``info['pick_bodies']`` / ``info['place_bodies']``). The visual maps need a crop
database: ``--database STEM`` loads one (``CropDatabase.save``), ``--demos N`` builds one from the
first step of N oracle episodes on train seeds (2 events each, ~1 s per demo), otherwise they are
absent and fused = textual.

    gem-lite relevancy --task put-block-in-bowl-seen-colors --seed 3 --png rel.png --json rel.json
"""
from __future__ import annotations

from dataclasses import asdict
from typing import Callable

from .clip.backends import DEFAULT_BACKEND, load_backend
from .errors import InputError
from .io import atomic_write_bytes, atomic_write_json
from .relevancy.extractor import RelevancyConfig, RelevancyExtractor
from .relevancy.language import parse_instruction
from .relevancy.metrics import Scene, score_maps
from .relevancy.visual import CropDatabase, database_from_steps
from .sim.env import Environment
from .sim.oracle import OracleFailure, oracle_action
from .sim.seeds import split_seeds
from .viz.figures.relevancy import plot_scene_relevancy

def oracle_steps(env, task: str, n_demos: int, steps_per_demo: int | None = None):
    """The steps of ``n_demos`` oracle episodes on the first train seeds (``split_seeds``, never a
    test seed), as ``visual.database_from_steps`` reads them: (colormap, grid, action,
    instruction, {"seed", "step"}). steps_per_demo: stop each episode after this many steps
    (None: run it to the end); 1 skips the slow motion simulation."""
    for seed in split_seeds("train", n_demos):
        obs, info = env.reset(task, seed, "train")
        n_steps = info["max_steps"] if steps_per_demo is None else min(steps_per_demo, info["max_steps"])
        for step in range(n_steps):
            try:
                action = oracle_action(env)
            except OracleFailure:
                break
            yield obs.top_down.colormap, obs.top_down.grid, action, info["instruction"], {"seed": seed, "step": step}
            if step + 1 < n_steps:
                obs, _, done, info = env.step(action)
                if done:
                    break


def oracle_database(env, backend, task: str, n_demos: int, crop_size: int = 32,
                    steps_per_demo: int | None = None) -> CropDatabase:
    """Eq. 2's D from oracle episodes run now (``oracle_steps``); from stored demonstrations it is
    ``visual.database_from_episodes``. Both go through ``visual.database_from_steps``."""
    return database_from_steps(backend, oracle_steps(env, task, n_demos, steps_per_demo), crop_size)


def render_scenes(env: Environment, task: str, split: str, n: int, first_seed: int | None = None) -> list[Scene]:
    """The first observation of the first ``n`` seeds of ``split`` (test: 10001, 10003, ...)."""
    out = []
    for seed in split_seeds(split, n, first_seed):
        obs, info = env.reset(task, seed, split)
        out.append(Scene(obs, info, parse_instruction(info["instruction"], task)))
    return out


def find_scenes(env: Environment, task: str, split: str, n: int, accept: Callable[[Scene], bool],
                max_seeds: int = 50, first_seed: int | None = None) -> list[Scene]:
    """The first ``n`` scenes of ``split`` (in seed order) for which ``accept(scene)`` is true.

    Raises InputError when ``max_seeds`` seeds hold fewer, naming the task and split.
    """
    out = []
    for seed in split_seeds(split, max_seeds, first_seed):
        obs, info = env.reset(task, seed, split)
        scene = Scene(obs, info, parse_instruction(info["instruction"], task))
        if accept(scene):
            out.append(scene)
            if len(out) == n:
                return out
    raise InputError(f"only {len(out)} of {n} scenes of {task!r} ({split}) among the first {max_seeds} seeds "
                     f"are accepted")


def find_scene(env: Environment, task: str, split: str, accept: Callable[[Scene], bool],
               max_seeds: int = 50, first_seed: int | None = None) -> Scene:
    """The first scene of ``split`` (in seed order) for which ``accept(scene)`` is true."""
    return find_scenes(env, task, split, 1, accept, max_seeds, first_seed)[0]


def run_relevancy(task: str, seed: int, instruction: str | None = None, backend: str = DEFAULT_BACKEND,
                  split: str = "test", config: RelevancyConfig | None = None, database: str | None = None,
                  demos: int = 0, png: str | None = None, json_path: str | None = None) -> dict:
    """Render (task, seed, split), compute the maps, score them, optionally save the figure and JSON."""
    clip = load_backend(backend)
    with Environment() as env:
        db = CropDatabase.load(database, clip) if database else (
            oracle_database(env, clip, task, demos, steps_per_demo=1) if demos > 0 else None)
        obs, info = env.reset(task, seed, split)
    text = instruction if instruction is not None else info["instruction"]
    goals = parse_instruction(text)
    extractor = RelevancyExtractor(clip, config or RelevancyConfig(), db)
    maps = extractor.maps(obs, goals.pick, goals.place)
    report = {"task": task, "seed": seed, "split": split, "instruction": text, "backend": clip.name,
              "config": asdict(extractor.config), "database_size": 0 if db is None else len(db),
              **score_maps(maps, obs, info)}
    if png:
        import io

        import matplotlib

        matplotlib.use("Agg", force=False)  # a command line run: no display needed
        fig = plot_scene_relevancy(obs, maps, info, f"{task} seed {seed}: {text!r} ({clip.name})")
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=80)
        atomic_write_bytes(png, buf.getvalue())
        report["png"] = str(png)
    if json_path:
        atomic_write_json(json_path, report)
    return report
