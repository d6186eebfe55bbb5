"""tiny-sim: a CLIP-*architecture* model (open_clip's own classes) small enough to train on a CPU.

Each architecture is an ordinary open_clip config, ``model_configs/<name>.json``, registered with
open_clip under its file name: ``"tiny-sim"`` (v1, the first bundled checkpoint, table below),
``"tiny-sim-v2"`` (48 x 48 input, 6 x 6 = 36 patch tokens, otherwise the same) and ``"tiny-sim-v3"``
(the default backend: open_clip's ``ModifiedResNet`` image tower at 48 px, width 24, one bottleneck
per stage; the same text tower). Registration
matters: ``open_clip.get_tokenizer`` looks the name up to choose the context length, and for an
unknown name it silently falls back to 77. Every function takes the architecture ``name``
(default v1), and a checkpoint records its own, so an old v1 file keeps loading as v1.

====================  =======================================================
embed_dim             128 (joint image-text space, D)
vision                ViT, 32 x 32 input, patch 8 (4 x 4 = 16 tokens), width 128, 4 layers
text                  context 16 BPE tokens, width 128, 4 heads, 3 layers
parameters            7.8 M, of which 6.3 M are the 49 408-row token-embedding table
====================  =======================================================

Checkpoint format (``torch.load(path, weights_only=True)``, no pickled objects)::

    format          str   "gem_lite.tiny_clip/1"
    model_name      str   "tiny-sim" or "tiny-sim-v2" (a name in ``model_names()``)
    model_cfg       dict  the open_clip config the weights were trained with
    state_dict      dict  fp16 tensors, *without* "token_embedding.weight"
    token_ids       (K,) int64   rows of the token table that training changed
    token_rows      (K, W) fp16  their values
    table_seed      int   the untouched rows are rebuilt from this seed (see ``base_token_table``)
    vocabulary      list[str]   the words of every training caption (for ``unknown_words``)
    meta            dict  recipe, seed, steps, timings, accuracies (numbers and strings)

Training only ever sees ~40 distinct BPE tokens, and AdamW without weight decay on the table leaves
every other row exactly at its initial value. Those rows are regenerated from ``table_seed``
instead of being stored, which shrinks the file from 15.6 MB to ~3 MB.
"""
from __future__ import annotations

import logging
import re
from pathlib import Path

import torch

from ..errors import DataError, StateError
from ..io import atomic_torch_save, load_torch

MODEL_NAME = "tiny-sim"
CONFIG_DIR = Path(__file__).resolve().parent / "model_configs"
CHECKPOINT_FORMAT = "gem_lite.tiny_clip/1"
TOKEN_TABLE_STD = 0.02
"""open_clip's init of the token table (normal, std 0.02); kept so rebuilt rows look the same."""

_WORD = re.compile(r"[a-z]+")
_SYMBOL = re.compile(r"[^a-z0-9\s.,;:!?'\"()\-]+")


class CheckpointMismatchError(DataError):
    """A checkpoint's architecture differs from the config it is loaded into."""


def words(text: str) -> list[str]:
    """Lower-case alphabetic words of ``text`` in order ("Put the RED block!" -> put, the, red, block)."""
    return _WORD.findall(text.lower())


def symbols(text: str) -> list[str]:
    """Runs of characters that are neither letters, digits, spaces nor punctuation (emoji, other
    scripts): ``words`` skips them, so they are reported as unknown on their own."""
    return _SYMBOL.findall(text.lower())


def model_names() -> tuple[str, ...]:
    """The architectures of ``model_configs/`` (file stems, sorted): ("tiny-sim", "tiny-sim-v2")."""
    return tuple(sorted(p.stem for p in CONFIG_DIR.glob("*.json")))


def check_name(name: str, what: str = "model") -> str:
    """``name`` if it is a tiny-sim architecture, else CheckpointMismatchError naming the known ones."""
    if name not in model_names():
        raise CheckpointMismatchError(
            f"{what} names the tiny-sim architecture {name!r}, which this kit does not have; known: "
            f"{', '.join(model_names())} (configs in {CONFIG_DIR}). Use a checkpoint of a known architecture "
            "or retrain one with `gem-lite clip-pretrain --model NAME`.")
    return name


def register() -> None:
    """Register ``model_configs/*.json`` with open_clip (idempotent)."""
    import open_clip

    if not set(model_names()) <= set(open_clip.list_models()):
        open_clip.add_model_config(CONFIG_DIR)


def model_config(name: str = MODEL_NAME) -> dict:
    """The registered open_clip config of architecture ``name`` (a fresh copy)."""
    import open_clip

    register()
    return open_clip.get_model_config(check_name(name))


def base_token_table(vocab_size: int, width: int, table_seed: int) -> torch.Tensor:
    """(vocab_size, width) float32 initial token table, a pure function of ``table_seed``."""
    gen = torch.Generator().manual_seed(int(table_seed))
    return torch.randn(vocab_size, width, generator=gen) * TOKEN_TABLE_STD


