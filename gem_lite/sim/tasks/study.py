"""What the generalisation studies (paper Sec. IV-C) share: a training subset that follows a seed,
and which item (pose or object) an episode's seed shows.

Both study tasks have a fixed list of items (12 mug poses, 12 objects) and a variant that names
how many of them training sees and the seed of that subset, e.g. 'n6-s0'. The subset is the
first n of a permutation drawn from the subset seed, so the subsets of one seed are nested
(1 in 3 in 6 in 12) and a curve over n changes one thing at a time.

Which item an episode shows is a pure function of its seed: the k-th seed of a split
(``sim.seeds``: train 0, 2, ..; val 1, 3, ..; test 10001, 10003, ..) shows item k modulo the
number of items it may show, so n demonstrations cover n training items once each and 12 test
episodes cover every test item equally.
"""
from __future__ import annotations

import re

import numpy as np

from ...errors import InputError
from ..seeds import FIRST_SEED, check_split

N_ITEMS = 12
"""Poses per axis (spatial study) and objects (novel-object study), as in the paper."""
_VARIANT = re.compile(r"n(\d+)-s(\d+)")


def parse_subset(text: str, what: str) -> tuple[int, int]:
    """'n6-s0' -> (6, 0): training items and subset seed; a clear error for anything else."""
    match = _VARIANT.fullmatch(text)
    if not match or not 1 <= int(match.group(1)) <= N_ITEMS:
        raise InputError(f"{what} variant {text!r} is not 'n<N>-s<S>' with 1 <= N <= {N_ITEMS} training "
                         f"items and S a subset seed >= 0, e.g. 'n6-s0'")
    return int(match.group(1)), int(match.group(2))


def training_subset(n_train: int, subset_seed: int, salt: int) -> tuple[int, ...]:
    """The items training sees: the first ``n_train`` of a permutation of range(12) drawn from
    ``(salt, subset_seed)`` (each study has its own salt, so its subsets are its own), sorted."""
    order = np.random.default_rng([salt, subset_seed]).permutation(N_ITEMS)
    return tuple(sorted(int(i) for i in order[:n_train]))


def episode_item(seed: int, split: str, items: tuple[int, ...]) -> int:
    """The item an episode of ``seed`` (a seed of ``split``) shows: the seed's rank in its split,
    modulo len(items), indexes ``items``."""
    check_split(split)
    rank = (int(seed) - FIRST_SEED[split]) // 2
    if rank < 0:
        raise InputError(f"seed {seed} is below the first {split} seed {FIRST_SEED[split]}")
    return items[rank % len(items)]
