"""The benchmark's seed scheme: train, val and test episodes never share a seed.

train 0, 2, 4, ...   val 1, 3, 5, ... (below 10000)   test 10001, 10003, ...
Collection advances the seed on every attempt, failed ones included, so a dataset's seeds are a
subsequence of its split's sequence.
"""
from __future__ import annotations

from .colors import SPLITS

FIRST_SEED = {"train": 0, "val": 1, "test": 10001}
VAL_LIMIT = 10000


def check_split(split: str) -> None:
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; valid splits: {', '.join(SPLITS)}")


def split_seeds(split: str, n: int, first_seed: int | None = None) -> list[int]:
    """``n`` seeds of ``split`` starting at ``first_seed`` (default: the split's first seed), step 2."""
    check_split(split)
    start = FIRST_SEED[split] if first_seed is None else int(first_seed)
    seeds = [start + 2 * i for i in range(n)]
    if split == "val" and seeds and seeds[-1] >= VAL_LIMIT:
        raise ValueError(f"val seeds must stay below {VAL_LIMIT} (test seeds start at 10001); "
                         f"asked for up to {seeds[-1]}")
    return seeds
