"""CLIP for the relevancy maps: the backends (``backends``: open_clip models, the bundled tiny-sim)
and tiny-sim's architecture and checkpoint format (``tiny_clip``); ``pretrain/`` retrains tiny-sim
from the kit's own renders (the one part of this package that imports the simulator).

Kept import-light on purpose: import the submodule you need.
"""
