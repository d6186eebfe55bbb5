"""Demonstrations on disk: one compressed ``.npz`` of arrays plus a ``.json`` sidecar per episode.

Layout: ``DATA/{task}-{split}/{seed:06d}.npz`` and ``.json``, plus ``attempts.json`` (the last seed
tried, so collection resumes where it stopped). The npz is written first and the JSON last, both
atomically: an episode exists only once its JSON does, so an interrupted run never leaves a
half-written episode that could be used. A corrupt or partial episode is skipped with a warning
naming the file.

npz arrays (T = number of steps + 1 observations, V views):

| key | shape | dtype | meaning |
|---|---|---|---|
| colormap | (T, 320, 160, 3) | uint8 | fused top-down colour |
| heightmap | (T, 320, 160) | float32 | metres above the grid's z_min |
| top_segmentation | (T, 320, 160) | int32 | body id of the highest point, -1 none |
| view_rgb | (T, V, H, W, 3) | uint8 | raw views (when stored) |
| view_depth | (T, V, H, W) | float32 | metres |
| view_segmentation | (T, V, H, W) | int32 | body ids |

JSON: format, task, split, seed, instructions (one per step), actions, rewards, total_reward,
pick_bodies / place_bodies per step, pick_symmetries per step (rad, one per pick body,
``Goal.pick_symmetries``), cameras, grid, gem_lite version, collect_cpu_s (the CPU seconds of this
episode and the failed attempts before it; absent or null in older episodes).
"""
from __future__ import annotations

import json
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..errors import DataError, MissingError
from .. import __version__
from ..io import atomic_save_npz, atomic_write_json
from ..perception.cameras import CameraConfig
from ..perception.geometry import Grid
from ..perception.observation import CameraView, Observation, TopDown
from ..perception.action import Action

FORMAT = 2
# Bumped when what an episode means changes, not only its layout, so that old demos are refused rather
# than trained on: 2 = the oracle carries a round object whose goal ignores yaw unturned (``sim.oracle``),
# which changed the place labels of towers-of-hanoi-seq, align-rope, the kits' and packing-shapes' circles and
# rings, and the round kinds of novel-object-in-box.
FORMAT_CHANGE = "format 2: the oracle's place labels of round objects changed"


@dataclass
class Episode:
    """One stored episode: metadata from the JSON, arrays from the npz (loaded on demand)."""

    path: Path  # the .json
    meta: dict
    arrays: dict

    @property
    def seed(self) -> int:
        return int(self.meta["seed"])

    @property
    def actions(self) -> list[Action]:
        return [Action.from_dict(a) for a in self.meta["actions"]]

    def __len__(self) -> int:
        """Number of steps (actions)."""
        return len(self.meta["actions"])

    def observation(self, t: int) -> Observation:
        """The observation before step t (t = len(self) is the final one)."""
        grid = Grid(bounds=tuple(map(tuple, self.meta["grid"]["bounds"])), pixel_size=self.meta["grid"]["pixel_size"])
        top = TopDown(self.arrays["colormap"][t], self.arrays["heightmap"][t], self.arrays["top_segmentation"][t], grid)
        views = ()
        if "view_rgb" in self.arrays:
            cams = [CameraConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in c.items()})
                    for c in self.meta["cameras"]]
            views = tuple(CameraView(cam, self.arrays["view_rgb"][t, i], self.arrays["view_depth"][t, i],
                                     self.arrays["view_segmentation"][t, i]) for i, cam in enumerate(cams))
        return Observation(views, top)


def episode_dir(data_dir: str | Path, task: str, split: str) -> Path:
    return Path(data_dir) / f"{task}-{split}"


def save_episode(folder: Path, seed: int, task: str, split: str, observations: list[Observation],
                 actions: list[Action], rewards: list[float], infos: list[dict], store_views: bool = True,
                 collect_cpu_s: float | None = None) -> Path:
    """Write one episode (npz first, then the JSON that makes it visible). Returns the JSON path.
    ``collect_cpu_s``: see the module docstring (a cell's record sums them: ``experiments.runner``)."""
    tops = [o.top_down for o in observations]
    arrays = {"colormap": np.stack([t.colormap for t in tops]), "heightmap": np.stack([t.heightmap for t in tops]),
              "top_segmentation": np.stack([t.segmentation for t in tops])}
    if store_views:
        arrays["view_rgb"] = np.stack([[v.rgb for v in o.views] for o in observations])
        arrays["view_depth"] = np.stack([[v.depth for v in o.views] for o in observations])
        arrays["view_segmentation"] = np.stack([[v.segmentation for v in o.views] for o in observations])
    name = f"{seed:06d}"
    atomic_save_npz(folder / f"{name}.npz", **arrays)
    grid = tops[0].grid
    meta = {
        "format": FORMAT, "gem_lite_version": __version__, "task": task, "split": split, "seed": int(seed),
        "instructions": [i["instruction"] for i in infos[:-1]], "final_instruction": infos[-1]["instruction"],
        "actions": [a.to_dict() for a in actions], "rewards": [float(r) for r in rewards],
        "total_reward": float(sum(rewards)),
        "pick_bodies": [i["pick_bodies"] for i in infos[:-1]], "place_bodies": [i["place_bodies"] for i in infos[:-1]],
        "pick_symmetries": [i["pick_symmetries"] for i in infos[:-1]],
        "cameras": [asdict(v.camera) for v in observations[0].views],
        "grid": {"bounds": [list(b) for b in grid.bounds], "pixel_size": grid.pixel_size},
        "collect_cpu_s": collect_cpu_s,
    }
    return atomic_write_json(folder / f"{name}.json", meta)


