"""``gem-lite clip-pretrain``: train tiny-sim from scratch on the kit's own renders, on a CPU.

Recipe (all in ``PretrainConfig``; the bundled checkpoint's values are in its model card):

1. Render ``n_scenes`` random scenes (``scenes.render_pool``) and cut object contexts from
   the top-down map and the three views; render ``n_eval_scenes`` more, never used for training.
2. Train a random-init tiny-sim (``tiny_clip.create``) with the CLIP loss, made multi-positive:
   captions of the same class in a batch are all correct (``clip_loss``). AdamW, linear warm-up
   then cosine decay to 0 over exactly ``steps`` steps (a step budget, not a time budget, so a seed
   gives the same model on any machine speed).
3. Evaluate zero-shot caption accuracy on the held-out crops, then save the pruned fp16 checkpoint
   and its model card atomically.

Resume: every ``checkpoint_every`` steps, on Ctrl-C and when ``max_minutes`` stops a run, the
training state (weights, AdamW moments, step, the batch sampler's generator, losses) is written to
``<out stem>_train_state.pt``; rerunning the same command with the same config continues from it
exactly (the scenes are re-rendered from the seed), and the finished run deletes it.

Recipes (``PRESETS``, ``--model``): "tiny-sim" is the bundled v1 checkpoint's; "tiny-sim-v2" trains
the 48 px architecture with kinds balanced in scenes and batches, lookalike kinds side by side in a
batch, two captions per crop, any-angle turns and a lighting scale (``V2``; measured against v1 in
``benchmarks/clip_v2_pilots.md``).
"""
from __future__ import annotations

import math
import os
import platform
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm.auto import tqdm

from ...config import ConfigBase, resolve_device
from ...errors import DataError, InputError
from ...io import atomic_torch_save, load_torch
from ...sim.shapes import SHAPE_NAMES
from .. import tiny_clip
from ..backends import OPENAI_MEAN, OPENAI_STD
from .data import (CLASS_COLOUR, CLASS_KIND, CLASSES, COLOR_NAMES, EMPTY_CLASS, N_CLASSES, OBJECT_KINDS, SOURCES,
                   UNSEEN_COLORS, BatchConfig, ContextPool, CropConfig, SceneConfig, eval_crops, eval_prompts,
                   sample_batch, vocabulary)


