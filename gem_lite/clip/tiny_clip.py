"""tiny-sim: a CLIP-*architecture* model (open_clip's own classes) small enough to train on a CPU.

The architecture is an ordinary open_clip config, ``model_configs/tiny-sim.json``, registered with
open_clip under the name ``"tiny-sim"``. Registration matters: ``open_clip.get_tokenizer`` looks the
name up to choose the context length, and for an unknown name it silently falls back to 77.

====================  =======================================================
embed_dim             128 (joint image-text space, D)
vision                ViT, 32 x 32 input, patch 8 (4 x 4 = 16 tokens), width 128, 4 layers
text                  context 16 BPE tokens, width 128, 4 heads, 3 layers
parameters            7.8 M, of which 6.3 M are the 49 408-row token-embedding table
====================  =======================================================

Checkpoint format (``torch.load(path, weights_only=True)``, no pickled objects)::

    format          str   "gem_lite.tiny_clip/1"
    model_name      str   "tiny-sim"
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

from ..io import atomic_torch_save

MODEL_NAME = "tiny-sim"
CONFIG_DIR = Path(__file__).resolve().parent / "model_configs"
CHECKPOINT_FORMAT = "gem_lite.tiny_clip/1"
TOKEN_TABLE_STD = 0.02
"""open_clip's init of the token table (normal, std 0.02); kept so rebuilt rows look the same."""

_WORD = re.compile(r"[a-z]+")


class CheckpointMismatchError(ValueError):
    """A checkpoint's architecture differs from the config it is loaded into."""


def words(text: str) -> list[str]:
    """Lower-case alphabetic words of ``text`` in order ("Put the RED block!" -> put, the, red, block)."""
    return _WORD.findall(text.lower())


def register() -> None:
    """Register ``model_configs/*.json`` with open_clip (idempotent)."""
    import open_clip

    if MODEL_NAME not in open_clip.list_models():
        open_clip.add_model_config(CONFIG_DIR)


def model_config() -> dict:
    """The registered open_clip config of tiny-sim (a fresh copy)."""
    import open_clip

    register()
    return open_clip.get_model_config(MODEL_NAME)


def base_token_table(vocab_size: int, width: int, table_seed: int) -> torch.Tensor:
    """(vocab_size, width) float32 initial token table, a pure function of ``table_seed``."""
    gen = torch.Generator().manual_seed(int(table_seed))
    return torch.randn(vocab_size, width, generator=gen) * TOKEN_TABLE_STD


def create(seed: int = 0, table_seed: int = 0) -> torch.nn.Module:
    """A random-init tiny-sim model (fp32, CPU, eval mode). Deterministic given both seeds."""
    import open_clip

    register()
    torch.manual_seed(int(seed))
    log = logging.getLogger("open_clip.factory")  # silence "No pretrained weights loaded": load() adds them
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        model = open_clip.create_model(MODEL_NAME, pretrained=None)
    finally:
        log.setLevel(level)
    table = model.token_embedding.weight
    with torch.no_grad():
        table.copy_(base_token_table(table.shape[0], table.shape[1], table_seed))
    return model.eval()


def tokenizer():
    """open_clip's SimpleTokenizer with tiny-sim's context length (16)."""
    import open_clip

    register()
    tok = open_clip.get_tokenizer(MODEL_NAME)
    expected = model_config()["text_cfg"]["context_length"]
    if tok.context_length != expected:  # guards against open_clip's silent fallback to 77
        raise RuntimeError(f"open_clip tokenizer for {MODEL_NAME!r} has context {tok.context_length}, "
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


def save(path: str | Path, model: torch.nn.Module, *, vocabulary, table_seed: int, meta: dict) -> Path:
    """Write the pruned fp16 checkpoint atomically (format in the module docstring)."""
    table = model.token_embedding.weight.detach().float().cpu()
    base = base_token_table(table.shape[0], table.shape[1], table_seed)
    changed = torch.nonzero((table != base).any(dim=1)).flatten()
    state = {k: v.detach().cpu().half() for k, v in model.state_dict().items()
             if k != "token_embedding.weight"}
    ckpt = {
        "format": CHECKPOINT_FORMAT,
        "model_name": MODEL_NAME,
        "model_cfg": model_config(),
        "state_dict": state,
        "token_ids": changed.to(torch.int64),
        "token_rows": table[changed].half(),
        "table_seed": int(table_seed),
        "vocabulary": sorted(set(vocabulary)),
        "meta": dict(meta),
    }
    return atomic_torch_save(path, ckpt)


def load(path: str | Path, device: str = "cpu") -> tuple[torch.nn.Module, frozenset[str], dict]:
    """Load a tiny-sim checkpoint -> (fp32 model in eval mode on ``device``, vocabulary, meta).

    Raises FileNotFoundError (with the command that makes one) if ``path`` is missing, and
    CheckpointMismatchError naming both sides if its config or tensor shapes differ from
    ``model_configs/tiny-sim.json``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"tiny-sim checkpoint {path} not found; regenerate it with "
                                f"`gem-lite clip-pretrain --out {path}` (about 30 CPU-minutes)")
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointMismatchError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint "
                                      f"(format={ckpt.get('format') if isinstance(ckpt, dict) else type(ckpt)})")
    cfg = model_config()
    diff = config_diff(ckpt["model_cfg"], cfg)
    if diff:
        raise CheckpointMismatchError(
            f"checkpoint {path} was trained with another tiny-sim architecture than "
            f"{CONFIG_DIR / (MODEL_NAME + '.json')} (checkpoint vs config): " + "; ".join(diff)
            + ". Retrain with `gem-lite clip-pretrain` or restore the matching config.")
    model = create(table_seed=ckpt["table_seed"])
    table = model.token_embedding.weight.detach().clone()
    table[ckpt["token_ids"]] = ckpt["token_rows"].float()
    state = {k: v.float() for k, v in ckpt["state_dict"].items()}
    state["token_embedding.weight"] = table
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as e:  # shapes or keys differ although the config matched
        raise CheckpointMismatchError(f"checkpoint {path} does not fit the tiny-sim config "
                                      f"{CONFIG_DIR / (MODEL_NAME + '.json')}: {e}") from None
    return model.to(device).eval(), frozenset(ckpt["vocabulary"]), dict(ckpt["meta"])
