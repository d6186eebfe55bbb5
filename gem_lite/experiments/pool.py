"""Many cells at once: a local process pool, or submitit (Slurm, or its local mode) on a cluster.

    run_cells(cells, results_dir, data_dir, engine="local", jobs=1, workers=1)

Demonstrations are collected first, in one job (``runner.prepare_data``): cells collecting into
one data folder at the same time would race. Then every cell is one independent job
(``runner.run_cell``); finished cells are skipped (their demos are not collected again), interrupted
ones resume, so rerunning the same command after a crash or a cluster pre-emption finishes the rest.

Why submitit: it is the engine robot-learning labs already use to put Python functions on Slurm
(FAIR's, with the Slurm clusters most universities run); a job is a pickled function call, so the
cell function runs unchanged, it needs no server (unlike Ray), and ``cluster="local"`` runs the
same jobs as subprocesses on one machine, which is how the tests check it.
"""
from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import torch

from ..errors import MissingError
from ..training.episodes import refuse_unguarded_script
from .cells import Cell
from .runner import DEFAULT_WORK, finished_record, prepare_data, run_cell

ENGINES = ("local", "submitit")


def _run_threads(threads: int, cell: Cell, results_dir, data_dir, workers: int, work_dir) -> dict:
    """``run_cell`` with ``threads`` torch threads for training (a job shares its machine)."""
    torch.set_num_threads(threads)
    return run_cell(cell, results_dir, data_dir, workers, work_dir)


def _unfinished(cells: list[Cell], results_dir) -> list[Cell]:
    """The cells without a finished record: only they need demos (a rerun of a whole table would
    otherwise collect every task's demos again before skipping the finished cells)."""
    return [c for c in cells if finished_record(results_dir, c) is None]


def run_local(cells: list[Cell], results_dir, data_dir, jobs: int = 1, workers: int = 1,
              work_dir=DEFAULT_WORK, progress: bool = False) -> list[dict]:
    """Cells ``jobs`` at a time in spawned processes (``jobs=1``: one after the other, here),
    each training with cores / jobs torch threads and evaluating with ``workers`` processes."""
    if jobs > 1 or workers > 1:
        refuse_unguarded_script(f"run_local(jobs={jobs}, workers={workers})")
    prepare_data(_unfinished(cells, results_dir), data_dir, progress)
    if jobs == 1:
        return [run_cell(c, results_dir, data_dir, workers, work_dir, progress) for c in cells]
    threads = max(1, (os.cpu_count() or 1) // jobs)
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(_run_threads, threads, c, results_dir, data_dir, workers, work_dir) for c in cells]
        return [f.result() for f in futures]


def submitit_executor(folder: str | Path, cluster: str | None = None, workers: int = 1, timeout_min: int = 240,
                      partition: str | None = None):
    """A submitit AutoExecutor: Slurm when ``sbatch`` is found (cluster None) or asked ("slurm"),
    else subprocesses on this machine ("local"). One job = one cell on ``workers`` cores."""
    try:
        import submitit
    except ImportError as err:
        raise MissingError("--engine submitit needs submitit: pip install -e '.[cluster]' "
                           "(or pip install 'submitit>=1.5')") from err
    executor = submitit.AutoExecutor(folder=str(folder), cluster=cluster)
    executor.update_parameters(name="gem-lite-cell", timeout_min=timeout_min, cpus_per_task=workers,
                               **({"slurm_partition": partition} if partition else {}))
    return executor


def run_submitit(cells: list[Cell], results_dir, data_dir, executor, workers: int = 1,
                 work_dir=DEFAULT_WORK) -> list[dict]:
    """The demo collection as one job, then every cell as one job (a Slurm job array); waits for
    all of them and returns their records. Paths must be on storage every node sees."""
    results_dir, data_dir, work_dir = (Path(p).resolve() for p in (results_dir, data_dir, work_dir))
    executor.submit(prepare_data, _unfinished(cells, results_dir), data_dir).result()
    with executor.batch():
        jobs = [executor.submit(_run_threads, workers, c, results_dir, data_dir, workers, work_dir) for c in cells]
    return [job.result() for job in jobs]


__all__ = ["ENGINES", "run_local", "run_submitit", "submitit_executor"]