@dataclass(frozen=True)
class PretrainConfig(ConfigBase):
    """Everything that determines the trained model (saved into the checkpoint's meta).

    seed: scenes, crops, init and batch order. steps, batch_size: optimiser steps and crops per step.
    lr, warmup, weight_decay, betas: AdamW (decay on weight matrices only, never on the token
    table, so untouched token rows stay at their seeded init and need not be stored).
    n_scenes, n_eval_scenes: rendered training / held-out scenes. threads: torch CPU threads (1: on
    a 2-core machine shared with other work a second thread made steps 3-4x slower, waiting on the
    busy core; alone, two are faster, see ``V5``).
    table_seed: seed of the token table rows (see ``tiny_clip.base_token_table``).
    max_minutes: optional wall-clock safety cap; if hit, training stops early and the card says so.
    model: the architecture (``tiny_clip.model_names()``), also the backend name that loads it.
    scenes, crops, batch: the scene sampler, crop cutting / augmentation and batch drawing
    (``data.SceneConfig``, ``CropConfig``, ``BatchConfig``; the defaults are v1's).
    checkpoint_every: steps between training-state saves for resume (0: only on Ctrl-C / the cap).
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
    model: str = tiny_clip.MODEL_NAME
    scenes: SceneConfig = SceneConfig()
    crops: CropConfig = CropConfig()
    batch: BatchConfig = BatchConfig()
    checkpoint_every: int = 100

    def __post_init__(self):
        if self.model not in tiny_clip.model_names():
            raise InputError(f"PretrainConfig.model must be one of {tiny_clip.model_names()}, got {self.model!r} (--model)")
        for name in ("steps", "batch_size", "n_scenes", "n_eval_scenes", "threads"):
            if getattr(self, name) < 1:
                raise InputError(f"PretrainConfig.{name} must be at least 1, got {getattr(self, name)}")
        if self.batch.n_captions < 1:
            raise InputError(f"BatchConfig.n_captions must be at least 1, got {self.batch.n_captions}")


V2 = PretrainConfig(model="tiny-sim-v2", steps=2000, scenes=SceneConfig(balance=0.5),
                    crops=CropConfig(rotate=True, brightness=0.1),
                    batch=BatchConfig(balance=0.5, p_lookalike=0.3, n_captions=2))
"""tiny-sim v2's recipe, chosen by 400-step pilots on val scenes (``benchmarks/clip_v2_pilots.md``):
the 48 px input and lookalike neighbours with two captions helped; the any-angle turns and lighting
tied. One full run (``assets/tiny_sim_v2_clip.pt``) is about 24 CPU-min at one thread on a free core."""
V3 = replace(V2, model="tiny-sim-v3", steps=4000)
"""tiny-sim v3: v2's data recipe with a small ResNet image tower (open_clip's ``ModifiedResNet``,
48 px, width 24, one block per stage) instead of the ViT, and twice the steps. The 400-step pilots
(``benchmarks/clip_v2_pilots.md``) put it at 22.0 / 25.6 % on val crops against the ViT's 14.3 / 18.6
for less CPU per step (0.59 vs 0.67 CPU-s)."""
V4 = replace(V3, model="tiny-sim-v4", scenes=replace(V3.scenes, rope_heap=0.5, on_rod=0.5))
"""tiny-sim v4: v3 with two layouts its scenes lacked, found by looking at v3's maps on val scenes
(``benchmarks/clip_v2_pilots.md``): the rope piled up as align-rope starts (v3 had seen only laid-out
arcs; its "rope" map was lower on the heap than on the bare table) and rings threaded on a Hanoi
rod (v3 had seen rings only lying on the table)."""
V5 = replace(V3, model="tiny-sim-v5", threads=2, scenes=replace(V3.scenes, rope_heap=0.5, tower=1.0))
"""tiny-sim v5: v3 with v4's rope heaps and, instead of v4's rings on rods (3 of the 51 rings of its
200 scenes), every Hanoi side holding a tower of 1-3 disks: v3 read a blue disk on a yellow one as
green, and the tower alone lifted Hanoi's pick map on val from 65 to 100 %
(``benchmarks/clip_v2_pilots.md``). Two torch threads: 0.79 s per step against 1.20 with one on an
idle 2-core machine (the same file, session 18)."""
PRESETS: dict[str, PretrainConfig] = {tiny_clip.MODEL_NAME: PretrainConfig(), "tiny-sim-v2": V2, "tiny-sim-v3": V3,
                                      "tiny-sim-v4": V4, "tiny-sim-v5": V5}
"""``gem-lite clip-pretrain --model NAME`` starts from ``PRESETS[NAME]``; other flags override it."""


EVAL_SCENE_OFFSET = 1_000_000
"""Held-out scenes are scene indices EVAL_SCENE_OFFSET + i: never drawn for training."""


def clip_loss(image_emb: torch.Tensor, text_emb: torch.Tensor, classes: torch.Tensor,
              logit_scale: torch.Tensor, kind_only: torch.Tensor | None = None,
              text_classes: torch.Tensor | None = None) -> torch.Tensor:
    """Symmetric multi-positive InfoNCE (the CLIP loss when every class is unique in the batch).

    ============  ========  ==============================================
    image_emb     (B, D)    L2-normalised image embeddings
    text_emb      (T, D)    L2-normalised caption embeddings (T = B: row i pairs with image i)
    classes       (B,)      class id of image i; a caption of an equal id is a positive
    logit_scale   ()        exp of the learnt temperature
    kind_only     (T,)      bool, optional: caption j names only its kind ("the pentagon"), so it
                            is also a positive for image i of another class of the same kind
    text_classes  (T,)      class id of caption j; None: ``classes`` (one caption per image)
    returns       ()        mean of the image->text and text->image cross-entropies
    ============  ========  ==============================================
    """
    text_classes = classes if text_classes is None else text_classes
    logits = logit_scale * image_emb @ text_emb.T                  # (B, T), image i x caption j
    positive = classes[:, None] == text_classes[None, :]           # (B, T)
    if kind_only is not None:
        kind_of = torch.as_tensor(CLASS_KIND, device=classes.device)
        positive = positive | (kind_only[None, :] & (kind_of[classes][:, None] == kind_of[text_classes][None, :]))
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


STATE_FORMAT = "gem_lite.clip_pretrain_state/1"


def state_path(out: str | Path) -> Path:
    """The resume file of a run writing ``out``: assets/x.pt -> assets/x_train_state.pt."""
    out = Path(out)
    return out.with_name(out.stem + "_train_state.pt")


def _resumable(cfg: PretrainConfig) -> dict:
    """The config as a resume compares it: ``max_minutes`` may change between the two runs."""
    return {k: v for k, v in cfg.to_dict().items() if k != "max_minutes"}


def _load_state(path: Path, cfg: PretrainConfig, model, opt) -> tuple[int, list[float], dict, float | None]:
    """Restore weights and optimiser from a resume file -> (steps done, losses, sampler state,
    training seconds before it was written; None in a file from before they were kept)."""
    state = load_torch(path, "clip-pretrain resume file", "delete it to start the run from step 0")
    if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
        raise DataError(f"{path} is not a {STATE_FORMAT} file; delete it to start the run from step 0")
    if state["config"] != _resumable(cfg):
        mine, theirs = _resumable(cfg), state["config"]
        diff = {k: (theirs.get(k), mine.get(k)) for k in set(mine) | set(theirs) if theirs.get(k) != mine.get(k)}
        raise DataError(f"{path} was written by a run with another config, (file, now) = {diff}; rerun with the "
                        "file's settings to resume, or delete it to start anew")
    model.load_state_dict(state["model"])
    opt.load_state_dict(state["optimizer"])
    return int(state["step"]), list(state["losses"]), state["rng"], state.get("train_seconds")


def _save_state(path: Path, cfg: PretrainConfig, model, opt, step: int, losses: list[float], rng_state: dict,
                seconds: float | None) -> None:
    atomic_torch_save(path, {"format": STATE_FORMAT, "config": _resumable(cfg), "model": model.state_dict(),
                             "optimizer": opt.state_dict(), "step": step, "losses": losses, "rng": rng_state,
                             "train_seconds": seconds})


def train(model, pool: ContextPool, cfg: PretrainConfig, device: str = "cpu", progress: bool = True,
          resume: str | Path | None = None) -> dict:
    """Optimise ``model`` in place on ``pool``. Returns a log: steps done, losses, seconds
    (``train_seconds``: this part; ``total_train_seconds``: every part of a resumed run, None when
    its resume file predates them).

    resume: a resume file (``state_path``); if it exists the run continues from it, and it is
    written every ``cfg.checkpoint_every`` steps, on Ctrl-C (the state of the last finished step)
    and when ``cfg.max_minutes`` stops the run. The batch of step t is a function of the seed and t
    alone, so an interrupted and resumed run draws the same batches as an uninterrupted one.
    """
    rng = np.random.default_rng([cfg.seed, 1])
    tokenizer = tiny_clip.tokenizer(cfg.model)
    size = model.visual.image_size
    size = size[0] if isinstance(size, (tuple, list)) else size
    opt = torch.optim.AdamW(param_groups(model, cfg.weight_decay), lr=cfg.lr, betas=cfg.betas, eps=1e-6)
    resume = Path(resume) if resume is not None else None
    first, losses, earlier = 0, [], 0.0  # earlier: training seconds of the parts before a resume
    if resume is not None and resume.exists():
        first, losses, rng.bit_generator.state, earlier = _load_state(resume, cfg, model, opt)
    model.train()
    start, stopped_early, step = time.perf_counter(), False, first

    def seconds() -> float | None:  # training time of every part so far; None: an earlier part's is unknown
        return None if earlier is None else earlier + time.perf_counter() - start

    sampler = rng.bit_generator.state  # the generator as of ``step`` finished steps (saved on Ctrl-C)
    bar = tqdm(total=cfg.steps, initial=first, desc=f"clip-pretrain {cfg.model}", disable=not progress)
    try:
        while step < cfg.steps:
            if cfg.max_minutes is not None and time.perf_counter() - start > 60 * cfg.max_minutes:
                stopped_early = True
                break
            for group in opt.param_groups:
                group["lr"] = lr_at(step, cfg)
            images, captions, classes, kind_only = sample_batch(pool, rng, cfg.batch_size, size, OPENAI_MEAN,
                                                                OPENAI_STD, cfg.crops, cfg.batch)
            img = F.normalize(model.encode_image(images.to(device)), dim=-1)
            txt = encode_captions(model, tokenizer, captions)
            loss = clip_loss(img, txt, classes.to(device), model.logit_scale.exp(), kind_only.to(device),
                             classes.repeat_interleave(cfg.batch.n_captions).to(device))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            # From the update to the bookkeeping a Ctrl-C (a few microseconds) would resume one step off.
            opt.step()
            with torch.no_grad():
                model.logit_scale.clamp_(0, math.log(100))
            losses.append(loss.item())
            step, sampler = step + 1, rng.bit_generator.state
            bar.update(1)
            if step % 20 == 0:
                bar.set_postfix(loss=f"{np.mean(losses[-20:]):.3f}")
            if resume is not None and cfg.checkpoint_every and step % cfg.checkpoint_every == 0 and step < cfg.steps:
                _save_state(resume, cfg, model, opt, step, losses, sampler, seconds())
    except KeyboardInterrupt:
        if resume is not None:
            _save_state(resume, cfg, model, opt, step, losses[:step], sampler, seconds())
            print(f"clip-pretrain interrupted at step {step}: rerun the same command to resume from {resume}")
        raise
    finally:
        bar.close()
    if stopped_early and resume is not None:
        _save_state(resume, cfg, model, opt, step, losses, sampler, seconds())
    model.eval()
    return {"steps_done": len(losses), "final_loss": float(np.mean(losses[-50:])) if losses else float("nan"),
            "train_seconds": time.perf_counter() - start, "stopped_early": stopped_early,
            "resumed_from_step": first, "total_train_seconds": seconds()}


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


TASK_KINDS: dict[str, tuple[str, ...]] = {
    "put-block-in-bowl": ("block", "bowl"),
    "stack-block-pyramid-seq": ("block", "stand tile"),
    "towers-of-hanoi-seq": ("ring", "hanoi side"),
    "packing-boxes-pairs": ("block", "box"),
    "assembling-kits-seq": tuple(k.name for k in OBJECT_KINDS if k.name in SHAPE_NAMES or k.name.endswith(" hole")),
    "packing-shapes": tuple(k.name for k in OBJECT_KINDS if k.name in SHAPE_NAMES) + ("box",),
    "pick-object-part-in-box": ("block", "mug", "mug handle", "box"),
    "separating-piles": ("pile", "square"),
    "align-rope": ("rope", "square"),
}
"""The object kinds each task's scenes hold (the bodies ``gem_lite.sim.tasks`` registers), for the
"kind right among the kinds present in a task" accuracy; evaluation only, never training."""


def _kind_in_task(scores: np.ndarray, truth: np.ndarray) -> dict:
    """Per task: of the crops of its kinds, the share whose best prompt among its kinds' classes
    has the right kind. scores (N, K) cosines, truth (N,) classes."""
    out = {}
    for task, names in TASK_KINDS.items():
        kinds = [k for k, kind in enumerate(OBJECT_KINDS) if kind.name in names]
        prompts = np.flatnonzero(np.isin(CLASS_KIND[:N_CLASSES], kinds))
        sel = np.isin(CLASS_KIND[truth], kinds)
        pred = prompts[scores[sel][:, prompts].argmax(1)] if sel.any() else np.zeros(0, np.int64)
        out[f"kind_in_task/{task}"] = float((CLASS_KIND[pred] == CLASS_KIND[truth[sel]]).mean()) if sel.any() \
            else float("nan")
    return out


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
    return {"block_bowl": block_bowl, "label_in_kind": label_in_kind, **_kind_in_task(scores, truth)}


EXTRACTOR_CROPS = CropConfig(p_fixed=1.0, jitter=0.25)
"""The relevancy extractor's crops: fixed p (top-down 32, views 24) within half a stride of the object."""


