"""``gem-lite clip-pretrain``: train tiny-sim from scratch on the kit's own renders, on a CPU.

Recipe (all in ``PretrainConfig``; the bundled checkpoint's values are in its model card):

1. Render ``n_scenes`` random scenes (``scenes.render_pool``) and cut object contexts from
   the top-down map and the three views; render ``n_eval_scenes`` more, never used for training.
2. Train a random-init tiny-sim (``tiny_clip.create``) with the CLIP loss, made multi-positive:
   captions of the same class in a batch are all correct (``clip_loss``). AdamW, linear warm-up
   then cosine decay to 0 over exactly ``steps`` steps (a step budget, not a time budget, so a seed
   gives the same model on any machine speed).
3. Evaluate zero-shot caption accuracy on the held-out crops, then save the pruned fp16 checkpoint
   and its model card atomically. Ctrl-C stops cleanly and writes nothing.
"""
from __future__ import annotations

import math
import os
import platform
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm.auto import tqdm

from ...config import ASSETS_DIR, ConfigBase, resolve_device
from .. import tiny_clip
from ..backends import OPENAI_MEAN, OPENAI_STD
from .data import (CLASS_COLOUR, CLASS_KIND, CLASSES, COLOR_NAMES, EMPTY_CLASS, N_CLASSES, OBJECT_KINDS, SOURCES,
                   UNSEEN_COLORS, ContextPool, CropConfig, eval_crops, eval_prompts, sample_batch,
                   vocabulary)


@dataclass(frozen=True)
class PretrainConfig(ConfigBase):
    """Everything that determines the trained model (saved into the checkpoint's meta).

    seed: scenes, crops, init and batch order. steps, batch_size: optimiser steps and crops per step.
    lr, warmup, weight_decay, betas: AdamW (decay on weight matrices only, never on the token
    table, so untouched token rows stay at their seeded init and need not be stored).
    n_scenes, n_eval_scenes: rendered training / held-out scenes. threads: torch CPU threads (1: on
    the shared 2-core machine a second thread made steps 3-4x slower, waiting on the busy core).
    table_seed: seed of the token table rows (see ``tiny_clip.base_token_table``).
    max_minutes: optional wall-clock safety cap; if hit, training stops early and the card says so.
    """

    seed: int = 0
    steps: int = 500
    batch_size: int = 128
    lr: float = 2e-3
    warmup: int = 80
    weight_decay: float = 0.05
    betas: tuple[float, float] = (0.9, 0.98)
    n_scenes: int = 200
    n_eval_scenes: int = 40
    threads: int = 1
    table_seed: int = 0
    max_minutes: float | None = None


EVAL_SCENE_OFFSET = 1_000_000
"""Held-out scenes are scene indices EVAL_SCENE_OFFSET + i: never drawn for training."""


def clip_loss(image_emb: torch.Tensor, text_emb: torch.Tensor, classes: torch.Tensor,
              logit_scale: torch.Tensor, kind_only: torch.Tensor | None = None) -> torch.Tensor:
    """Symmetric multi-positive InfoNCE (the CLIP loss when every class is unique in the batch).

    ============  ========  ==============================================
    image_emb     (B, D)    L2-normalised image embeddings
    text_emb      (B, D)    L2-normalised caption embeddings, row i pairs with image i
    classes       (B,)      class id of pair i; equal ids are all positives
    logit_scale   ()        exp of the learnt temperature
    kind_only     (B,)      bool, optional: caption j names only its kind ("the pentagon"), so it
                            is also a positive for image i of another class of the same kind
    returns       ()        mean of the image->text and text->image cross-entropies
    ============  ========  ==============================================
    """
    logits = logit_scale * image_emb @ text_emb.T                  # (B, B), image i x caption j
    positive = classes[:, None] == classes[None, :]                # (B, B)
    if kind_only is not None:
        kind = torch.as_tensor(CLASS_KIND, device=classes.device)[classes]
        positive = positive | (kind_only[None, :] & (kind[:, None] == kind[None, :]))
    positive = positive.float()
    loss_i = -(positive / positive.sum(1, keepdim=True) * F.log_softmax(logits, dim=1)).sum(1).mean()
    loss_t = -(positive.T / positive.T.sum(1, keepdim=True) * F.log_softmax(logits.T, dim=1)).sum(1).mean()
    return (loss_i + loss_t) / 2


