"""The ``gem-lite`` command line. Each subcommand is a thin shell over a library function.

    gem-lite tasks
    gem-lite collect --task T --split S --n N --data DIR
    gem-lite oracle --task T --split S --episodes N [--first-seed K] [--json FILE]
    gem-lite replay --data DIR --task T --split S --episode K --html FILE
    gem-lite train --task T [--task T2 ...] --demos N --data DIR --out CKPT [--model M] [--ablation A] [--views V]
                   [--place-crop K] [--steps S]
    gem-lite evaluate --ckpt CKPT --task T --split S --episodes N [--first-seed K] [--json FILE] [--html FILE]
    gem-lite benchmark --table 1|3|5 [--workers N] [--engine local|submitit] [--only-priority K] [--dry-run]
    gem-lite benchmark --study spatial|objects|multi-table [--workers N] [--dry-run]
    gem-lite benchmark --report
    gem-lite quickstart
    gem-lite relevancy ...       gem-lite clip-pretrain ...
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .errors import DataError, GemLiteError, InputError
from .io import atomic_write_json

MAX_EPISODES = 10000
"""Upper bound of --episodes / --n: a typo like 1000000000 is refused instead of allocating its seeds."""


def count(low: int, high: int = MAX_EPISODES):
    """argparse type: an integer in [low, high]; argparse names the flag in its error."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be between {low} and {high}, got {value}")
        return value
    parse.__name__ = "count"
    return parse


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (a learning rate)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number above 0, got {text}")
    return value


SEED = count(0, 2**31 - 1)


def _env_config(args):
    from .perception.cameras import FAITHFUL_SIZE, FAST_SIZE
    from .sim.env import EnvConfig

    return EnvConfig(image_size=FAITHFUL_SIZE if getattr(args, "faithful", False) else FAST_SIZE)


def cmd_tasks(args) -> None:
    from .sim.tasks import ALL_TASKS

    for name, cls in ALL_TASKS.items():
        for variant in cls.variants or (None,):
            print(f"{name + '-' + variant if variant else name:40s} {cls.__doc__.strip().splitlines()[0]}")


def cmd_collect(args) -> None:
    from .sim.rollout import collect

    t0 = time.perf_counter()
    paths = collect(args.task, args.split, args.n, args.data, _env_config(args), store_views=not args.no_views)
    print(f"{len(paths)} demonstrations in {paths[0].parent} ({time.perf_counter() - t0:.1f} s)")


def cmd_oracle(args) -> None:
    from .sim.rollout import evaluate

    result = evaluate(None, args.task, args.split, args.episodes, args.first_seed, env_config=_env_config(args))
    print(f"oracle on {args.task} {args.split}: score {result.score:.1f}, "
          f"success {100 * result.success_rate:.0f}% over {len(result.rewards)} episodes")
    if args.json:
        atomic_write_json(args.json, {"task": args.task, "split": args.split, "score": result.score,
                                      "success_rate": result.success_rate, "episodes": result.records})


def cmd_replay(args) -> None:
    from .sim.dataset import episode_dir, load_episodes
    from .viz.replay import replay_episode

    episodes = load_episodes(episode_dir(args.data, args.task, args.split))
    if not 0 <= args.episode < len(episodes):
        raise InputError(f"--episode {args.episode} is out of range: the dataset holds {len(episodes)} episodes")
    episode = episodes[args.episode]
    _, rewards = replay_episode(episode, args.html)
    print(f"wrote {args.html}: seed {episode.seed}, replayed reward {sum(rewards):.2f} "
          f"(stored {episode.meta['total_reward']:.2f})")
    if abs(sum(rewards) - episode.meta["total_reward"]) > 1e-6:  # the simulator is deterministic
        raise DataError(f"{episode.path} replays to reward {sum(rewards):.2f}, not its stored "
                        f"{episode.meta['total_reward']:.2f}: it was recorded by another simulator version; "
                        "collect it again with this one")


