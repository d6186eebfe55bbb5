"""Calibrate tau of Eq. 2 (crop retrieval) for one of the kit's own CLIP backends.

    python benchmarks/calibrate_tau.py [--backend tiny-sim-v3] [--checkpoint PATH]

tau decides whether a phrase retrieves a crop from the demonstration database: the text-text
cosine between the query and the closest stored phrase must reach it. The right tau sits between
two sets of cosines, printed here:

- **paraphrases** of the stored keys ("the red block", "a red bowl") against their own key: all must
  pass, so tau must lie below the lowest;
- **wrong phrases** against their closest key: colour or kind alone ("red", "a red"), another kind
  in a stored colour ("red pentagon", "red pile"), a part ("the red mug handle"), unseen colours
  ("orange block"), words the model never saw ("banana"): none may pass, so tau must lie above
  the highest.

The keys are "{colour} {kind}" for the seven train colours and ``visual.CALIBRATION_KINDS``, the
wrong phrases ``visual.CALIBRATION_WRONG``: the sets ``tests/test_relevancy.py`` checks tau on. The suggested tau is the
midpoint of the gap; the script says so when there is no gap (then some wrong phrase retrieves).
Text towers only: seconds on one core.
"""
from __future__ import annotations

import argparse
import warnings

import numpy as np
import torch

from gem_lite.clip.backends import BACKENDS, load_backend
from gem_lite.relevancy.visual import CALIBRATION_KINDS, CALIBRATION_WRONG, retrieval_threshold
from gem_lite.sim.colors import TRAIN_COLORS


def cosines(backend) -> tuple[list[tuple[str, str, float]], list[tuple[str, str, float]]]:
    """(paraphrase, own key, cosine) for every paraphrase and (wrong phrase, closest key, cosine)."""
    keys = [f"{c} {k}" for c in TRAIN_COLORS for k in CALIBRATION_KINDS]
    key_emb = backend.encode_text(keys).numpy()                           # (K, D)
    para = [(f"{t}{k}", k) for k in keys for t in ("the ", "a ")]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unknown words are the point of some wrong phrases
        para_emb = backend.encode_text([p for p, _ in para]).numpy()
        wrong_emb = backend.encode_text(list(CALIBRATION_WRONG)).numpy()
    own = [(p, k, float(e @ key_emb[keys.index(k)])) for (p, k), e in zip(para, para_emb)]
    closest = [(w, keys[int(np.argmax(key_emb @ e))], float(np.max(key_emb @ e)))
               for w, e in zip(CALIBRATION_WRONG, wrong_emb)]
    return own, closest


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--backend", default="tiny-sim", choices=[k for k, b in BACKENDS.items() if b.tag is None])
    ap.add_argument("--checkpoint", default=None, help="its weights file (default: the backend's own)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    backend = load_backend(args.backend, checkpoint=args.checkpoint)
    own, closest = cosines(backend)
    low = min(own, key=lambda r: r[2])
    high = max(closest, key=lambda r: r[2])
    print(f"{args.backend}: paraphrase -> own key, lowest {low[2]:.4f} ({low[0]!r} -> {low[1]!r})")
    for w, k, c in sorted(closest, key=lambda r: -r[2]):
        print(f"  wrong {w!r:24} -> {k!r:16} {c:.4f}")
    print(f"current tau {retrieval_threshold(backend):.4f}")
    if high[2] < low[2]:
        print(f"gap {high[2]:.4f} .. {low[2]:.4f}: suggested tau {(high[2] + low[2]) / 2:.4f} "
              f"(margins {low[2] - (high[2] + low[2]) / 2:.4f} each side)")
    else:
        print(f"no gap: the wrong phrase {high[0]!r} ({high[2]:.4f}) scores above the paraphrase {low[0]!r} "
              f"({low[2]:.4f}); any tau lets some wrong phrase retrieve or some paraphrase miss")


if __name__ == "__main__":
    main()
