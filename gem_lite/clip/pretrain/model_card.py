"""The tiny-sim model card: markdown written beside the checkpoint from the numbers of its own run.

Generated, never hand-edited, so the card cannot drift from the checkpoint it describes.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

from ...io import atomic_write_bytes
from ...sim.shapes import SHAPE_NAMES
from ..tiny_clip import create, model_config
from .data import COLOR_NAMES, N_CLASSES, OBJECT_KINDS, UNSEEN_COLORS, eval_prompts, vocabulary


def card_path(checkpoint: str | Path) -> Path:
    """assets/tiny_sim_clip.pt -> assets/tiny_sim_clip_MODEL_CARD.md"""
    checkpoint = Path(checkpoint)
    return checkpoint.with_name(checkpoint.stem + "_MODEL_CARD.md")


def _pct(x: float) -> str:
    return "n/a" if x != x else f"{100 * x:.1f} %"


def _kind_rows(m: dict, e: dict) -> str:
    """One markdown table row per object kind: labels, held-out crops, accuracy (both crop modes)."""
    rows = []
    for kind in OBJECT_KINDS:
        labels = "11 colours" if kind.labels == tuple(COLOR_NAMES) else ", ".join(repr(x) for x in kind.labels)
        key = "kind/" + kind.name
        rows.append(f"| {kind.name} | {labels} | {m.get('n_kind/' + kind.name, 0)} | {_pct(m[key])} | {_pct(e[key])} |")
    return "\n".join(rows)


def _task_rows(m: dict, e: dict) -> str:
    """One markdown table row per task of ``train.TASK_KINDS`` (absent from cards of older runs)."""
    keys = sorted(k for k in m if k.startswith("kind_in_task/"))
    return "\n".join(f"| {k.split('/', 1)[1]} | {_pct(m[k])} | {_pct(e.get(k, float('nan')))} |" for k in keys) \
        or "| (not measured by this run) | n/a | n/a |"


def _recipe_changes(cfg: dict) -> str:
    """One sentence on the settings a recipe changes from v1's defaults ("" for v1 itself)."""
    scenes, crops, batch = cfg.get("scenes", {}), cfg.get("crops", {}), cfg.get("batch", {})
    parts = []
    if scenes.get("balance"):
        parts.append(f"scene kinds drawn with weight ** {1 - scenes['balance']:g} (more shapes and holes)")
    if batch.get("balance"):
        parts.append(f"batch kinds drawn with weight ** {1 - batch['balance']:g}")
    if batch.get("p_lookalike"):
        parts.append(f"with chance {batch['p_lookalike']:g} a sample's kind is a lookalike of the previous "
                     "sample's (`data.LOOKALIKES`: block / square / tile / box, a shape and its hole, the letters)")
    if batch.get("n_captions", 1) > 1:
        parts.append(f"{batch['n_captions']} captions per crop, all positives")
    if crops.get("rotate"):
        parts.append("any-angle turns instead of 90-degree ones")
    if crops.get("brightness"):
        parts.append(f"a lighting scale U(1 -/+ {crops['brightness']:g}) per crop")
    if scenes.get("rope_heap"):
        parts.append(f"with chance {scenes['rope_heap']:g} a rope lies piled up as align-rope starts")
    if scenes.get("on_rod"):
        parts.append(f"with chance {scenes['on_rod']:g} a ring is threaded on a Hanoi rod in the scene")
    if scenes.get("tower"):
        parts.append(f"with chance {scenes['tower']:g} a Hanoi side holds a tower of 1-3 disks")
    for where, sampler in (("scene", scenes), ("batch", batch)):
        if sampler.get("kind_weights"):
            named = ", ".join(f"{kind} {weight:g}" for kind, weight in sampler["kind_weights"])
            parts.append(f"{where} kind weights replaced: {named}")
    return ("\n- Changes from the v1 recipe: " + "; ".join(parts) + ".") if parts else ""


def _image_tower(vision: dict) -> str:
    """The image tower in words: a ViT's patches and layers or a ResNet's stages (open_clip's two kinds)."""
    px = vision["image_size"]
    if isinstance(vision["layers"], (list, tuple)):  # open_clip builds a ModifiedResNet from per-stage depths
        return (f"ResNet (open_clip's `ModifiedResNet`: 3-conv stem, {len(vision['layers'])} stages of "
                f"{'/'.join(map(str, vision['layers']))} bottleneck blocks, attention pooling), {px} x {px} input, "
                f"width {vision['width']}")
    patch = vision["patch_size"]
    return (f"ViT, {px} x {px} input, patch {patch} ({(px // patch) ** 2} tokens), width {vision['width']}, "
            f"{vision['layers']} layers")


def _parameters(name: str) -> str:
    model = create(name=name)
    total = sum(p.numel() for p in model.parameters()) / 1e6
    table = model.token_embedding.weight.numel() / 1e6
    return f"{total:.1f} M parameters ({table:.1f} M in the token table, almost all untrained)"