def cmd_train(args) -> None:
    from .training.run import TrainSpec, train
    from .training.trainer import TrainConfig

    spec = TrainSpec(tuple(args.task), args.demos, args.model, args.ablation, args.backend, args.val_demos, args.views,
                     args.place_crop)
    config = TrainConfig(steps=args.steps, batch_size=args.batch_size, lr=args.lr, seed=args.seed,
                         select_every=args.select_every, select_episodes=args.select_episodes)
    t0 = time.perf_counter()
    trainer = train(spec, args.data, args.out, config, args.device, workers=args.workers)
    last = trainer.history[-1] if trainer.history else {}
    val = [h["val_loss"] for h in trainer.history if "val_loss" in h]
    print(f"trained {args.model} on {', '.join(args.task)} ({args.demos} demos) for {trainer.step} steps in "
          f"{time.perf_counter() - t0:.0f} s: loss {last.get('loss', float('nan')):.3f}"
          + (f", val loss {val[-1]:.3f}" if val else "") + f"; checkpoint {args.out}")


def cmd_evaluate(args) -> None:
    from .perception.action import Action
    from .training.run import evaluate_checkpoint
    from .viz.replay import replay_html

    t0 = time.perf_counter()
    result = evaluate_checkpoint(args.ckpt, args.task, args.split, args.episodes, args.first_seed, args.device)
    print(f"{args.ckpt} on {args.task} {args.split}: score {result.score:.1f} (100 x mean reward), success "
          f"{100 * result.success_rate:.0f}% over {len(result.rewards)} episodes ({time.perf_counter() - t0:.0f} s)")
    if args.json:
        atomic_write_json(args.json, {"ckpt": str(args.ckpt), "task": args.task, "split": args.split,
                                      "score": result.score, "success_rate": result.success_rate,
                                      "episodes": result.records})
    if args.html:
        first = result.records[0]
        replay_html(args.task, first["seed"], args.split, [Action.from_dict(a) for a in first["actions"]], args.html)
        print(f"replay of seed {first['seed']}: {args.html}")


def cmd_benchmark(args) -> None:
    from dataclasses import replace

    from .clip.backends import DEFAULT_BACKEND
    from .experiments import pool
    from .experiments.cells import priorities, record_of, table_cells
    from .experiments.multi_table import run_multi_table
    from .experiments.report import estimate_cpu_s, load_records, write_report
    from .experiments.studies import study_cells

    if args.report:
        print(f"wrote {write_report(args.results)}")
        return
    if (args.table is None) == (args.study is None):
        raise InputError("give --table 1, 3 or 5 or --study spatial, objects or multi-table (the cells to run), "
                         "or --report (the page from the records)")
    cells = table_cells(args.table, args.only_priority) if args.study is None else study_cells(args.study)
    if args.backend != DEFAULT_BACKEND:  # another CLIP: other cells (the backend is in their names)
        if args.study == "multi-table":
            raise InputError("--backend is not supported with --study multi-table (its one cell uses the default "
                             f"{DEFAULT_BACKEND}); leave --backend out")
        cells = [replace(cell, backend=args.backend) for cell in cells]
    what = f"Table {args.table}" if args.study is None else f"the {args.study} study"
    if args.dry_run:
        records = load_records(args.results)
        best = priorities()
        for cell in cells:
            cost = "done" if record_of(records, cell, earlier=False) else f"~{estimate_cpu_s(cell, list(records.values())) / 3600:.1f} CPU h"
            print(f"P{best.get(cell, '-')} {cell.name} ({cost}): {' '.join(cell.eval_tasks)}")
        print(f"{len(cells)} cells of {what}")
        return
    if args.study == "multi-table":  # one cell, then episodes on composed tables (experiments.multi_table)
        record = run_multi_table(args.results, args.data, args.work, progress=True)
        print(f"multi-table score {record['score']:.1f} (one table {record['single_table_score']:.1f}); "
              f"gem-lite benchmark --report writes {args.results}/README.md")
        return
    if args.engine == "local":
        records = pool.run_local(cells, args.results, args.data, args.jobs, args.workers, args.work, progress=True)
    else:
        executor = pool.submitit_executor(Path(args.work) / "submitit", args.cluster, args.workers, args.timeout_min,
                                          args.partition)
        records = pool.run_submitit(cells, args.results, args.data, executor, args.workers, args.work)
    for record in records:
        print(record["name"], " ".join(f"{t} {s:.1f}" for t, s in record["scores"].items()))
    print(f"{len(records)} cells done; gem-lite benchmark --report writes {args.results}/README.md")


