"""The benchmark's seed scheme: train, val and test episodes never share a seed.

train 0, 2, 4, ...   val 1, 3, 5, ... (below 10000)   test 10001, 10003, ...
Collection advances the seed on every attempt, failed ones included, so a dataset's seeds are a
subsequence of its split's sequence.
"""
from __future__ import annotations

from ..errors import InputError
from .colors import SPLITS

FIRST_SEED = {"train": 0, "val": 1, "test": 10001}
VAL_LIMIT = 10000


def check_split(split: str) -> None:
    if split not in SPLITS:
        raise InputError(f"unknown split {split!r}; valid splits: {', '.join(SPLITS)}")


def split_seeds(split: str, n: int, first_seed: int | None = None) -> list[int]:
    """``n`` seeds of ``split`` starting at ``first_seed`` (default: the split's first seed), step 2.

    Raises InputError when ``first_seed`` is not a seed of ``split`` (a train seed scored as test
    would be a silent leak) or when val seeds would reach the test range.
    """
    check_split(split)
    if n < 0:
        raise InputError(f"the number of episodes must be at least 0, got {n}")
    start = FIRST_SEED[split] if first_seed is None else int(first_seed)
    if not is_split_seed(split, start):
        raise InputError(f"first seed (--first-seed) {start} is not a {split} seed: {SEED_RULE}; "
                         f"use --first-seed {FIRST_SEED[split]} or another {split} seed")
    seeds = [start + 2 * i for i in range(n)]
    if split == "val" and seeds and seeds[-1] >= VAL_LIMIT:
        raise InputError(f"val seeds must stay below {VAL_LIMIT} (test seeds start at 10001); "
                         f"asked for up to {seeds[-1]}; ask for fewer episodes")
    return seeds


SEED_RULE = "train seeds are even from 0, val seeds odd from 1 below 10000, test seeds odd from 10001"


def is_split_seed(split: str, seed: int) -> bool:
    """Whether ``seed`` belongs to ``split`` (train even >= 0, val odd < 10000, test odd >= 10001)."""
    low, high = FIRST_SEED[split], VAL_LIMIT if split == "val" else float("inf")
    return low <= seed < high and seed % 2 == low % 2
