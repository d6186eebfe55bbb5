"""``gem-lite relevancy``: draw one scene's textual, visual and fused maps and score their argmax.

For a task and seed it renders the first observation, parses the instruction into (pick, place)
phrases, computes the maps of paper Sec. III-A and reports, per map, its argmax pixel and whether
that pixel lies on an object the phrase names (ground truth: the top-down segmentation and the
env's ``info['pick_bodies']`` / ``info['place_bodies']``). The visual maps need a crop database:
``--database STEM`` loads one (``CropDatabase.save``), ``--demos N`` builds one from the first
step of N oracle episodes on train seeds (2 events each, ~1 s per demo), otherwise they are absent and fused = textual.

    gem-lite relevancy --task put-block-in-bowl-seen-colors --seed 3 --png rel.png --json rel.json
"""
from __future__ import annotations

from dataclasses import asdict

import numpy as np

from .io import atomic_write_bytes, atomic_write_json

from .relevancy.extractor import RelevancyConfig, RelevancyExtractor, RelevancyMaps
from .relevancy.language import parse_instruction
from .relevancy.visual import CropDatabase

def argmax_on_target(relevancy: np.ndarray, segmentation: np.ndarray, bodies) -> tuple[tuple[int, int], bool]:
    """((row u, column v) of the map's argmax, whether the top-down segmentation there is in ``bodies``).

    A cell no camera saw has segmentation -1 (pinholes at 240 x 320 views); there the 3 x 3
    neighbourhood decides, so a hole inside the target does not count as a miss.
    """
    u, v = np.unravel_index(int(np.argmax(relevancy)), relevancy.shape)
    bodies = [int(b) for b in bodies]
    label = segmentation[u, v]
    if label == -1:
        label = segmentation[max(u - 1, 0):u + 2, max(v - 1, 0):v + 2]
    return (int(u), int(v)), bool(np.isin(label, bodies).any())


def oracle_database(env, backend, task: str, n_demos: int, crop_size: int = 32,
                    steps_per_demo: int | None = None) -> CropDatabase:
    """Eq. 2's D from ``n_demos`` oracle episodes on the first train seeds (``split_seeds``, never a
    test seed): every pick and place event gives the top-down crop at the event pixel and the
    phrase that names the object there (stored demos: ``visual.database_from_episodes``).

    steps_per_demo: stop each episode after this many steps (None: run it to the end); 1 skips
    the slow motion simulation and keeps only the first step's two events.
    """
    from .sim.oracle import OracleFailure, oracle_action
    from .sim.seeds import split_seeds

    db = CropDatabase(backend.name, backend.embed_dim, crop_size)
    for seed in split_seeds("train", n_demos):
        obs, info = env.reset(task, seed, "train")
        grid = obs.top_down.grid
        n_steps = info["max_steps"] if steps_per_demo is None else min(steps_per_demo, info["max_steps"])
        for step in range(n_steps):
            try:
                action = oracle_action(env)
            except OracleFailure:
                break
            goals = parse_instruction(info["instruction"])
            events = [(grid.xy_to_pix(*action.pick.position[:2]), goals.pick),
                      (grid.xy_to_pix(*action.place.position[:2]), goals.place)]
            db.add_events(backend, obs.top_down.colormap, events, {"seed": seed, "step": step})
            if step + 1 < n_steps:
                obs, _, done, info = env.step(action)
                if done:
                    break
    return db


def score_maps(maps: RelevancyMaps, obs, info: dict) -> dict:
    """Per map (textual / visual / fused, pick / place): its argmax pixel and whether it is on target."""
    seg = obs.top_down.segmentation
    out = {}
    for role, pm, bodies in (("pick", maps.pick, info["pick_bodies"]), ("place", maps.place, info["place_bodies"])):
        entry = {"phrase": pm.phrase, "target_bodies": [int(b) for b in bodies],
                 "retrieved": None if pm.retrieval is None else asdict(pm.retrieval)}
        for kind in ("textual", "visual", "fused"):
            m = getattr(pm, kind)
            if m is None:
                entry[kind] = None
                continue
            pixel, hit = argmax_on_target(m, seg, bodies)
            entry[kind] = {"argmax": list(pixel), "on_target": hit}
        out[role] = entry
    return out


def draw(obs, maps: RelevancyMaps, info: dict, title: str = ""):
    """Matplotlib figure: the views and top-down colormap, then per phrase its textual, visual and
    fused maps with the target outlined (white) and the argmax marked (x: green on target, red off)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    seg = obs.top_down.segmentation
    fig, axes = plt.subplots(3, 4, figsize=(13, 12), gridspec_kw={"height_ratios": [0.8, 1.6, 1.6]})
    for ax, view in zip(axes[0], obs.views):
        ax.imshow(view.rgb)
        ax.set_title(view.camera.name)
    axes[0, 3].imshow(obs.top_down.colormap)
    axes[0, 3].set_title("top-down colormap")
    for row, (pm, bodies) in zip(axes[1:], ((maps.pick, info["pick_bodies"]), (maps.place, info["place_bodies"]))):
        target = np.isin(seg, list(bodies))
        panels = [("textual (Eq. 1)", pm.textual), ("visual (Eqs. 2-3)", pm.visual), ("fused", pm.fused)]
        row[0].imshow(obs.top_down.colormap)
        row[0].contour(target, levels=[0.5], colors="white", linewidths=1)
        row[0].set_title(f"target: {pm.phrase!r}")
        for ax, (name, m) in zip(row[1:], panels):
            if m is None:
                ax.text(0.5, 0.5, "no crop retrieved\n(fused = textual)", ha="center", va="center")
                ax.set_title(name)
                continue
            ax.imshow(m, vmin=0, vmax=1, cmap="viridis")
            ax.contour(target, levels=[0.5], colors="white", linewidths=1)
            (u, v), hit = argmax_on_target(m, seg, bodies)
            ax.plot(v, u, "x", color="lime" if hit else "red", ms=12, mew=3)
            ax.set_title(f"{name}: {'on' if hit else 'off'} target")
    for ax in axes.flat:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def run_relevancy(task: str, seed: int, instruction: str | None = None, backend: str = "tiny-sim",
                  split: str = "test", config: RelevancyConfig | None = None, database: str | None = None,
                  demos: int = 0, png: str | None = None, json_path: str | None = None) -> dict:
    """Render (task, seed, split), compute the maps, score them, optionally save the figure and JSON."""
    from .sim.env import Environment

    from .clip.backends import load_backend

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

        fig = draw(obs, maps, info, f"{task} seed {seed}: {text!r} ({clip.name})")
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=80)
        atomic_write_bytes(png, buf.getvalue())
        report["png"] = str(png)
    if json_path:
        atomic_write_json(json_path, report)
    return report
