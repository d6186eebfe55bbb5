"""meshcat visualisation of a pybullet client: the last layer; imports nothing from gem_lite.sim.

* ``MeshcatRecorder``: server-less; ``capture()`` per frame, ``to_html()`` / ``save_html()`` give a
  self-contained animated replay (CI, remote kernels). ``show_html`` puts such a page in a cell.
* ``LiveViewer``: a meshcat server listening on 127.0.0.1 only, mirrored on ``update()``.
* ``PybulletScene``: the visual-shape records and world transforms both are built on.
"""
import warnings

with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop, deprecated in pyzmq 17
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat  # noqa: F401  (first import here, so the submodules below find it cached)

from gem_lite.viz.recorder import MeshcatRecorder, decode_commands, show_html
from gem_lite.viz.scene import LinkNode, PybulletScene, ShapeRecord, strip_obj_uvs
from gem_lite.viz.viewer import LiveViewer, ViewerError

__all__ = ["LinkNode", "LiveViewer", "MeshcatRecorder", "PybulletScene", "ShapeRecord",
           "ViewerError", "decode_commands", "show_html", "strip_obj_uvs"]
