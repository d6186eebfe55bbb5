"""CLIP backends: one loading function over a small registry of named image-text encoders.

Every relevancy map in the kit talks to CLIP through ``ClipBackend`` (encode_text, encode_images),
so switching from the bundled ``tiny-sim-v3`` model to real CLIP is one registry key::

    backend = load_backend()                      # tiny-sim-v3 (DEFAULT_BACKEND), bundled, offline
    backend = load_backend("ViT-B-32/openai")     # real CLIP from the Hugging Face cache

Entries
-------
==========================  ==========================================  ===================================
key                         open_clip model / weights                   note
==========================  ==========================================  ===================================
tiny-sim-v3 (default)       ``tiny-sim-v3`` + ``assets/tiny_sim_v3...`` ResNet 48 px, trained by the kit
tiny-sim                    ``tiny-sim`` + ``assets/tiny_sim_clip.pt``  the first bundled model (ViT 32 px)
tiny-sim-v2                 ``tiny-sim-v2`` + ``assets/tiny_sim_v2...`` ViT 48 px, v3's data recipe
tiny-sim-v4                 ``tiny-sim-v4`` + ``assets/tiny_sim_v4...`` v3 + rope heaps, rings on rods:
                                                                        align-rope better, Hanoi worse
tiny-sim-v5                 ``tiny-sim-v5`` + ``assets/tiny_sim_v5...`` v3 + rope heaps, Hanoi towers
ViT-B-32/openai             ``ViT-B-32-quickgelu`` / ``openai``         the original CLIP; GEM-like crops
ViT-B-16/laion2b_s34b_b88k  ``ViT-B-16`` / ``laion2b_s34b_b88k``        LERF's choice; finer patch grid
RN50/openai                 ``RN50-quickgelu`` / ``openai``             CLIPort's frozen encoder (parity)
==========================  ==========================================  ===================================

Real weights are never downloaded behind the user's back in offline mode: the Hugging Face cache is
checked first (no socket), and with ``HF_HUB_OFFLINE=1`` a miss raises ``BackendUnavailableError``
at once, naming the cause and the fixes. There is no silent fallback to the bundled models.
"""
from __future__ import annotations

import copy
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ..errors import InputError, StateError
from ..config import ASSETS_DIR, resolve_device
from . import tiny_clip

OPENAI_MEAN = (0.48145466, 0.4578275, 0.40821073)
OPENAI_STD = (0.26862954, 0.26130258, 0.27577711)
TINY_SIM_CHECKPOINT = ASSETS_DIR / "tiny_sim_clip.pt"
TINY_SIM_V2_CHECKPOINT = ASSETS_DIR / "tiny_sim_v2_clip.pt"
TINY_SIM_V3_CHECKPOINT = ASSETS_DIR / "tiny_sim_v3_clip.pt"
TINY_SIM_V4_CHECKPOINT = ASSETS_DIR / "tiny_sim_v4_clip.pt"
TINY_SIM_V5_CHECKPOINT = ASSETS_DIR / "tiny_sim_v5_clip.pt"


class BackendUnavailableError(StateError):
    """Real CLIP weights were requested but cannot be loaded (offline and not cached, bad file)."""


@dataclass(frozen=True)
class BackendSpec:
    """One registry entry.

    model_name: open_clip architecture name. tag: open_clip pretrained tag (None for the kit's own
    models). checkpoint: the kit's own models' default weights file.
    negatives: phrases the model knows that describe "nothing" (for relevancy normalisation).
    templates: prompt templates with one ``{}`` for the object phrase. note: one honest line.
    """

    key: str
    model_name: str
    tag: str | None
    note: str
    negatives: tuple[str, ...] = ("object", "things", "stuff", "texture")
    templates: tuple[str, ...] = ("a photo of a {}.", "a {}.", "the {}.")
    mean: tuple[float, float, float] = OPENAI_MEAN
    std: tuple[float, float, float] = OPENAI_STD
    checkpoint: Path | None = None


DEFAULT_BACKEND = "tiny-sim-v3"  # the bundled offline CLIP every command and config defaults to: one place to change it

