"""The training loop: Adam, a progress bar with the running loss, periodic validation, atomic
checkpoints and resume. Model-agnostic: it trains any ``policy`` (an ``nn.Module``) with a
``loss(batch) -> (scalar, {name: float})`` method on batches from ``data.make_batch``.

Checkpoint (``torch.save`` of plain tensors and dicts; loads with ``weights_only=True``):

| key | value |
|---|---|
| model | policy state dict |
| optimizer | Adam state dict |
| config | ``TrainConfig`` as a dict |
| policy | the policy's own description (``policy.describe()``: kind, sizes, backend) |
| step | optimiser steps done |
| rng | numpy bit-generator state of the batch sampler |
| history | list of {step, loss, val_loss} |
| selection | {"curve": [{step, score}], "best_step", "best_score"}: the simulator validation (``select_every``) |
| best_model | the state dict of the best-scoring step so far (while training, for resume) |
| run | the caller's record of the run (``training.run``: tasks, demos, relevancy, crop database) |
| elapsed | {"wall_s", "cpu_s"} spent in ``train`` so far, summed over resumed parts (this process's CPU) |
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from tqdm.auto import tqdm

from ..config import ConfigBase
from ..errors import DataError, GemLiteError, InputError
from ..io import atomic_torch_save, load_torch
from .data import Example, make_batch


@dataclass(frozen=True)
class TrainConfig(ConfigBase):
    """steps: optimiser steps. batch_size: examples per step (> 1: no batch-size-1 assumption).
    lr: Adam learning rate (the benchmark's 1e-4 is for 200k steps; few-shot CPU runs need more).
    4e-3 was chosen on val seeds (``benchmarks/choose_recipe.py``: GEM, put-block-in-bowl, 10 demos,
    800 steps with cosine decay and val selection; 20 val episodes per colour variant): 100 / 100
    seen / unseen, against 95 / 90 at 2e-3 (the earlier default, chosen on test seeds) and 91 / 95 at 1e-3.
    val_every / checkpoint_every: steps between validations and checkpoints (0 = never).
    augment: random SE(2) per example. max_shift: cells. seed: batch order and augmentation.
    grad_clip: max global gradient norm (0 = off); the correlation logits are unnormalised, and
    without clipping a few-example run spikes (loss 1.3 -> 31 in one step, measured at lr 3e-3).
    cosine: decay the learning rate from ``lr`` to 0 over ``steps`` along a half cosine; a short run
    then ends on small steps instead of stopping mid-stride at the full rate.
    select_every: every this many steps (0 = off), score the policy in the simulator on
    ``select_episodes`` val episodes per task (``Trainer``'s ``scorer``) and keep the best; the
    finished checkpoint then holds the best weights and the curve. Cost, measured on
    put-block-in-bowl with 4 val episodes and an untrained GEM (which uses every step of each
    episode's budget): 9 CPU-s per check on one thread (21 s wall at load average 6 on 2 cores), so
    select_every=200 adds about 40 CPU-s to an 800-step run. select_episodes: val episodes per task
    and check."""

    steps: int = 800
    batch_size: int = 8
    lr: float = 4e-3
    val_every: int = 200
    checkpoint_every: int = 200
    augment: bool = True
    max_shift: float = 20.0
    seed: int = 0
    grad_clip: float = 10.0
    cosine: bool = True
    select_every: int = 0
    select_episodes: int = 4

    def __post_init__(self):
        for name in ("steps", "batch_size"):
            if getattr(self, name) < 1:
                raise InputError(f"TrainConfig.{name} must be at least 1, got {getattr(self, name)} "
                                 f"(--{name.replace('_', '-')})")
        if not (0 < self.lr < float("inf")):
            raise InputError(f"TrainConfig.lr must be a finite number above 0, got {self.lr} (--lr)")
        if self.seed < 0:
            raise InputError(f"TrainConfig.seed must be at least 0, got {self.seed} (--seed)")
        if self.val_every < 0 or self.checkpoint_every < 0 or self.grad_clip < 0 or self.max_shift < 0:
            raise InputError("val_every, checkpoint_every, grad_clip and max_shift must be at least 0")


class CheckpointMismatchError(DataError):
    """A checkpoint was made for another model, backend or config."""


class LossNotFiniteError(GemLiteError, FloatingPointError):
    """The training loss became NaN or infinite."""


class Trainer:
    """Trains ``policy`` on ``examples``; ``val_examples`` (optional) give the validation loss.
    run: saved with every checkpoint and compared on resume (a checkpoint of another run is refused).
    scorer: ``scorer(policy) -> float``, higher is better (the val score in the simulator); called
    every ``config.select_every`` steps, the best weights are kept (ties: the earlier step). A scorer
    that plays its episodes in other processes returns ``(score, their CPU seconds)``, which this
    process's clock does not see; the curve keeps them as ``worker_cpu_s``."""

    def __init__(self, policy: torch.nn.Module, examples: list[Example], config: TrainConfig = TrainConfig(),
                 val_examples: list[Example] | None = None, checkpoint: str | Path | None = None,
                 run: dict | None = None, device: str | torch.device = "cpu",
                 scorer: Callable[[torch.nn.Module], float | tuple[float, float]] | None = None):
        self.device = torch.device(device)
        self.policy, self.examples, self.config, self.run = policy.to(self.device), examples, config, run
        self.val_examples = val_examples or []
        self.checkpoint = Path(checkpoint) if checkpoint else None
        self.optimizer = torch.optim.Adam(policy.parameters(), lr=config.lr)
        self.rng = np.random.default_rng(config.seed)
        self.step, self.history = 0, []
        self._updating, self._last_loss = False, float("nan")
        if config.select_every and scorer is None:
            raise InputError(f"select_every={config.select_every} needs a scorer (the val score in the simulator); "
                             "training.run.train makes one, or set select_every=0")
        self.scorer = scorer
        self.selection: dict = {"curve": [], "best_step": None, "best_score": None}
        self.best_model: dict | None = None
        # Seconds in ``train`` over every part of the run; earlier_elapsed: those of the parts before
        # a resume (None: the checkpoint predates the field, so they are unknown).
        self.elapsed: dict | None = {"wall_s": 0.0, "cpu_s": 0.0}
        self.earlier_elapsed: dict | None = {"wall_s": 0.0, "cpu_s": 0.0}
        self._clock: tuple[float, float] | None = None

    # ----- loop ------------------------------------------------------------------------------
    def train(self, progress: bool = True) -> list[dict]:
        """Run until ``config.steps``. Ctrl-C writes a checkpoint first (then re-raises) that resumes
        exactly as if the run had not stopped: the state as of the last completed step, with the
        sampler's state from before the interrupted step drew from it. An interrupt during the
        weight update itself (a few microseconds) keeps the previous checkpoint instead."""
        cfg = self.config
        if self.step < cfg.steps and not self.examples:  # none are needed by a finished run resumed
            raise InputError("no training examples: collect demonstrations first (gem-lite collect)")
        # Once the maps sharpen, softmax tails underflow to denormal floats and the correlation
        # backward gets 30-40x slower on x86 CPUs; flushing them to zero costs nothing here.
        torch.set_flush_denormal(True)
        bar = tqdm(total=cfg.steps, initial=self.step, desc="train", disable=not progress)
        running = None
        self._clock = (time.perf_counter(), time.process_time())
        try:
            while self.step < cfg.steps:
                sampler = self.rng.bit_generator.state  # restored if this step is interrupted
                try:
                    loss = self._train_step()
                except KeyboardInterrupt:
                    if self._updating:
                        raise _UpdateInterrupted() from None
                    self.rng.bit_generator.state = sampler
                    raise
                running = loss if running is None else 0.95 * running + 0.05 * loss
                bar.update(1)
                bar.set_postfix(loss=f"{running:.3f}")
                record = {"step": self.step, "loss": loss}
                if cfg.val_every and self.val_examples and self.step % cfg.val_every == 0:
                    record["val_loss"] = self.validate()
                    bar.set_postfix(loss=f"{running:.3f}", val=f"{record['val_loss']:.3f}")
                self.history.append(record)
                if cfg.select_every and self.step % cfg.select_every == 0:
                    self.select()
                if cfg.checkpoint_every and self.step % cfg.checkpoint_every == 0:
                    self.save()
        except _UpdateInterrupted:
            raise KeyboardInterrupt("interrupted during a weight update; the last periodic checkpoint is kept") from None
        except KeyboardInterrupt:
            # Interrupted after a step's update but before its record: the resumed run starts at the
            # next step, so the record is written now or never.
            if self.step and (not self.history or self.history[-1]["step"] != self.step):
                self.history.append({"step": self.step, "loss": self._last_loss})
            self.save()
            raise
        finally:
            bar.close()
            self._tick()
            self._clock = None
        if self.best_model is not None:  # the finished run keeps its best val checkpoint
            self.policy.load_state_dict(self.best_model)
        self.save()
        return self.history

    def select(self) -> float:
        """Score the policy now (``scorer``), record it on the curve (with the seconds the check
        took: the cost of selection) and keep it if strictly best."""
        t0 = time.perf_counter()
        result = self.scorer(self.policy)
        score, worker_cpu_s = result if isinstance(result, tuple) else (result, None)
        score = float(score)
        check = {"step": self.step, "score": score, "wall_s": time.perf_counter() - t0}
        if worker_cpu_s is not None:
            check["worker_cpu_s"] = worker_cpu_s
        self.selection["curve"].append(check)
        best = self.selection["best_score"]
        if best is None or score > best:
            self.selection.update(best_step=self.step, best_score=score)
            self.best_model = {k: v.detach().clone() for k, v in self.policy.state_dict().items()}
        return score

    def learning_rate(self) -> float:
        """The rate of the next step, a function of the step alone (so resume needs no scheduler state)."""
        cfg = self.config
        return float(cfg.lr * 0.5 * (1 + np.cos(np.pi * self.step / cfg.steps))) if cfg.cosine else cfg.lr

    def _train_step(self) -> float:
        self.policy.train()
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate()
        idx = self.rng.choice(len(self.examples), size=self.config.batch_size,
                              replace=len(self.examples) < self.config.batch_size)
        batch = make_batch([self.examples[i] for i in idx], self.rng if self.config.augment else None,
                           self.config.max_shift)
        loss, _ = self.policy.loss(self._to_device(batch))
        if not torch.isfinite(loss):
            raise LossNotFiniteError(f"the loss became {loss.item()} at step {self.step + 1}; lower the learning "
                                     f"rate (now {self.config.lr}) or check the inputs for NaN")
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.grad_clip:
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.config.grad_clip)
        self._last_loss = float(loss.item())
        self._updating = True  # weights and step counter change together, or the step did not happen
        self.optimizer.step()
        self.step += 1
        self._updating = False
        return self._last_loss

    @torch.no_grad()
    def validate(self, batch_size: int = 8) -> float:
        """Mean loss over the validation examples, unaugmented."""
        self.policy.eval()
        losses = []
        for start in range(0, len(self.val_examples), batch_size):
            chunk = self.val_examples[start:start + batch_size]
            losses.append(float(self.policy.loss(self._to_device(make_batch(chunk)))[0]) * len(chunk))
        return sum(losses) / len(self.val_examples)

    def _to_device(self, batch: dict) -> dict:
        return {k: v.to(self.device) for k, v in batch.items()}

    def _tick(self) -> None:
        """Add the time since the last tick to ``elapsed`` (inside ``train`` only)."""
        if self._clock is None:
            return
        now = (time.perf_counter(), time.process_time())
        if self.elapsed is not None:
            self.elapsed = {"wall_s": self.elapsed["wall_s"] + now[0] - self._clock[0],
                            "cpu_s": self.elapsed["cpu_s"] + now[1] - self._clock[1]}
        self._clock = now

    # ----- checkpoints -----------------------------------------------------------------------
    def state(self) -> dict:
        self._tick()
        return {"model": self.policy.state_dict(), "optimizer": self.optimizer.state_dict(),
                "config": asdict(self.config), "policy": self.policy.describe(), "step": self.step,
                "rng": self.rng.bit_generator.state, "history": self.history, "run": self.run,
                "selection": self.selection, "best_model": self.best_model, "elapsed": self.elapsed}

    def save(self) -> Path | None:
        """Write the checkpoint atomically (no-op without a checkpoint path)."""
        if self.checkpoint is None:
            return None
        return atomic_torch_save(self.checkpoint, self.state())

    def resume(self, path: str | Path | None = None) -> bool:
        """Load model, optimiser, step, sampler state and history from a checkpoint, if it exists.
        Raises CheckpointMismatchError when it was made for another policy, run or training config
        (a finished run rerun with another --lr would otherwise train nothing and claim the new
        value); only ``steps`` may grow, to train a run for longer."""
        path = Path(path) if path else self.checkpoint
        if path is None or not path.exists():
            return False
        state = load_torch(path, "checkpoint", "pass the --out file of a gem-lite train run, or a new path to start one")
        if not isinstance(state, dict) or not {"model", "optimizer", "step", "rng"} <= set(state):
            raise CheckpointMismatchError(f"{path} is not a gem_lite training checkpoint; use another --out path")
        for what, mine, theirs in (("model", self.policy.describe(), state.get("policy", {})),
                                   ("run", _comparable(self.run), _comparable(state.get("run"))),
                                   ("training config", _settings(asdict(self.config)), _settings(state.get("config")))):
            if mine != theirs:
                diff = {k: (theirs.get(k), mine.get(k)) for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k)}
                raise CheckpointMismatchError(f"checkpoint {path} does not match this {what}: (checkpoint, now) = "
                                              f"{diff}; rerun with the checkpoint's values to resume, or use another "
                                              "checkpoint path (--out) to start a new run")
        if int(state["step"]) > self.config.steps:
            raise CheckpointMismatchError(f"checkpoint {path} is at step {int(state['step'])}, beyond steps = "
                                          f"{self.config.steps}; rerun with --steps {int(state['step'])} or more, "
                                          "or use another checkpoint path (--out)")
        self.policy.load_state_dict(state["model"])
        self.policy.to(self.device)
        self.optimizer.load_state_dict(state["optimizer"])
        self.step, self.history = int(state["step"]), list(state["history"])
        self.selection = state.get("selection") or self.selection
        self.best_model = state.get("best_model")
        self.elapsed = self.earlier_elapsed = state.get("elapsed")
        self.rng.bit_generator.state = state["rng"]
        return True


class _UpdateInterrupted(Exception):
    """Internal: Ctrl-C arrived while the weights were being updated (nothing is saved)."""


def _settings(config: dict | None) -> dict:
    """A TrainConfig dict without ``steps``: a resumed run may be given more steps to go on."""
    return {k: v for k, v in (config or {}).items() if k != "steps"}


def _comparable(run: dict | None) -> dict:
    """The run record without its crop database (rebuilt on resume: equal values, new tensors),
    with the data folder as an absolute path (``--data ./base`` and ``--data base`` are one run)."""
    out = {k: v for k, v in (run or {}).items() if k != "database"}
    if isinstance(out.get("data"), str):
        out["data"] = str(Path(out["data"]).resolve())
    return out


def learning_curve(history: list[dict], window: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """(steps, smoothed loss) for plotting: a moving average over ``window`` steps."""
    steps = np.array([h["step"] for h in history])
    loss = np.array([h["loss"] for h in history])
    if len(loss) < window:
        return steps, loss
    kernel = np.ones(window) / window
    return steps[window - 1:], np.convolve(loss, kernel, mode="valid")


__all__ = ["CheckpointMismatchError", "TrainConfig", "Trainer", "learning_curve"]