def pretrain(cfg: PretrainConfig = PretrainConfig(), out: str | Path | None = None, device: str | None = None,
             progress: bool = True, write: bool = True) -> dict:
    """Render, train, evaluate and (if ``write``) save checkpoint + model card. Returns the meta dict."""
    from ..backends import BACKENDS, ClipBackend
    from .scenes import render_pool

    if cfg.model not in BACKENDS:  # checked now: the evaluation after training loads it as a backend
        raise InputError(f"model {cfg.model!r} has a config but no backend entry; add it to "
                         "gem_lite.clip.backends.BACKENDS (name, description, checkpoint) before training")
    out = Path(out) if out is not None else BACKENDS[cfg.model].checkpoint
    device = resolve_device(device)
    torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    pool = render_pool(cfg.n_scenes, cfg.seed, cfg.scenes, progress=progress)
    held_out = render_pool(cfg.n_eval_scenes, cfg.seed, cfg.scenes, progress=progress, first_scene=EVAL_SCENE_OFFSET)
    render_s = time.perf_counter() - t0
    model = tiny_clip.create(cfg.seed, cfg.table_seed, cfg.model).to(device)
    resume = state_path(out) if write else None
    log = train(model, pool, cfg, device, progress, resume)  # Ctrl-C: only the resume file is written
    backend = ClipBackend(cfg.model, model, tiny_clip.tokenizer(cfg.model), BACKENDS[cfg.model], device)
    metrics = {"mixed": evaluate(backend, held_out, cfg.seed),
               "extractor": evaluate(backend, held_out, cfg.seed, EXTRACTOR_CROPS)}
    meta = {"config": {**asdict(cfg), "betas": list(cfg.betas)}, "model_name": cfg.model, **log, "render_seconds": render_s,
            "total_seconds": time.perf_counter() - t0, "n_train_contexts": len(pool),
            "n_heldout_contexts": len(held_out), "metrics": metrics, "mean": list(OPENAI_MEAN),
            "std": list(OPENAI_STD), "load_average": list(os.getloadavg()), "torch": str(torch.__version__),
            "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, device {device}",
            "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}
    if write:
        tiny_clip.save(out, model, vocabulary=vocabulary(), table_seed=cfg.table_seed, meta=meta, name=cfg.model)
        from .model_card import write_model_card

        write_model_card(out, meta)
        if not log["stopped_early"]:
            resume.unlink(missing_ok=True)
    return meta