def create(seed: int = 0, table_seed: int = 0, name: str = MODEL_NAME) -> torch.nn.Module:
    """A random-init model of architecture ``name`` (fp32, CPU, eval mode). Deterministic given both seeds."""
    import open_clip

    register()
    check_name(name)
    torch.manual_seed(int(seed))
    log = logging.getLogger("open_clip.factory")  # silence "No pretrained weights loaded": load() adds them
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        model = open_clip.create_model(name, pretrained=None)
    finally:
        log.setLevel(level)
    table = model.token_embedding.weight
    with torch.no_grad():
        table.copy_(base_token_table(table.shape[0], table.shape[1], table_seed))
    return model.eval()


def tokenizer(name: str = MODEL_NAME):
    """open_clip's SimpleTokenizer with the context length of architecture ``name`` (16)."""
    import open_clip

    register()
    tok = open_clip.get_tokenizer(check_name(name))
    expected = model_config(name)["text_cfg"]["context_length"]
    if tok.context_length != expected:  # guards against open_clip's silent fallback to 77
        raise StateError(f"open_clip tokenizer for {name!r} has context {tok.context_length}, "
                         f"expected {expected}; is {CONFIG_DIR} registered?")
    return tok


def _flatten(cfg: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in cfg.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def config_diff(a: dict, b: dict) -> list[str]:
    """Human-readable differences between two nested configs, e.g. "vision_cfg.width: 128 vs 256"."""
    fa, fb = _flatten(a), _flatten(b)
    return [f"{k}: {fa.get(k, '<missing>')} vs {fb.get(k, '<missing>')}"
            for k in sorted(set(fa) | set(fb)) if fa.get(k) != fb.get(k)]


def save(path: str | Path, model: torch.nn.Module, *, vocabulary, table_seed: int, meta: dict,
         name: str = MODEL_NAME) -> Path:
    """Write the pruned fp16 checkpoint of architecture ``name`` atomically (format in the module docstring)."""
    table = model.token_embedding.weight.detach().float().cpu()
    base = base_token_table(table.shape[0], table.shape[1], table_seed)
    changed = torch.nonzero((table != base).any(dim=1)).flatten()
    state = {k: v.detach().cpu().half() for k, v in model.state_dict().items()
             if k != "token_embedding.weight"}
    ckpt = {
        "format": CHECKPOINT_FORMAT,
        "model_name": check_name(name),
        "model_cfg": model_config(name),
        "state_dict": state,
        "token_ids": changed.to(torch.int64),
        "token_rows": table[changed].half(),
        "table_seed": int(table_seed),
        "vocabulary": sorted(set(vocabulary)),
        "meta": dict(meta),
    }
    return atomic_torch_save(path, ckpt)


def load(path: str | Path, device: str = "cpu", name: str = MODEL_NAME) -> tuple[torch.nn.Module, frozenset[str], dict]:
    """Load a checkpoint of architecture ``name`` -> (fp32 model in eval mode on ``device``, vocabulary, meta).

    Raises FileNotFoundError (with the command that makes one) if ``path`` is missing, and
    CheckpointMismatchError when it names an unknown architecture or another one than ``name``, or
    (naming both sides) when its config or tensor shapes differ from ``model_configs/<name>.json``.
    """
    ckpt = load_torch(path, f"{name} checkpoint", f"regenerate it with `gem-lite clip-pretrain --model {name} "
                                                  f"--out {path}` (about 15-45 CPU-minutes)")
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointMismatchError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint "
                                      f"(format={ckpt.get('format') if isinstance(ckpt, dict) else type(ckpt)})")
    trained = check_name(str(ckpt.get("model_name")), f"checkpoint {path}")
    if trained != name:
        raise CheckpointMismatchError(f"checkpoint {path} holds a {trained!r} model, not {name!r}: load it with "
                                      f"load_backend({trained!r}, checkpoint=...) (--backend {trained})")
    config_file = CONFIG_DIR / (name + ".json")
    diff = config_diff(ckpt["model_cfg"], model_config(name))
    if diff:
        raise CheckpointMismatchError(
            f"checkpoint {path} was trained with another {name} architecture than "
            f"{config_file} (checkpoint vs config): " + "; ".join(diff)
            + ". Retrain with `gem-lite clip-pretrain` or restore the matching config.")
    model = create(table_seed=ckpt["table_seed"], name=name)
    table = model.token_embedding.weight.detach().clone()
    table[ckpt["token_ids"]] = ckpt["token_rows"].float()
    state = {k: v.float() for k, v in ckpt["state_dict"].items()}
    state["token_embedding.weight"] = table
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as e:  # shapes or keys differ although the config matched
        raise CheckpointMismatchError(f"checkpoint {path} does not fit the {name} config {config_file}: {e}") from None
    return model.to(device).eval(), frozenset(ckpt["vocabulary"]), dict(ckpt["meta"])