def cmd_quickstart(args) -> None:
    from .quickstart import quickstart

    quickstart(Path(args.out))


def cmd_relevancy(args) -> None:
    from .relevancy.extractor import RelevancyConfig
    from .relevancy_report import run_relevancy

    report = run_relevancy(args.task, args.seed, args.instruction, args.backend, args.split, database=args.database,
                           demos=args.demos, png=args.png, json_path=args.json,
                           config=RelevancyConfig(multi_view=not args.single_view, unpatchify=args.unpatchify))
    for role in ("pick", "place"):
        r = report[role]
        verdict = {True: "ON", False: "off", None: "not scored"}
        cells = [f"{k} {r[k]['argmax']} {verdict[r[k]['on_target']]}" for k in ("textual", "visual", "fused")
                 if r[k] is not None]
        print(f"{role:5s} {r['phrase']!r}: " + "; ".join(cells))
        if r["target_bodies"] is None:
            print(f"      not scored: {r['phrase']!r} is not the scene's own {role} phrase, so its target is unknown")
    if not args.json:
        print(json.dumps({k: report[k] for k in ("pick", "place")}, indent=1))


def cmd_clip_pretrain(args) -> None:
    from dataclasses import replace

    from .clip.backends import BACKENDS
    from .clip.pretrain.train import PRESETS, pretrain

    overrides = {k: getattr(args, k) for k in ("seed", "steps", "n_scenes", "threads", "max_minutes")
                 if getattr(args, k) is not None}
    meta = pretrain(replace(PRESETS[args.model], **overrides), out=args.out, device=args.device)
    m = meta["metrics"]["mixed"]
    print(f"{args.model}: {meta['steps_done']} steps in {meta['train_seconds'] / 60:.1f} min; held-out caption "
          f"accuracy {m['all']:.1%} (seen colours {m['seen_colours']:.1%}, unseen {m['unseen_colours']:.1%}, "
          f"kind {m['kind_only']:.1%}); wrote {args.out or BACKENDS[args.model].checkpoint}")


