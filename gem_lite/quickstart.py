"""``gem-lite quickstart``: the kit's main job on embedded defaults (no network, CPU).

Today (before the training step of the kit exists) it collects the 10 demonstrations of
put-block-in-bowl that GEM is trained on, scores the scripted oracle on seen and unseen colours,
and writes an HTML replay of one demonstration. Each stage prints its wall time.
"""
from __future__ import annotations

import time
from pathlib import Path

from .io import atomic_write_json
from .sim.rollout import collect, evaluate
from .sim.dataset import load_episode
from .viz.replay import replay_episode

TASK = "put-block-in-bowl"


def quickstart(out: Path, n_demos: int = 10, n_eval: int = 10) -> dict:
    """Run the main job into ``out`` (data/, replay.html, summary.json); returns the summary."""
    out = Path(out)
    summary = {}
    t0 = time.perf_counter()
    paths = collect(f"{TASK}-seen-colors", "train", n_demos, out / "data")
    summary["collect_s"] = time.perf_counter() - t0
    print(f"[1/3] {len(paths)} demonstrations in {paths[0].parent} ({summary['collect_s']:.0f} s)")

    rows = []
    for variant in ("seen-colors", "unseen-colors"):
        t0 = time.perf_counter()
        result = evaluate(None, f"{TASK}-{variant}", "test", n_eval)
        rows.append((variant, result.score, time.perf_counter() - t0))
    summary["oracle"] = {v: s for v, s, _ in rows}
    print(f"[2/3] scripted oracle on {n_eval} test seeds:")
    print("| variant | oracle score | wall time |\n|---|---|---|")
    for variant, score, seconds in rows:
        print(f"| {variant} | {score:.1f} | {seconds:.0f} s |")

    html, episode = out / "replay.html", load_episode(paths[0])
    replay_episode(episode, html)
    print(f"[3/3] replay of demonstration seed {episode.seed}: {html}")
    atomic_write_json(out / "summary.json", summary)
    return summary
