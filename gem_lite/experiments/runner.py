"""One cell as one job: collect demos if needed, train, evaluate, write one JSON record.

    run_cell(cell, results_dir, data_dir, workers)   -> the record (also RESULTS/cells/NAME.json)

Files:

| path | what |
|---|---|
| ``RESULTS/cells/NAME.json`` | the record (committed): settings, seeds, commit, times, load, per-episode rewards |
| ``WORK/TRAIN_NAME/model.ckpt`` | the checkpoint (resumed by ``training.run.train``; ``Cell.train_name``: cells that differ only in their evaluation share it) |
| ``WORK/NAME/episodes.json`` | the episodes done so far (an interrupted evaluation resumes from it) |

The record's ``collect`` holds the wall and CPU seconds this job spent collecting (0 when the demos were
there, as under ``gem-lite benchmark``, which collects before the cells start) and ``demos_cpu_s``, what
the cell's demos cost whoever collected them (the episodes' ``collect_cpu_s``; None for older demos).

A cell whose record exists with the same settings is skipped. Every write is atomic. A resumed
cell's training time adds the training loop of the parts before (``train.earlier_parts``, from
the checkpoint; None when the checkpoint predates it, and then only this part is counted). Two
cells that share a checkpoint must not run at the same time (the second would resume a checkpoint
being written). The record's ``machine`` has the 1-min load average at the start and the end and,
sampled every ``LOAD_EVERY_S`` while the cell ran, its mean and highest (what ran beside the cell
inflates its CPU seconds; the start and end alone miss a job that came and went in between).
"""
from __future__ import annotations

import json
import os
import platform
import subprocess
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch

from ..config import PACKAGE_DIR
from ..io import atomic_write_json
from ..sim.dataset import episode_dir, list_episodes
from ..sim.rollout import collect
from ..sim.seeds import split_seeds
from ..training.episodes import run_episodes
from ..training.run import train
from .cells import Cell

DEFAULT_WORK = Path("runs/benchmark")
LOAD_EVERY_S = 30.0


def record_path(results_dir: str | Path, cell: Cell) -> Path:
    return Path(results_dir) / "cells" / f"{cell.name}.json"


def checkpoint_path(work_dir: str | Path, cell: Cell) -> Path:
    """Where the cell's model is trained (shared by cells of the same ``Cell.train_name``)."""
    return Path(work_dir) / cell.train_name / "model.ckpt"


def _settings(cell: Cell) -> dict:
    return json.loads(json.dumps(cell.to_dict()))  # as stored: tuples become lists


def finished_record(results_dir: str | Path, cell: Cell) -> dict | None:
    """The cell's record if it exists and was made with exactly these settings, else None."""
    path = record_path(results_dir, cell)
    if not path.exists():
        return None
    record = json.loads(path.read_text())
    return record if record.get("cell") == _settings(cell) else None


def prepare_data(cells: list[Cell], data_dir: str | Path, progress: bool = False) -> None:
    """Collect the train and val demos every cell needs (most demos per task) into ``data_dir``.
    Run it once before cells run in parallel: two jobs collecting into one folder would race."""
    need: dict[str, tuple[int, int]] = {}
    for cell in cells:
        for task in cell.train_tasks:
            demos, val = need.get(task, (0, 0))
            need[task] = (max(demos, cell.demos), max(val, cell.val_demos))
    for task, (demos, val) in need.items():
        collect(task, "train", demos, data_dir, progress=progress)
        if val:
            collect(task, "val", val, data_dir, progress=progress)


def demos_cpu_s(cell: Cell, data_dir: str | Path) -> float | None:
    """CPU seconds that collecting the cell's train and val demos cost (their episodes' ``collect_cpu_s``),
    None when one of them predates that field. The demos are those training read: the first by seed
    of the episodes that can be read (``training.run.training_demos`` skips a corrupt one, so must this)."""
    costs = []
    for task in cell.train_tasks:
        for split, n in (("train", cell.demos), ("val", cell.val_demos)):
            metas = [m for m in map(_readable_meta, list_episodes(episode_dir(data_dir, task, split))) if m]
            costs += [m.get("collect_cpu_s") for m in sorted(metas, key=lambda m: m["seed"])[:n]]
    return None if None in costs else float(sum(costs))


