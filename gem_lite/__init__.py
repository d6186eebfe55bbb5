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


def _import_pybullet_quietly() -> None:
    """Import pybullet once with the process's stderr (file descriptor 2) pointed at /dev/null.

    pybullet's C code prints "pybullet build time: ..." on import, which every notebook would show
    as a red stderr box; later imports reuse the loaded module and print nothing.
    """
    import os

    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            import pybullet  # noqa: F401
    finally:
        os.dup2(saved, 2)
        os.close(saved)


_import_pybullet_quietly()