def build_parser() -> argparse.ArgumentParser:
    from .clip.backends import DEFAULT_BACKEND
    from .clip.pretrain.train import PRESETS, PretrainConfig
    from .sim.tasks import task_names

    parser = argparse.ArgumentParser(prog="gem-lite", description="GEM teaching kit: simulate, relevancy, train, evaluate.")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("tasks", help="list the registered tasks").set_defaults(func=cmd_tasks)

    def sim_options(p):
        p.add_argument("--task", required=True, help=f"one of: {', '.join(task_names())}")
        p.add_argument("--split", default="train", choices=("train", "val", "test"))
        p.add_argument("--faithful", action="store_true", help="render 480 x 640 views (benchmark size) instead of 240 x 320")

    p = sub.add_parser("collect", help="collect oracle demonstrations (resumes where it stopped)")
    sim_options(p)
    p.add_argument("--n", type=count(1), required=True, help="number of successful demonstrations wanted")
    p.add_argument("--data", required=True, help="dataset root; episodes go to DATA/TASK-SPLIT/")
    p.add_argument("--no-views", action="store_true", help="store only the top-down maps, not the raw views")
    p.set_defaults(func=cmd_collect)

    p = sub.add_parser("oracle", help="run the scripted oracle and report its score")
    sim_options(p)
    p.add_argument("--episodes", type=count(1), default=20)
    p.add_argument("--first-seed", type=SEED, default=None, help="start of the seed sequence (default: the split's)")
    p.add_argument("--json", default=None, help="write per-episode records here")
    p.set_defaults(func=cmd_oracle)

    p = sub.add_parser("replay", help="write a self-contained HTML replay of a stored episode")
    sim_options(p)
    p.add_argument("--data", required=True)
    p.add_argument("--episode", type=count(0, 10**6), default=0, help="index of the episode in the dataset (by seed)")
    p.add_argument("--html", required=True)
    p.set_defaults(func=cmd_replay)

    from .models import PlaceConfig, ablation_names
    from .training.policies import POLICIES
    from .training.trainer import TrainConfig

    p = sub.add_parser("train", help="train GEM or a baseline on stored demonstrations (resumes --out)")
    p.add_argument("--task", required=True, action="append", help="task to train on; repeat for one multi-task model")
    p.add_argument("--demos", type=count(1), required=True, help="training demonstrations per task")
    p.add_argument("--data", required=True, help="dataset root (from gem-lite collect)")
    p.add_argument("--out", required=True, help="checkpoint file; an existing one of the same run is resumed")
    p.add_argument("--model", default="gem", choices=POLICIES)
    p.add_argument("--ablation", default="none", choices=ablation_names(), help="a Table III switch (GEM only)")
    p.add_argument("--steps", type=count(1, 10**7), default=TrainConfig.steps)
    p.add_argument("--batch-size", type=count(1, 4096), default=TrainConfig.batch_size)
    p.add_argument("--lr", type=positive_float, default=TrainConfig.lr)
    p.add_argument("--seed", type=SEED, default=0, help="weights, batch order and augmentation")
    p.add_argument("--val-demos", type=count(0), default=4, help="validation demos per task (collected on val seeds)")
    p.add_argument("--select-every", type=count(0), default=TrainConfig.select_every,
                   help="score val episodes in the simulator every S steps and keep the best checkpoint (0 = off)")
    p.add_argument("--select-episodes", type=count(1, 10**4), default=TrainConfig.select_episodes,
                   help="val episodes per task and check (with --select-every)")
    p.add_argument("--backend", default=DEFAULT_BACKEND, help=f"relevancy CLIP backend (default {DEFAULT_BACKEND})")
    p.add_argument("--views", type=int, default=3, choices=(1, 2, 3),
                   help="camera views of GEM's multi-view relevancy, front first (Table V)")
    p.add_argument("--place-crop", type=int, default=PlaceConfig.crop_size,
                   help=f"place kernel size in feature cells, odd (default {PlaceConfig.crop_size}; 2 px each)")
    p.add_argument("--workers", type=count(1, 256), default=1,
                   help="processes that play the val episodes of --select-every (one core each; same scores)")
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("evaluate", help="score a checkpoint on seeded episodes (100 x mean reward)")
    p.add_argument("--ckpt", required=True)
    p.add_argument("--task", required=True)
    p.add_argument("--split", default="test", choices=("train", "val", "test"))
    p.add_argument("--episodes", type=count(1), default=50)
    p.add_argument("--first-seed", type=SEED, default=None)
    p.add_argument("--json", default=None, help="write per-episode records here")
    p.add_argument("--html", default=None, help="write a replay of the first episode here")
    p.add_argument("--device", default="cpu")
    p.set_defaults(func=cmd_evaluate)

    from .experiments.cells import TABLES
    from .experiments.pool import ENGINES
    from .experiments.studies import STUDIES

    p = sub.add_parser("benchmark", help="run the paper's Tables I, III, V or a Sec. IV-C study as cells, or write "
                                         "the results page")
    p.add_argument("--table", type=int, choices=TABLES, help="the table whose cells to run")
    p.add_argument("--study", choices=STUDIES, help="a generalisation study of Sec. IV-C to run instead (Fig. 7)")
    p.add_argument("--only-priority", type=int, default=None, metavar="K", help="only cells of priority <= K (1-7)")
    p.add_argument("--workers", type=int, default=1,
                   help="worker processes per cell for its selection and test episodes (one core each)")
    p.add_argument("--jobs", type=int, default=1, help="cells at a time (--engine local)")
    p.add_argument("--engine", default="local", choices=ENGINES, help="local processes, or submitit (Slurm)")
    p.add_argument("--cluster", default=None, choices=("slurm", "local"),
                   help="submitit's cluster (default: Slurm when sbatch is found, else local)")
    p.add_argument("--partition", default=None, help="Slurm partition (--engine submitit)")
    p.add_argument("--timeout-min", type=int, default=240, help="time limit of one cell job (--engine submitit)")
    p.add_argument("--backend", default=DEFAULT_BACKEND,
                   help=f"the CLIP behind every cell's relevancy maps (default {DEFAULT_BACKEND}; the page reports "
                        "the default's cells)")
    p.add_argument("--dry-run", action="store_true", help="list the cells, run nothing")
    p.add_argument("--report", action="store_true", help="regenerate RESULTS/README.md and figures from the records")
    p.add_argument("--results", default="results", help="records go to RESULTS/cells/")
    p.add_argument("--data", default="data", help="dataset root (demos are collected here)")
    p.add_argument("--work", default="runs/benchmark", help="checkpoints and partial evaluations")
    p.set_defaults(func=cmd_benchmark)

    p = sub.add_parser("quickstart", help="the kit's main job on embedded defaults (no network)")
    p.add_argument("--out", default="runs/quickstart", help="output folder")
    p.set_defaults(func=cmd_quickstart)

    p = sub.add_parser("relevancy", help="draw and score the relevancy maps of one scene",
                       description="gem-lite relevancy: draw one scene's textual, visual and fused maps and score "
                                   "their argmax.")
    p.add_argument("--task", required=True, help="task name, e.g. put-block-in-bowl-seen-colors")
    p.add_argument("--seed", type=SEED, required=True, help="scene seed")
    p.add_argument("--split", default="test", choices=("train", "val", "test"), help="seed split (default test)")
    p.add_argument("--instruction", default=None, help="override the task's instruction")
    p.add_argument("--backend", default=DEFAULT_BACKEND, help=f"CLIP backend name (default {DEFAULT_BACKEND})")
    p.add_argument("--database", default=None, help="crop database stem (stem.npz + stem.json) for visual maps")
    p.add_argument("--demos", type=count(0, 1000), default=0, help="build the crop database from N oracle demos instead")
    p.add_argument("--single-view", action="store_true", help="textual map from the top-down image only (ablation)")
    p.add_argument("--unpatchify", default="bilinear", choices=("bilinear", "mean"), help="P^-1 (default bilinear)")
    p.add_argument("--png", default=None, help="write the figure here")
    p.add_argument("--json", default=None, help="write the per-map argmax report here")
    p.set_defaults(func=cmd_relevancy)

    d = PretrainConfig()
    p = sub.add_parser("clip-pretrain", help="retrain a bundled tiny-sim CLIP from a seed (CPU, 42-100 min for v3 by machine)",
                       description="Retrain a tiny-sim from scratch on the kit's own renders (CPU); writes "
                                   "the fp16 checkpoint and its model card atomically. Interrupted or "
                                   "--minutes-capped runs resume when the same command is rerun.")
    p.add_argument("--model", default=DEFAULT_BACKEND, choices=tuple(PRESETS),
                   help=f"architecture and recipe (default {DEFAULT_BACKEND}, the bundled default: a ResNet at 48 px, "
                        "balanced kinds, lookalike negatives, two captions per crop, rotation / lighting; "
                        "tiny-sim-v4: the same with rope heaps and rings on Hanoi rods among the scenes; "
                        "tiny-sim-v5: the same with rope heaps and Hanoi towers; "
                        "tiny-sim-v2: the same with a ViT; tiny-sim: the first bundled model)")
    p.add_argument("--seed", type=SEED, default=None, help=f"seed of scenes, init and batches (default {d.seed})")
    p.add_argument("--steps", type=int, default=None, help="optimiser steps (default: the preset's, "
                   + ", ".join(f"{k} {c.steps}" for k, c in PRESETS.items()) + ")")
    p.add_argument("--n-scenes", dest="n_scenes", type=int, default=None,
                   help=f"rendered training scenes (default {d.n_scenes})")
    p.add_argument("--threads", type=int, default=None, help=f"torch CPU threads (default {d.threads})")
    p.add_argument("--minutes", dest="max_minutes", type=float, default=None,
                   help="wall-clock cap on training; stops early (the card records it). Default: none")
    p.add_argument("--out", default=None, help="checkpoint path (default: the backend's, e.g. "
                                               "assets/tiny_sim_v3_clip.pt); the model card and, until the run "
                                               "finishes, its resume file are written beside it")
    p.add_argument("--device", default="cpu", help="cpu (default, reproducible), cuda or auto")
    p.set_defaults(func=cmd_clip_pretrain)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand. A ``GemLiteError`` (the kit's own, its message says what to do) is
    printed as one line with exit status 2; any other exception is a bug and keeps its traceback."""
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except GemLiteError as e:
        print(f"gem-lite {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gem-lite {args.command}: interrupted; finished files are kept, rerun to resume", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