def _readable_meta(path: Path) -> dict | None:
    """An episode's JSON, or None when it cannot be parsed (a corrupt episode)."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def git_commit() -> str:
    """HEAD of the kit's repository, with '+dirty' when tracked files differ; 'unknown' without git."""
    def git(*args):
        return subprocess.run(["git", *args], cwd=PACKAGE_DIR.parent, capture_output=True, text=True, check=True).stdout
    try:
        return git("rev-parse", "HEAD").strip() + ("+dirty" if git("status", "--porcelain", "-uno").strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def evaluate_cell(cell: Cell, ckpt: Path, partial: Path, workers: int = 1, progress: bool = False) -> list[dict]:
    """Every (eval task, seed of ``cell.split``) episode of the cell, resuming from ``partial`` (written after
    each episode). Returns the episode results in (task, seed) order, without their actions."""
    settings = _settings(cell)
    done = json.loads(partial.read_text()) if partial.exists() else {}
    episodes = done.get("episodes", []) if done.get("cell") == settings else []
    have = {(e["task"], e["seed"]) for e in episodes}
    seeds = split_seeds(cell.split, cell.episodes)
    jobs = [(t, s) for t in cell.eval_tasks for s in seeds if (t, s) not in have]
    for result in run_episodes(str(ckpt), jobs, workers, cell.split):
        result.pop("actions")
        episodes.append(result)
        atomic_write_json(partial, {"cell": settings, "episodes": episodes})
        if progress:
            print(f"{cell.name}: {result['task']} seed {result['seed']} reward {result['reward']:.2f} "
                  f"({len(episodes)}/{len(cell.eval_tasks) * cell.episodes})")
    order = {(t, s): i for i, (t, s) in enumerate((t, s) for t in cell.eval_tasks for s in seeds)}
    return sorted(episodes, key=lambda e: order[(e["task"], e["seed"])])


def collect_cpu_s(record: dict) -> float:
    """A record's collection CPU: its demos' cost where known, else what the job itself collected."""
    demos = record["collect"].get("demos_cpu_s")
    return record["collect"]["cpu_s"] if demos is None else demos


def cell_cpu_s(record: dict) -> float:
    """A record's CPU seconds: collection + training + evaluation (every worker's episodes)."""
    return collect_cpu_s(record) + record["train"]["cpu_s"] + record["eval"]["cpu_s"]


def machine_facts(workers: int) -> dict:
    """What a record says of the machine it ran on; the caller adds ``load_facts`` of the work's
    ``sampled_load``."""
    return {"torch_threads": torch.get_num_threads(), "eval_workers": workers, "cpu_count": os.cpu_count(),
            "load_average_start": round(os.getloadavg()[0], 2), "python": platform.python_version(),
            "torch": torch.__version__, "platform": platform.platform()}


@contextmanager
def sampled_load(every_s: float = LOAD_EVERY_S):
    """Yields a list that holds the 1-min load average at the start, every ``every_s`` seconds (a daemon
    thread) and at the end."""
    samples, stop = [os.getloadavg()[0]], threading.Event()

    def sample() -> None:
        while not stop.wait(every_s):
            samples.append(os.getloadavg()[0])

    thread = threading.Thread(target=sample, daemon=True)
    thread.start()
    try:
        yield samples
    finally:
        stop.set()
        thread.join()
        samples.append(os.getloadavg()[0])


def load_facts(samples: list[float]) -> dict:
    """The record's load beside ``machine_facts``' start: the last, mean and highest of ``sampled_load``'s
    readings."""
    return {"load_average_end": round(samples[-1], 2), "load_average_mean": round(float(np.mean(samples)), 2),
            "load_average_max": round(max(samples), 2)}


def run_cell(cell: Cell, results_dir: str | Path, data_dir: str | Path, workers: int = 1,
             work_dir: str | Path = DEFAULT_WORK, progress: bool = False) -> dict:
    """Run ``cell`` unless its record exists (see the module docstring); returns the record. workers:
    processes for the val episodes of checkpoint selection and for the test episodes (their CPU is
    in the record's ``train`` and ``eval``)."""
    record = finished_record(results_dir, cell)
    if record is not None:
        return record
    work = Path(work_dir) / cell.name
    ckpt = checkpoint_path(work_dir, cell)
    machine = machine_facts(workers)
    resumed = ckpt.exists()
    with sampled_load() as load:
        t0, c0 = time.perf_counter(), time.process_time()
        prepare_data([cell], data_dir, progress)
        collect_time = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
                        "demos_cpu_s": demos_cpu_s(cell, data_dir)}
        t0, c0 = time.perf_counter(), time.process_time()
        trainer = train(cell.spec(), data_dir, ckpt, cell.train_config(), progress=progress, workers=workers)
        train_time = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}
        earlier = trainer.earlier_elapsed  # the training parts before an interruption, None if unknown
        if earlier is not None:
            train_time = {k: train_time[k] + earlier[k] for k in train_time}
        train_time["cpu_s"] += sum(c.get("worker_cpu_s", 0.0) for c in trainer.selection["curve"])  # --workers > 1
        t1 = time.perf_counter()
        episodes = evaluate_cell(cell, ckpt, work / "episodes.json", workers, progress)
        eval_time = {"wall_s": time.perf_counter() - t1, "cpu_s": sum(e["cpu_s"] for e in episodes)}
    machine.update(load_facts(load))
    scores = {t: 100.0 * float(np.mean([e["reward"] for e in episodes if e["task"] == t])) for t in cell.eval_tasks}
    record = {
        "name": cell.name, "cell": _settings(cell), "commit": git_commit(), "scores": scores, "collect": collect_time,
        "train": {**train_time, "steps": trainer.step, "resumed": resumed, "earlier_parts": earlier,
                  "train_seeds": trainer.run["train_seeds"],
                  "final_loss": trainer.history[-1]["loss"] if trainer.history else None,
                  "selection": trainer.selection},
        "eval": {**eval_time, "split": cell.split, "seeds": split_seeds(cell.split, cell.episodes)},
        "machine": machine, "episodes": episodes,
    }
    atomic_write_json(record_path(results_dir, cell), record)
    return record


__all__ = ["cell_cpu_s", "checkpoint_path", "collect_cpu_s", "demos_cpu_s", "evaluate_cell", "finished_record",
           "git_commit", "load_facts", "machine_facts", "prepare_data", "record_path", "run_cell"]