def param_groups(model: torch.nn.Module, weight_decay: float) -> list[dict]:
    """AdamW groups: decay on >= 2-D weights except embeddings; none on the rest."""
    decay, no_decay = [], []
    for name, prm in model.named_parameters():
        skip = prm.ndim < 2 or "embedding" in name or "token" in name or name.endswith("logit_scale")
        (no_decay if skip else decay).append(prm)
    return [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]


def lr_at(step: int, cfg: PretrainConfig) -> float:
    """Linear warm-up over ``warmup`` steps, then cosine from ``lr`` to 0 at ``steps``."""
    if step < cfg.warmup:
        return cfg.lr * (step + 1) / cfg.warmup
    t = (step - cfg.warmup) / max(1, cfg.steps - cfg.warmup)
    return 0.5 * cfg.lr * (1 + math.cos(math.pi * min(1.0, t)))


def encode_captions(model, tokenizer, captions: list[str]) -> torch.Tensor:
    """(B, D) L2-normalised text embeddings; each distinct caption goes through the tower once."""
    unique = sorted(set(captions))
    emb = F.normalize(model.encode_text(tokenizer(unique)), dim=-1)  # (U, D)
    index = torch.as_tensor([unique.index(c) for c in captions])
    return emb[index]


def train(model, pool: ContextPool, cfg: PretrainConfig, device: str = "cpu", progress: bool = True) -> dict:
    """Optimise ``model`` in place on ``pool``. Returns a log: steps done, losses, seconds."""
    rng = np.random.default_rng([cfg.seed, 1])
    tokenizer = tiny_clip.tokenizer()
    size = model.visual.image_size
    size = size[0] if isinstance(size, (tuple, list)) else size
    opt = torch.optim.AdamW(param_groups(model, cfg.weight_decay), lr=cfg.lr, betas=cfg.betas, eps=1e-6)
    model.train()
    losses, start, stopped_early = [], time.perf_counter(), False
    bar = tqdm(range(cfg.steps), desc="clip-pretrain", disable=not progress)
    for step in bar:
        if cfg.max_minutes is not None and time.perf_counter() - start > 60 * cfg.max_minutes:
            stopped_early = True
            break
        for group in opt.param_groups:
            group["lr"] = lr_at(step, cfg)
        images, captions, classes, kind_only = sample_batch(pool, rng, cfg.batch_size, size, OPENAI_MEAN, OPENAI_STD)
        img = F.normalize(model.encode_image(images.to(device)), dim=-1)
        txt = encode_captions(model, tokenizer, captions)
        loss = clip_loss(img, txt, classes.to(device), model.logit_scale.exp(), kind_only.to(device))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        with torch.no_grad():
            model.logit_scale.clamp_(0, math.log(100))
        losses.append(loss.item())
        if step % 20 == 0:
            bar.set_postfix(loss=f"{np.mean(losses[-20:]):.3f}")
    model.eval()
    return {"steps_done": len(losses), "final_loss": float(np.mean(losses[-50:])) if losses else float("nan"),
            "train_seconds": time.perf_counter() - start, "stopped_early": stopped_early}


@torch.no_grad()
def evaluate(backend, pool: ContextPool, seed: int = 0, crop_cfg: CropConfig = CropConfig()) -> dict:
    """Zero-shot top-1 over the N_CLASSES prompts (``eval_prompts``: "a {colour} {kind}", "the
    lightest brown block", "the pentagon hole", ...) on one fixed-seed crop per held-out object
    context. Returns accuracies overall, by colour split (colour-labelled kinds only), by source,
    per colour and per kind, plus ``n`` (number of crops)."""
    crops, truth = eval_crops(pool, seed, crop_cfg)
    source = np.asarray([pool.source[i] for i in range(len(pool)) if pool.classes[i] != EMPTY_CLASS])
    text = backend.encode_text(eval_prompts())                        # (K, D)
    emb_images = backend.encode_images(crops)                         # (N, D)
    pred = (emb_images @ text.T).argmax(1).numpy()                    # (N,)
    ok = pred == truth
    colour_t, colour_p = CLASS_COLOUR[truth], CLASS_COLOUR[pred]
    kind_t, kind_p = CLASS_KIND[truth], CLASS_KIND[pred]
    coloured = colour_t >= 0
    unseen = np.isin(colour_t, [COLOR_NAMES.index(c) for c in UNSEEN_COLORS])

    def acc(mask) -> float:
        return float(ok[mask].mean()) if mask.any() else float("nan")

    out = {"n": int(ok.size), "n_classes": N_CLASSES, "all": acc(np.ones_like(ok)),
           "seen_colours": acc(coloured & ~unseen), "unseen_colours": acc(unseen),
           "top_down": acc(source == 0), "views": acc(source > 0),
           "colour_only": float((colour_t == colour_p)[coloured].mean()) if coloured.any() else float("nan"),
           "kind_only": float((kind_t == kind_p).mean())}
    out.update(_within_group(emb_images, text, truth))
    for s, name in enumerate(SOURCES):
        out[f"source/{name}"] = acc(source == s)
    for c, name in enumerate(COLOR_NAMES):
        out[f"colour/{name}"] = acc(colour_t == c)
    for k, kind in enumerate(OBJECT_KINDS):
        out[f"kind/{kind.name}"] = acc(kind_t == k)
        out[f"n_kind/{kind.name}"] = int((kind_t == k).sum())
    return out


