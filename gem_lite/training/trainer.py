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
| run | the caller's record of the run (``training.run``: tasks, demos, relevancy, crop database) |
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..io import atomic_torch_save
from ..config import ConfigBase
from .data import Example, make_batch


@dataclass(frozen=True)
class TrainConfig(ConfigBase):
    """steps: optimiser steps. batch_size: examples per step (> 1: no batch-size-1 assumption).
    lr: Adam learning rate (the benchmark's 1e-4 is for 200k steps; few-shot CPU runs need more:
    GEM on 10 demos scored 83 seen at 1e-3 / 400 steps and 92 at 2e-3 / 800 steps with cosine decay).
    val_every / checkpoint_every: steps between validations and checkpoints (0 = never).
    augment: random SE(2) per example. max_shift: cells. seed: batch order and augmentation.
    grad_clip: max global gradient norm (0 = off); the correlation logits are unnormalised, and
    without clipping a few-example run spikes (loss 1.3 -> 31 in one step, measured at lr 3e-3).
    cosine: decay the learning rate from ``lr`` to 0 over ``steps`` along a half cosine; a short run
    then ends on small steps instead of stopping mid-stride at the full rate."""

    steps: int = 800
    batch_size: int = 8
    lr: float = 2e-3
    val_every: int = 200
    checkpoint_every: int = 200
    augment: bool = True
    max_shift: float = 20.0
    seed: int = 0
    grad_clip: float = 10.0
    cosine: bool = True


class CheckpointMismatchError(ValueError):
    """A checkpoint was made for another model, backend or config."""


class Trainer:
    """Trains ``policy`` on ``examples``; ``val_examples`` (optional) give the validation loss.
    run: saved with every checkpoint and compared on resume (a checkpoint of another run is refused)."""

    def __init__(self, policy: torch.nn.Module, examples: list[Example], config: TrainConfig = TrainConfig(),
                 val_examples: list[Example] | None = None, checkpoint: str | Path | None = None,
                 run: dict | None = None, device: str | torch.device = "cpu"):
        if not examples:
            raise ValueError("no training examples: collect demonstrations first (gem-lite collect)")
        self.device = torch.device(device)
        self.policy, self.examples, self.config, self.run = policy.to(self.device), examples, config, run
        self.val_examples = val_examples or []
        self.checkpoint = Path(checkpoint) if checkpoint else None
        self.optimizer = torch.optim.Adam(policy.parameters(), lr=config.lr)
        self.rng = np.random.default_rng(config.seed)
        self.step, self.history = 0, []

    # ----- loop ------------------------------------------------------------------------------
    def train(self, progress: bool = True) -> list[dict]:
        """Run until ``config.steps``; Ctrl-C writes a checkpoint first (then re-raises)."""
        cfg = self.config
        # Once the maps sharpen, softmax tails underflow to denormal floats and the correlation
        # backward gets 30-40x slower on x86 CPUs; flushing them to zero costs nothing here.
        torch.set_flush_denormal(True)
        bar = tqdm(total=cfg.steps, initial=self.step, desc="train", disable=not progress)
        running = None
        try:
            while self.step < cfg.steps:
                loss = self._train_step()
                running = loss if running is None else 0.95 * running + 0.05 * loss
                self.step += 1
                bar.update(1)
                bar.set_postfix(loss=f"{running:.3f}")
                record = {"step": self.step, "loss": loss}
                if cfg.val_every and self.val_examples and self.step % cfg.val_every == 0:
                    record["val_loss"] = self.validate()
                    bar.set_postfix(loss=f"{running:.3f}", val=f"{record['val_loss']:.3f}")
                self.history.append(record)
                if cfg.checkpoint_every and self.step % cfg.checkpoint_every == 0:
                    self.save()
        except KeyboardInterrupt:
            self.save()
            raise
        finally:
            bar.close()
        self.save()
        return self.history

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
            raise FloatingPointError(f"the loss became {loss.item()} at step {self.step + 1}; lower the learning "
                                     f"rate (now {self.config.lr}) or check the inputs for NaN")
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.grad_clip:
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.config.grad_clip)
        self.optimizer.step()
        return float(loss.item())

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

    # ----- checkpoints -----------------------------------------------------------------------
    def state(self) -> dict:
        return {"model": self.policy.state_dict(), "optimizer": self.optimizer.state_dict(),
                "config": asdict(self.config), "policy": self.policy.describe(), "step": self.step,
                "rng": self.rng.bit_generator.state, "history": self.history, "run": self.run}

    def save(self) -> Path | None:
        """Write the checkpoint atomically (no-op without a checkpoint path)."""
        if self.checkpoint is None:
            return None
        return atomic_torch_save(self.checkpoint, self.state())

    def resume(self, path: str | Path | None = None) -> bool:
        """Load model, optimiser, step, sampler state and history from a checkpoint, if it exists.
        Raises CheckpointMismatchError when it was made for another policy or backend."""
        path = Path(path) if path else self.checkpoint
        if path is None or not path.exists():
            return False
        state = torch.load(path, weights_only=True, map_location="cpu")
        for what, mine, theirs in (("model", self.policy.describe(), state.get("policy", {})),
                                   ("run", _comparable(self.run), _comparable(state.get("run")))):
            if mine != theirs:
                diff = {k: (theirs.get(k), mine.get(k)) for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k)}
                raise CheckpointMismatchError(f"checkpoint {path} does not match this {what}: (checkpoint, now) = "
                                              f"{diff}; use another checkpoint path or delete this one")
        self.policy.load_state_dict(state["model"])
        self.policy.to(self.device)
        self.optimizer.load_state_dict(state["optimizer"])
        self.step, self.history = int(state["step"]), list(state["history"])
        self.rng.bit_generator.state = state["rng"]
        return True


def _comparable(run: dict | None) -> dict:
    """The run record without its crop database (rebuilt on resume: equal values, new tensors)."""
    return {k: v for k, v in (run or {}).items() if k != "database"}


def learning_curve(history: list[dict], window: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """(steps, smoothed loss) for plotting: a moving average over ``window`` steps."""
    steps = np.array([h["step"] for h in history])
    loss = np.array([h["loss"] for h in history])
    if len(loss) < window:
        return steps, loss
    kernel = np.ones(window) / window
    return steps[window - 1:], np.convolve(loss, kernel, mode="valid")


__all__ = ["CheckpointMismatchError", "TrainConfig", "Trainer", "learning_curve"]