BACKENDS: dict[str, BackendSpec] = {
    "tiny-sim": BackendSpec(
        "tiny-sim", tiny_clip.MODEL_NAME, None,
        "CLIP architecture trained from scratch by this kit on its own sim crops; knows only the "
        "11 benchmark colours and the task objects (see assets/tiny_sim_clip_MODEL_CARD.md)",
        negatives=("the table", "an empty table"), templates=("a {}", "the {}"), checkpoint=TINY_SIM_CHECKPOINT),
    "tiny-sim-v2": BackendSpec(
        "tiny-sim-v2", "tiny-sim-v2", None,
        "tiny-sim v2: 48 px input, trained by `gem-lite clip-pretrain --model tiny-sim-v2` (balanced kinds, "
        "lookalike negatives, two captions per crop, rotation and lighting augmentation)",
        negatives=("the table", "an empty table"), templates=("a {}", "the {}"), checkpoint=TINY_SIM_V2_CHECKPOINT),
    "tiny-sim-v3": BackendSpec(
        "tiny-sim-v3", "tiny-sim-v3", None,
        "tiny-sim v3: v2's data recipe with a small ResNet image tower (48 px), trained by "
        "`gem-lite clip-pretrain --model tiny-sim-v3`",
        negatives=("the table", "an empty table"), templates=("a {}", "the {}"), checkpoint=TINY_SIM_V3_CHECKPOINT),
    "tiny-sim-v4": BackendSpec(
        "tiny-sim-v4", "tiny-sim-v4", None,
        "tiny-sim v4: v3 with ropes piled up and rings on Hanoi rods among its scenes, trained by "
        "`gem-lite clip-pretrain --model tiny-sim-v4`",
        negatives=("the table", "an empty table"), templates=("a {}", "the {}"), checkpoint=TINY_SIM_V4_CHECKPOINT),
    "tiny-sim-v5": BackendSpec(
        "tiny-sim-v5", "tiny-sim-v5", None,
        "tiny-sim v5: v3 with ropes piled up and Hanoi towers of 1-3 disks among its scenes, trained by "
        "`gem-lite clip-pretrain --model tiny-sim-v5`",
        negatives=("the table", "an empty table"), templates=("a {}", "the {}"), checkpoint=TINY_SIM_V5_CHECKPOINT),
    "ViT-B-32/openai": BackendSpec(
        "ViT-B-32/openai", "ViT-B-32-quickgelu", "openai",
        "OpenAI CLIP ViT-B/32 (QuickGELU as trained); ~600 MB, needs one online download"),
    "ViT-B-16/laion2b_s34b_b88k": BackendSpec(
        "ViT-B-16/laion2b_s34b_b88k", "ViT-B-16", "laion2b_s34b_b88k",
        "OpenCLIP ViT-B/16 on LAION-2B (LERF's encoder); 14 x 14 patch grid at 224"),
    "RN50/openai": BackendSpec(
        "RN50/openai", "RN50-quickgelu", "openai",
        "OpenAI CLIP ResNet-50, the frozen encoder of CLIPort"),
}


