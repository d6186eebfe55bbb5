"""Kit-wide settings that are not part of any experiment config: paths, fast mode, device.

Experiment settings live in dataclasses next to the code they configure; this module only holds
facts about the installation and the one speed switch that every long loop reads.
"""
from __future__ import annotations

import os
from pathlib import Path

from .errors import InputError

PACKAGE_DIR = Path(__file__).resolve().parent
ASSETS_DIR = PACKAGE_DIR.parent / "assets"
"""Bundled files made by the kit itself (robot description, tiny-sim CLIP checkpoint)."""


def fast_mode() -> bool:
    """True when ``GEM_LITE_FAST=1`` (CI and nbmake): notebooks and benchmarks shrink their sizes."""
    return os.environ.get("GEM_LITE_FAST", "0") == "1"


def resolve_device(device: str | None = None) -> str:
    """'cpu', 'cuda' or 'cuda:N'. ``None`` or 'auto' picks CUDA when torch sees one, else the CPU."""
    import torch

    if device in (None, "auto"):
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"--device {device} asked for CUDA but torch sees no GPU; use --device cpu")
    return device