def render_card(meta: dict, checkpoint: Path) -> str:
    """Markdown text of the card for ``meta`` (as returned by ``train.pretrain``)."""
    cfg, m, e = meta["config"], meta["metrics"]["mixed"], meta["metrics"]["extractor"]
    name = meta.get("model_name", "tiny-sim")
    vision = model_config(name)["vision_cfg"]
    px = vision["image_size"]
    size_mb = checkpoint.stat().st_size / 1e6 if checkpoint.is_file() else float("nan")
    sha = hashlib.sha256(checkpoint.read_bytes()).hexdigest() if checkpoint.is_file() else "n/a"
    weakest = ", ".join(sorted(COLOR_NAMES, key=lambda c: m["colour/" + c])[:3])
    colours = " ".join(f"{c} {_pct(m['colour/' + c])}" for c in COLOR_NAMES)
    load = ", ".join(f"{x:.1f}" for x in meta["load_average"])
    early = (" **Stopped early by the --minutes cap**: fewer steps than configured."
             if meta.get("stopped_early") else "")
    resumed, total = "", meta.get("total_train_seconds")
    if meta.get("resumed_from_step") and total is None:
        resumed = (f" of the last part (the run was resumed at step {meta['resumed_from_step']}; the earlier part's "
                   "time is not in the checkpoint)")
    elif meta.get("resumed_from_step"):
        resumed = (f" (the run was resumed at step {meta['resumed_from_step']}: training is summed over its parts, "
                   "rendering and total are of the last part)")
    train_min = (meta["train_seconds"] if total is None else total) / 60
    rows = "\n".join(f"| {name} | {_pct(m.get(key, float('nan')))} | {_pct(e.get(key, float('nan')))} |" for name, key in [
        ("all classes", "all"), ("seen colours (TRAIN_COLORS)", "seen_colours"),
        (f"unseen colours ({', '.join(UNSEEN_COLORS)})", "unseen_colours"), ("top-down map", "top_down"),
        ("camera views (front, left, right)", "views"), ("colour right (object ignored)", "colour_only"),
        ("object kind right (colour ignored)", "kind_only"),
        ("colour / shade right, the kind given (prompts of its own kind only)", "label_in_kind"),
        ("blocks and bowls, 22 block/bowl prompts only (the previous checkpoint's whole task)", "block_bowl")])
    shapes = [k.name for k in OBJECT_KINDS if k.name in SHAPE_NAMES]
    holes = [k.name for k in OBJECT_KINDS if k.name.endswith(" hole")]
    kinds = ", ".join(k.name for k in OBJECT_KINDS if k.name not in shapes + holes)
    kinds += f"; {len(shapes)} kitting shapes ({', '.join(shapes)}); {len(holes)} kit holes"
    n_classes = m.get("n_classes", N_CLASSES)
    return f"""# Model card: {name} (`{checkpoint.name}`)

**Not CLIP.** A CLIP-*architecture* model (open_clip's own `CLIP` class and `SimpleTokenizer`,
config `gem_lite/clip/model_configs/{name}.json`) trained **from scratch** by
`gem-lite clip-pretrain` on crops of the kit's own pybullet renders. It knows
{len(COLOR_NAMES)} colour words, the stands' brown shades and {len(OBJECT_KINDS)} object kinds of the registered
tasks ({kinds}): {n_classes} classes, nothing else. It exists so that the relevancy pipeline runs offline; with network access, switch the
backend to a real CLIP (`load_backend("ViT-B-32/openai")`).

## Model
- Image: {_image_tower(vision)}. Text: context 16 tokens, width 128,
  3 layers. Joint embedding 128. {_parameters(name)}.
- File: fp16, {size_mb:.1f} MB, sha256 `{sha}`. The token-table rows training never touched are
  regenerated from `table_seed` = {cfg['table_seed']} instead of stored (see `clip/tiny_clip.py`).
- Input normalisation: OpenAI CLIP mean/std; any crop is squashed to {px} x {px} (bilinear, antialiased).

## Training recipe
- Data: {cfg['n_scenes']} random scenes (seed {cfg['seed']}) of 4-10 objects of the kinds of
  `clip.pretrain.data.OBJECT_KINDS` (drawn by weight: blocks and bowls 2, the 18 kitting shapes 0.3 each,
  the 20 kit holes 0.1 each, every other kind 1) in all 11 benchmark colours (stand tiles in their
  fixed brown shades, kit holes dark grey on a brown plate piece, blocks sometimes resting in bowls),
  built by `clip.pretrain.objects` from the tasks' own asset functions and rendered by `gem_lite.sim`
  from the three RealSense views (240 x 320) and fused top-down (320 x 160), UR5 arm in view;
  {meta['n_train_contexts']} object/part/table context windows from all four sources (a mug's handle
  is its own part context: the mug pixels beyond its 3 cm radius along the handle's axis). Each step
  draws a kind by weight, then a class, cuts a fresh jittered square crop per sample (0.7-2.6 x the
  object's extent, or the extractor's p = 32 top-down / 24 in the views), random flips and 90-degree
  turns, and draws a caption from that kind's templates ("a {{c}} {{o}}", "the handle of the {{c}} mug",
  "put the block on the {{c}} block", "pack the {{o}}", ...); 8 % bare-table crops ("the table").{_recipe_changes(cfg)}
- Loss: symmetric multi-positive InfoNCE (same-class captions are all positives; a caption that
  names the kind but no colour, e.g. "the pentagon", is a positive for every class of its kind),
  learnt temperature.
- Optimiser: AdamW lr {cfg['lr']}, betas {tuple(cfg['betas'])}, weight decay {cfg['weight_decay']} on weight
  matrices only, {cfg['warmup']} warm-up steps then cosine to 0; batch {cfg['batch_size']};
  {meta['steps_done']} of {cfg['steps']} steps.{early}
- Time{resumed}: rendering {meta['render_seconds'] / 60:.1f} min, training {train_min:.1f} min, total
  {meta['total_seconds'] / 60:.1f} min, with {cfg['threads']} torch thread(s) on {meta['machine']},
  load average {load} (1/5/15 min) at the end, shared with other jobs (an idle machine is faster).
  torch {meta['torch']}, {meta['date_utc']} UTC. Final training loss {meta['final_loss']:.3f}.
- Reproduce: `gem-lite clip-pretrain --model {name} --seed {cfg['seed']} --steps {cfg['steps']} --n-scenes {cfg['n_scenes']}
  --threads {cfg['threads']}` (or `python -m gem_lite.cli clip-pretrain ...`). The same
  seed gives the same scenes, crops, captions and init; float results can differ slightly across
  CPUs, thread counts and torch builds, so re-check the numbers below after retraining.

## Measured accuracy (held-out scenes)
Zero-shot top-1 over all {n_classes} class prompts ("{eval_prompts()[0]}", "the lightest brown block",
"the pentagon hole", "the red mug handle", ...) on {m['n']} object crops from {cfg['n_eval_scenes']} scenes
never used in training (chance {100 / n_classes:.1f} %). "training-like crops": jittered object-relative or
fixed-p crops as in training; "extractor crops": fixed p = 32 (top-down) / 24 (views) within a
quarter crop of the object centre, as the relevancy extractor's best crop sees it.

| subset | training-like crops | extractor crops |
|---|---|---|
{rows}

Per object kind (held-out crops of that kind; {n_classes}-way, so a miss may be the right object in
the wrong colour):

| kind | labels | crops | training-like crops | extractor crops |
|---|---|---|---|---|
{_kind_rows(m, e)}

Per task: the kind right among the kinds that task's scenes hold (`train.TASK_KINDS`; prompts of
those kinds' classes only):

| task | training-like crops | extractor crops |
|---|---|---|
{_task_rows(m, e)}

Per colour (training-like crops): {colours}. Weakest: {weakest}.
"Unseen colours" are unseen by the robot demos only: tiny-sim is trained on all 11 colours, like
internet CLIP knows colours the demos never show.

## What it cannot do
- **Unknown words.** Its vocabulary is {len(vocabulary())} words: {', '.join(vocabulary())}.
  Any other word ("banana", "hammer", "then") maps to untrained embedding rows, and the relevancy
  map for it is meaningless. Some known words are not *grounded*: the spatial words of align-rope
  ("front", "back", "left", "right", "tip", "corner") and of kit holes ("top", "bottom") appear in
  captions, but crops are turned and flipped at random, so they cannot mean a direction. `ClipBackend.unknown_words(text)` lists such words; the relevancy code warns.
- **Telling its {len(OBJECT_KINDS)} object kinds apart.** From a {px} px crop the kind is right only
  {_pct(m['kind_only'])} of the time: similar footprints (a block, the square shape, a stand tile, a
  box seen from above; the 18 shapes and 20 holes) are confused. Within a task's scene, where the
  distractors are mostly the same kind in other colours, the colour or shade is right
  {_pct(m.get('label_in_kind', float('nan')))} of the time (the kind given).
- **Long or spatial sentences.** Context is 16 BPE tokens (longer text is truncated). It was
  trained on short object phrases; relations ("the block left of the bowl"), counts and negation
  are not understood.
- **Photos or other renderers.** It has only seen flat-shaded TinyRenderer images of these
  primitives on the dark benchmark table; real images, textures and other objects are out of
  distribution.
- **Dense per-token features.** Trained on pooled {px} px crops only: use crop relevancy, not
  MaskCLIP-style dense tokens.
- Retrain (`gem-lite clip-pretrain`) whenever tasks add object kinds or the renderer changes.
"""


def write_model_card(checkpoint: str | Path, meta: dict) -> Path:
    """Write the card beside ``checkpoint`` atomically; returns its path."""
    path = card_path(checkpoint)
    return atomic_write_bytes(path, render_card(meta, Path(checkpoint)).encode())