@dataclass(eq=False)
class ClipBackend:
    """A loaded CLIP model with the kit's two calls. All outputs are float32, L2-normalised, no grad.

    image_size: square input side of the visual tower. embed_dim: D. logit_scale: exp of the learnt
    temperature (CLIP's ~100). known_words: the training vocabulary (tiny-sim) or None (real CLIP).
    """

    name: str
    model: torch.nn.Module = field(repr=False)
    tokenizer: object = field(repr=False)
    spec: BackendSpec = field(repr=False)
    device: str = "cpu"
    known_words: frozenset[str] | None = None
    meta: dict = field(default_factory=dict, repr=False)
    batch_size: int = 256

    def __post_init__(self) -> None:
        size = getattr(self.model.visual, "image_size", 224)
        self.image_size = int(size[0] if isinstance(size, (tuple, list)) else size)
        self.embed_dim = int(self.model.text_projection.shape[1]
                             if hasattr(self.model, "text_projection") and self.model.text_projection is not None
                             else self.model.visual.output_dim)
        self.logit_scale = float(self.model.logit_scale.detach().exp())
        self._mean = torch.tensor(self.spec.mean, device=self.device).view(1, 3, 1, 1)
        self._std = torch.tensor(self.spec.std, device=self.device).view(1, 3, 1, 1)
        self._encode_image = inference_tower(self.model)

    @torch.no_grad()
    def encode_text(self, texts: list[str]) -> torch.Tensor:
        """N strings -> (N, D) float32 unit vectors (text tower; truncated at the context length)."""
        if isinstance(texts, str):
            texts = [texts]
        if len(texts) == 0:
            return torch.zeros(0, self.embed_dim)
        out = []
        for i in range(0, len(texts), self.batch_size):
            tokens = self.tokenizer(list(texts[i:i + self.batch_size])).to(self.device)
            out.append(self.model.encode_text(tokens).float())
        return F.normalize(torch.cat(out), dim=-1)

    def preprocess(self, images) -> torch.Tensor:
        """uint8 images (N, h, w, 3) (numpy or torch) or a list of (h_i, w_i, 3) -> (N, 3, S, S)
        float32 on ``device``: squashed to S = image_size (bilinear, antialiased, no crop), then
        normalised with the model's own mean and std."""
        if isinstance(images, (list, tuple)):
            return torch.cat([self.preprocess(np.asarray(im)[None]) for im in images]) if images \
                else torch.zeros(0, 3, self.image_size, self.image_size)
        x = torch.as_tensor(np.asarray(images) if not isinstance(images, torch.Tensor) else images)
        if x.ndim != 4 or x.shape[-1] != 3:
            raise InputError(f"encode_images expects (N, h, w, 3) uint8 RGB, got shape {tuple(x.shape)}")
        if x.dtype != torch.uint8:
            raise InputError(f"encode_images expects uint8 RGB in 0..255, got dtype {x.dtype}")
        x = x.to(self.device).permute(0, 3, 1, 2).float() / 255.0          # (N, 3, h, w)
        if x.shape[-2:] != (self.image_size, self.image_size):
            # Antialiasing only matters when shrinking; enlarging (the 24 px relevancy crops) gives
            # the same pixels either way (1e-7) and the plain kernel is faster.
            x = F.interpolate(x, size=(self.image_size, self.image_size), mode="bilinear",
                              align_corners=False, antialias=max(x.shape[-2:]) > self.image_size)  # (N, 3, S, S)
        return (x - self._mean) / self._std

    @torch.no_grad()
    def encode_images(self, images) -> torch.Tensor:
        """uint8 (N, h, w, 3) images, any h, w -> (N, D) float32 unit vectors, in batches."""
        n = len(images)
        if n == 0:
            return torch.zeros(0, self.embed_dim)
        out = []
        for i in range(0, n, self.batch_size):
            x = self.preprocess(images[i:i + self.batch_size])
            out.append(self._encode_image(x).float())
        return F.normalize(torch.cat(out), dim=-1)

    def unknown_words(self, text: str) -> list[str]:
        """Words of ``text`` never seen in training (in order, no repeats), symbols such as emoji
        included (the word splitter would drop them silently); [] for real CLIP."""
        if self.known_words is None:
            return []
        words = [w for w in tiny_clip.words(text) if w not in self.known_words]
        return list(dict.fromkeys(words + tiny_clip.symbols(text)))

    def token_count(self, text: str) -> int | None:
        """Tokens ``text`` takes in the text tower (BPE tokens + start and end), None if unknown."""
        encode = getattr(self.tokenizer, "encode", None)
        return None if encode is None else len(encode(text)) + 2

    @property
    def context_length(self) -> int | None:
        """Tokens the text tower reads; longer text is cut (tiny-sim: 16, real CLIP: 77)."""
        return getattr(self.tokenizer, "context_length", None)


