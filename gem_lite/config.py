"""Kit-wide settings and the base of every config: paths, fast mode, device, ``ConfigBase``.

Experiment settings live in dataclasses next to the code they configure, each a ``ConfigBase``
(strict ``from_dict``, ``to_dict``); this module holds that base, facts about the installation and
the one speed switch that every long loop reads.
"""
from __future__ import annotations

import dataclasses
import os
import typing
from pathlib import Path

from .errors import InputError

PACKAGE_DIR = Path(__file__).resolve().parent
ASSETS_DIR = PACKAGE_DIR.parent / "assets"
"""Bundled files made by the kit itself (robot description, tiny-sim CLIP checkpoint)."""


def fast_mode() -> bool:
    """True when ``GEM_LITE_FAST=1`` (CI and the notebook tests): notebooks and benchmarks shrink their sizes."""
    return os.environ.get("GEM_LITE_FAST", "0") == "1"


def resolve_device(device: str | None = None) -> str:
    """'cpu', 'cuda' or 'cuda:N'. ``None`` or 'auto' picks CUDA when torch sees one, else the CPU."""
    import torch

    if device in (None, "auto"):
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"--device {device} asked for CUDA but torch sees no GPU; use --device cpu")
    return device


class ConfigBase:
    """Mixin for every saved config dataclass (models, training, relevancy, environment, CLIP
    pretraining): a strict ``from_dict`` and a JSON-ready ``to_dict``."""

    @classmethod
    def from_dict(cls, values: dict):
        """Build from a plain dict (e.g. loaded JSON). Unknown keys raise; nested configs recurse."""
        names = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise InputError(f"unknown {cls.__name__} key(s) {unknown}; valid keys are {sorted(names)}")
        hints = typing.get_type_hints(cls)
        kwargs = {}
        for key, value in values.items():
            kind = hints[key]
            if isinstance(kind, type) and issubclass(kind, ConfigBase) and isinstance(value, dict):
                value = kind.from_dict(value)
            elif isinstance(value, list):
                value = _tuples(value)  # JSON has no tuples; the dataclasses use them (immutable defaults)
            kwargs[key] = value
        return cls(**kwargs)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _tuples(value):
    """Nested lists -> nested tuples (e.g. a grid's bounds ((x0, x1), (y0, y1), (z0, z1)))."""
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value
