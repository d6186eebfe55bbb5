"""gem_lite: a notebook-first kit for GEM, Grounded Equivariant Manipulation (Jia, Huang et al., RA-L 2025).

Layers, each importing only from the ones before it:
    perception (cameras, fusion) -> sim (pybullet tabletop, tasks, oracle) -> relevancy (CLIP maps)
    -> models (steerable kernels, pick/place) -> training (trainer, agents, evaluation) -> viz.
"""
__version__ = "0.1.0"
