"""Everything a reader looks at: the last layer (it may import every other one).

* ``figures/``: matplotlib figures, one module per stage (``scene``, ``relevancy``, ``models``,
  ``training``); the drawing conventions are stated once in ``figures/style.py``.
* ``MeshcatRecorder`` (``recorder``): server-less; ``capture()`` per frame, ``to_html()`` /
  ``save_html()`` give a self-contained animated replay (CI, remote kernels). ``show_html`` puts
  such a page in a cell. ``replay`` replays stored episodes into one.
* ``LiveViewer`` (``viewer``): a meshcat server listening on 127.0.0.1 only, mirrored on ``update()``.
* ``PybulletScene`` (``scene``): the visual-shape records and world transforms both are built on.
* ``playground``: the interactive widget of notebook 07.

The meshcat names below are loaded on first use, so importing ``gem_lite.viz.figures`` never
imports meshcat.
"""
import importlib

_HOMES = {"MeshcatRecorder": "recorder", "decode_commands": "recorder", "show_html": "recorder",
          "LinkNode": "scene", "PybulletScene": "scene", "ShapeRecord": "scene", "strip_obj_uvs": "scene",
          "LiveViewer": "viewer", "ViewerError": "viewer"}

__all__ = sorted(_HOMES)


def __getattr__(name: str):
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