class CorruptEpisodeError(DataError):
    """An episode's files cannot be read (truncated, missing npz, unreadable JSON)."""


def load_episode(json_path: str | Path) -> Episode:
    """Load one episode. Raises CorruptEpisodeError naming the file when it cannot be read, and
    DataError when it is of another format or its task and split are not its folder's."""
    json_path = Path(json_path)
    try:
        meta = json.loads(json_path.read_text())
        with np.load(json_path.with_suffix(".npz")) as npz:
            arrays = {k: npz[k] for k in npz.files}
        t = len(meta["actions"]) + 1
        observations = arrays["colormap"].shape[0]
    except Exception as e:  # any failure to read means the file cannot be trusted
        raise CorruptEpisodeError(f"episode {json_path} is corrupt or incomplete ({type(e).__name__}: {e}); "
                                  "`gem-lite collect` with the same arguments collects it again") from e
    if meta.get("format") != FORMAT:
        raise DataError(f"episode {json_path} has dataset format {meta.get('format')} (written by gem_lite "
                        f"{meta.get('gem_lite_version', '?')}) but this gem_lite reads format {FORMAT} "
                        f"({FORMAT_CHANGE}); delete {json_path.parent} and collect it again, or collect into a "
                        "fresh --data folder, or use the version that wrote it")
    if observations != t:
        raise CorruptEpisodeError(f"episode {json_path} holds {observations} observations for {t - 1} steps "
                                  f"(expected {t}); `gem-lite collect` with the same arguments collects it again")
    expected = json_path.parent.name
    if f"{meta.get('task')}-{meta.get('split')}" != expected:
        raise DataError(f"episode {json_path} is of task {meta.get('task')!r}, split {meta.get('split')!r}, but lies "
                        f"in the folder of {expected!r}; move it to DATA/{meta.get('task')}-{meta.get('split')}/ "
                        "or delete its .json and .npz")
    return Episode(json_path, meta, arrays)


def list_episodes(folder: str | Path) -> list[Path]:
    """JSON paths of the episodes in ``folder``, by seed."""
    return sorted(Path(folder).glob("[0-9]*.json"))


def load_episodes(folder: str | Path, n: int | None = None) -> list[Episode]:
    """The first ``n`` valid episodes of ``folder`` (all if None), skipping corrupt ones with a warning.

    Raises MissingError when the folder has no episodes, DataError when fewer than ``n`` valid
    ones exist (each naming the folder and the command that collects more) or when an episode
    belongs to another folder or format.
    """
    folder = Path(folder)
    paths = list_episodes(folder)
    if not paths:
        raise MissingError(f"no episodes in {folder}; collect some with "
                           f"`gem-lite collect --task TASK --split SPLIT --n N --data DIR`")
    episodes = []
    for path in paths:
        try:
            episodes.append(load_episode(path))
        except CorruptEpisodeError as e:  # a foreign or other-format episode is not skipped: it raises
            warnings.warn(f"skipping {e}", stacklevel=2)
        if n is not None and len(episodes) == n:
            break
    if n is not None and len(episodes) < n:
        raise DataError(f"asked for {n} episodes but {folder} holds only {len(episodes)} valid ones; "
                         f"collect more with `gem-lite collect ... --n {n}`")
    return episodes


def read_last_attempt(folder: Path) -> int | None:
    """The last seed tried by a collection into ``folder`` (None if it never ran)."""
    path = folder / "attempts.json"
    seeds = [int(p.stem) for p in list_episodes(folder)]
    last = None
    if path.exists():
        try:
            last = int(json.loads(path.read_text())["last_seed"])
        except Exception as e:  # unreadable: say which file and why, and what deleting it costs
            raise DataError(f"{path} cannot be read ({type(e).__name__}: {e}); delete it and collection restarts "
                            "after the last stored episode (only failed seeds are tried again)") from e
    candidates = seeds + ([last] if last is not None else [])
    return max(candidates) if candidates else None


def write_last_attempt(folder: Path, seed: int) -> None:
    atomic_write_json(folder / "attempts.json", {"last_seed": int(seed)})


def set_aside(json_path: Path) -> list[Path]:
    """Rename an unreadable episode's files to ``*.corrupt`` (kept for inspection, no longer listed)
    so that its seed can be collected again. Returns the new paths."""
    moved = []
    for path in (json_path, json_path.with_suffix(".npz")):
        if path.exists():
            target = path.with_name(path.name + ".corrupt")
            path.replace(target)
            moved.append(target)
    return moved