BLOCK_BOWL_CLASSES = tuple(k for k, (_, kind) in enumerate(CLASSES) if OBJECT_KINDS[kind].name in ("block", "bowl"))
"""The 22 classes of put-block-in-bowl: the previous checkpoint's whole task, kept as a regression metric."""


def _within_group(images, text, truth: np.ndarray) -> dict:
    """Accuracies with fewer prompts, as a task's scene poses the question.

    images (N, D), text (K, D) embeddings; truth (N,) classes. "block_bowl": block and bowl crops
    against only the 22 block/bowl prompts (comparable with the 2-kind checkpoint); "label_in_kind":
    every crop against the prompts of its own kind only (which colour or shade, the kind given:
    a task's distractors are mostly the same object in other colours).
    """
    scores = (images @ text.T).numpy()                                # (N, K)
    bb = np.asarray(BLOCK_BOWL_CLASSES)
    sel = np.isin(truth, bb)
    block_bowl = float((bb[scores[sel][:, bb].argmax(1)] == truth[sel]).mean()) if sel.any() else float("nan")
    same_kind = CLASS_KIND[:N_CLASSES][None, :] == CLASS_KIND[truth][:, None]   # (N, K)
    label_in_kind = float((np.where(same_kind, scores, -np.inf).argmax(1) == truth).mean())
    return {"block_bowl": block_bowl, "label_in_kind": label_in_kind}


EXTRACTOR_CROPS = CropConfig(p_fixed=1.0, jitter=0.25)
"""The relevancy extractor's crops: fixed p (top-down 32, views 24) within half a stride of the object."""


def pretrain(cfg: PretrainConfig = PretrainConfig(), out: str | Path | None = None, device: str | None = None,
             progress: bool = True, write: bool = True) -> dict:
    """Render, train, evaluate and (if ``write``) save checkpoint + model card. Returns the meta dict."""
    from ..backends import BACKENDS, ClipBackend
    from .scenes import render_pool

    out = Path(out) if out is not None else ASSETS_DIR / "tiny_sim_clip.pt"
    device = resolve_device(device)
    torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    pool = render_pool(cfg.n_scenes, cfg.seed, progress=progress)
    held_out = render_pool(cfg.n_eval_scenes, cfg.seed, progress=progress, first_scene=EVAL_SCENE_OFFSET)
    render_s = time.perf_counter() - t0
    model = tiny_clip.create(cfg.seed, cfg.table_seed).to(device)
    try:
        log = train(model, pool, cfg, device, progress)
    except KeyboardInterrupt:
        print("clip-pretrain interrupted: nothing was written")
        raise
    backend = ClipBackend("tiny-sim", model, tiny_clip.tokenizer(), BACKENDS["tiny-sim"], device)
    metrics = {"mixed": evaluate(backend, held_out, cfg.seed),
               "extractor": evaluate(backend, held_out, cfg.seed, EXTRACTOR_CROPS)}
    meta = {"config": {**asdict(cfg), "betas": list(cfg.betas)}, **log, "render_seconds": render_s,
            "total_seconds": time.perf_counter() - t0, "n_train_contexts": len(pool),
            "n_heldout_contexts": len(held_out), "metrics": metrics, "mean": list(OPENAI_MEAN),
            "std": list(OPENAI_STD), "load_average": list(os.getloadavg()), "torch": str(torch.__version__),
            "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, device {device}",
            "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}
    if write:
        tiny_clip.save(out, model, vocabulary=vocabulary(), table_seed=cfg.table_seed, meta=meta)
        from .model_card import write_model_card

        write_model_card(out, meta)
    return meta
