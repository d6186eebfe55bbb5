"""The ``gem-lite`` command line. Each subcommand is a thin shell over a library function.

    gem-lite tasks
    gem-lite collect --task T --split S --n N --data DIR
    gem-lite oracle --task T --split S --episodes N [--first-seed K] [--json FILE]
    gem-lite replay --data DIR --task T --split S --episode K --html FILE
    gem-lite quickstart
    gem-lite relevancy ...       gem-lite clip-pretrain ...
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .io import atomic_write_json


def _env_config(args):
    from .perception.cameras import FAITHFUL_SIZE, FAST_SIZE
    from .sim.env import EnvConfig

    return EnvConfig(image_size=FAITHFUL_SIZE if getattr(args, "faithful", False) else FAST_SIZE)


def cmd_tasks(args) -> None:
    from .sim.tasks import TASKS

    for name, cls in TASKS.items():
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
        raise ValueError(f"--episode {args.episode} is out of range: the dataset holds {len(episodes)} episodes")
    episode = episodes[args.episode]
    _, rewards = replay_episode(episode, args.html)
    print(f"wrote {args.html}: seed {episode.seed}, replayed reward {sum(rewards):.2f} "
          f"(stored {episode.meta['total_reward']:.2f})")


def cmd_quickstart(args) -> None:
    from .quickstart import quickstart

    quickstart(Path(args.out))


def build_parser() -> argparse.ArgumentParser:
    from .relevancy import pretrain, tool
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
    p.add_argument("--n", type=int, required=True, help="number of successful demonstrations wanted")
    p.add_argument("--data", required=True, help="dataset root; episodes go to DATA/TASK-SPLIT/")
    p.add_argument("--no-views", action="store_true", help="store only the top-down maps, not the raw views")
    p.set_defaults(func=cmd_collect)

    p = sub.add_parser("oracle", help="run the scripted oracle and report its score")
    sim_options(p)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--first-seed", type=int, default=None, help="start of the seed sequence (default: the split's)")
    p.add_argument("--json", default=None, help="write per-episode records here")
    p.set_defaults(func=cmd_oracle)

    p = sub.add_parser("replay", help="write a self-contained HTML replay of a stored episode")
    sim_options(p)
    p.add_argument("--data", required=True)
    p.add_argument("--episode", type=int, default=0, help="index of the episode in the dataset (by seed)")
    p.add_argument("--html", required=True)
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("quickstart", help="the kit's main job on embedded defaults (no network)")
    p.add_argument("--out", default="runs/quickstart", help="output folder")
    p.set_defaults(func=cmd_quickstart)

    tool.add_cli(sub)
    pretrain.add_cli(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except (ValueError, FileNotFoundError, RuntimeError) as e:
        print(f"gem-lite {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gem-lite {args.command}: interrupted; finished files are kept, rerun to resume", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