def inference_tower(model: torch.nn.Module):
    """The image encoder ``encode_images`` calls: images (N, 3, S, S) -> (N, D) unnormalised.

    A ResNet tower (open_clip's ``ModifiedResNet``: tiny-sim-v3 / v4, RN50) is replaced by a copy
    whose every BatchNorm is folded into the convolution before it: in eval mode a BatchNorm is a
    per-channel affine map, so the outputs agree to float rounding and the encoder, most of an
    observation's time, does ~10 % less work (``benchmarks/bench_observation.py``). ``model`` itself
    is left as loaded (it is saved and trained elsewhere). Other towers: ``model.encode_image``.
    """
    from open_clip.modified_resnet import Bottleneck, ModifiedResNet
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    if not isinstance(getattr(model, "visual", None), ModifiedResNet):
        return model.encode_image
    tower = copy.deepcopy(model.visual).eval()
    for module in [tower, *(m for m in tower.modules() if isinstance(m, Bottleneck))]:  # the stem, the blocks
        for i in (1, 2, 3):
            conv, bn = getattr(module, f"conv{i}"), getattr(module, f"bn{i}")
            setattr(module, f"conv{i}", fuse_conv_bn_eval(conv, bn))
            setattr(module, f"bn{i}", torch.nn.Identity())
        down = getattr(module, "downsample", None)
        if down is not None:  # (avgpool, conv, bn)
            down[1] = fuse_conv_bn_eval(down[1], down[2])
            down[2] = torch.nn.Identity()
    return tower


_CACHE: dict[tuple, ClipBackend] = {}


def load_backend(name: str = DEFAULT_BACKEND, device: str | None = None, *, checkpoint: str | None = None,
                 pretrained: bool = True) -> ClipBackend:
    """Load (or fetch from the per-process cache) the backend ``name`` on ``device``.

    checkpoint: a weights file instead of the default (tiny-sim: ``assets/tiny_sim_clip.pt``,
    tiny-sim-v2: ``assets/tiny_sim_v2_clip.pt``; real CLIP: a local open_clip ``.bin``/``.pt``/``.safetensors``). pretrained=False gives a
    random-init model of the same architecture (shape tests, CPU timing; never for relevancy).
    Raises ValueError for an unknown name, BackendUnavailableError when real weights are missing,
    tiny_clip.CheckpointMismatchError when a checkpoint does not match its config or holds another
    (or an unknown) tiny-sim architecture.
    """
    if name not in BACKENDS:
        raise InputError(f"unknown CLIP backend {name!r}; valid names: {', '.join(BACKENDS)}")
    device = resolve_device(device)
    key = (name, device, str(checkpoint) if checkpoint else None, bool(pretrained))
    if key not in _CACHE:
        spec = BACKENDS[name]
        loader = _load_tiny_sim if spec.tag is None else _load_open_clip
        _CACHE[key] = loader(spec, device, checkpoint, pretrained)
    return _CACHE[key]


def clear_cache() -> None:
    """Forget every loaded backend (frees memory; the next load_backend reloads from disk)."""
    _CACHE.clear()


def _load_tiny_sim(spec: BackendSpec, device: str, checkpoint, pretrained: bool) -> ClipBackend:
    if not pretrained:
        model, vocab, meta = tiny_clip.create(name=spec.model_name).to(device), None, {"pretrained": False}
    else:
        model, vocab, meta = tiny_clip.load(checkpoint or spec.checkpoint, device, spec.model_name)
    mean, std = meta.get("mean", spec.mean), meta.get("std", spec.std)
    spec = BackendSpec(**{**spec.__dict__, "mean": tuple(mean), "std": tuple(std)})
    return ClipBackend(spec.key, model, tiny_clip.tokenizer(spec.model_name), spec, device, vocab, meta)


def offline() -> bool:
    """True when huggingface_hub must not use the network (HF_HUB_OFFLINE, read now, not at import)."""
    return os.environ.get("HF_HUB_OFFLINE", "0").strip().lower() in ("1", "true", "yes", "on")


HUB_PROBE_TIMEOUT = 3.0
"""Seconds the one connection attempt to the hub may take before the hub counts as unreachable."""


