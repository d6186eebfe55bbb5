"""gem_lite: a notebook-first kit for GEM, Grounded Equivariant Manipulation (Jia, Huang et al., RA-L 2025).

Layers, each importing only from the ones before it (``tests/test_layers.py``):
    perception (conventions, cameras, fusion, Observation, Action, instruction templates)
    -> sim (pybullet tabletop, tasks, oracle) -> clip (backends, tiny-sim, its pretraining)
    -> relevancy (CLIP maps, Eqs. 1-3) -> models (steerable kernels, pick/place)
    -> training (data, policies, trainer, agent) -> viz (figures, meshcat, playground).
Only clip.pretrain, training and viz import sim. Outside the layers: config, io, cli,
quickstart, relevancy_report.
"""
__version__ = "0.1.0"