def hub_unreachable(timeout: float = HUB_PROBE_TIMEOUT) -> str | None:
    """None if a TCP connection to the Hugging Face hub (HF_ENDPOINT, default huggingface.co:443)
    opens within ``timeout`` seconds, else why not (one attempt, no retries)."""
    import socket
    from urllib.parse import urlsplit

    url = urlsplit(os.environ.get("HF_ENDPOINT") or "https://huggingface.co")
    host, port = url.hostname or "huggingface.co", url.port or (80 if url.scheme == "http" else 443)
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as e:
        return f"the hub {host}:{port} cannot be reached ({type(e).__name__}: {e})"
    return None


def hf_cache_dir() -> Path:
    """The Hugging Face hub cache, from HF_HUB_CACHE or HF_HOME read now (not at import time)."""
    if os.environ.get("HF_HUB_CACHE"):
        return Path(os.environ["HF_HUB_CACHE"])
    home = os.environ.get("HF_HOME") or os.path.join(os.environ.get("XDG_CACHE_HOME", "~/.cache"), "huggingface")
    return Path(home).expanduser() / "hub"


def cached_weights(model_name: str, tag: str) -> Path | None:
    """The weights file of (model_name, tag) in the local Hugging Face cache, or None. No network."""
    import open_clip
    from huggingface_hub import try_to_load_from_cache

    cfg = open_clip.get_pretrained_cfg(model_name, tag)
    if not cfg:
        raise InputError(f"open_clip has no pretrained tag {tag!r} for {model_name!r}; tags: "
                         f"{open_clip.list_pretrained_tags_by_model(model_name)}")
    repo, filename = os.path.split(cfg.get("hf_hub", ""))
    if not repo:
        return None
    names = [filename] if filename else ["open_clip_model.safetensors", "open_clip_pytorch_model.bin"]
    for fname in names:
        hit = try_to_load_from_cache(repo_id=repo, filename=fname, cache_dir=hf_cache_dir())
        if isinstance(hit, str) and os.path.isfile(hit):
            return Path(hit)
    return None


def _unavailable(spec: BackendSpec, cause: str) -> BackendUnavailableError:
    return BackendUnavailableError(
        f"cannot load CLIP backend {spec.key!r} ({spec.model_name}, weights {spec.tag!r}): {cause}. "
        "Fixes: (1) run once with network access and HF_HUB_OFFLINE unset so open_clip downloads "
        "the weights into the Hugging Face cache (or copy a cache from another machine and point "
        "HF_HOME at it); (2) pass checkpoint=<local open_clip weights file>; or (3) use the bundled "
        f"offline model: --backend {DEFAULT_BACKEND} on the command line (load_backend() in Python). "
        "gem_lite never falls back silently.")


def _load_open_clip(spec: BackendSpec, device: str, checkpoint, pretrained: bool) -> ClipBackend:
    import open_clip

    if not pretrained:
        model = open_clip.create_model(spec.model_name, pretrained=None, device=device)
        meta = {"pretrained": False}
    else:
        if checkpoint is not None:
            weights = Path(checkpoint)
            if not weights.is_file():
                raise _unavailable(spec, f"checkpoint file {weights} does not exist")
        else:
            weights = cached_weights(spec.model_name, spec.tag)
        if weights is None and offline():
            raise _unavailable(spec, f"HF_HUB_OFFLINE=1 and the weights are not in the Hugging Face cache "
                                     f"({hf_cache_dir()})")
        if weights is None:
            unreachable = hub_unreachable()
            if unreachable:  # fail in seconds, not after the download library's retries (47 s measured)
                raise _unavailable(spec, f"the weights are not in the Hugging Face cache ({hf_cache_dir()}) and "
                                         f"{unreachable}")
        start = time.perf_counter()
        try:
            model = open_clip.create_model(spec.model_name, pretrained=str(weights) if weights else spec.tag,
                                           device=device, require_pretrained=True, cache_dir=str(hf_cache_dir()))
        except Exception as e:  # download failure, corrupt file, wrong architecture
            raise _unavailable(spec, f"{type(e).__name__} after {time.perf_counter() - start:.1f} s: "
                                     f"{str(e)[:300]}") from e
        meta = {"pretrained": True, "weights": str(weights) if weights else f"downloaded tag {spec.tag}"}
    model.eval()
    return ClipBackend(spec.key, model, open_clip.get_tokenizer(spec.model_name), spec, device, None, meta)
