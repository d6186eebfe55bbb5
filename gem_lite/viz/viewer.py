"""Live meshcat viewer for JupyterLab whose web server listens on loopback (127.0.0.1) only.

Why not ``meshcat.Visualizer()`` as it is (0.3.2): its server subprocess binds the HTTP/WebSocket
port on every interface (0.0.0.0 and [::]), ``close()`` raises AttributeError, and every call
blocks forever once the server has died. Here:

* the server is meshcat's own ``ZMQWebSocketBridge`` run by ``_SERVER_SCRIPT`` in a child
  process, with the tornado ``listen`` given ``address="127.0.0.1"`` (ZMQ is on 127.0.0.1 too);
* the ZMQ request socket has send/receive timeouts, so a dead or stuck server raises
  ``ViewerError`` instead of hanging, and ``linger=0`` so closing never waits;
* ``close()`` closes the socket, kills and reaps the server; it is idempotent, also runs from a
  ``weakref.finalize`` at garbage collection or interpreter exit, and the server exits by itself
  when its parent process disappears (no orphan holding ports after a kernel crash).

For CI and remote kernels prefer the server-less ``MeshcatRecorder``.
"""
from __future__ import annotations

import os
import selectors
import subprocess
import sys
import time
import weakref

from gem_lite.viz.scene import PybulletScene, meshcat_object  # first: it imports meshcat quietly

import meshcat
import umsgpack
import zmq
from meshcat.visualizer import ViewerWindow

LOOPBACK = "127.0.0.1"
_PARENT_POLL_S = 1.0  # how often the server checks that the process that started it still exists


class ViewerError(RuntimeError):
    """The meshcat server is gone, did not start, or did not answer in time."""


# The server child runs this script (argv: host, parent pid, poll period, meshcat package folder).
# It registers a bare ``meshcat`` package so that importing meshcat's server module skips
# meshcat/__init__ (IPython, numpy, PIL: about 3/4 of the child's import time); gem_lite is not
# imported in the child at all.
_SERVER_SCRIPT = r"""
import os, sys, types

HOST, PARENT_PID, PARENT_POLL_S, MESHCAT_DIR = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
package = types.ModuleType("meshcat")
package.__path__ = [MESHCAT_DIR]
sys.modules["meshcat"] = package
import tornado.ioloop
from meshcat.servers.zmqserver import ZMQWebSocketBridge


class LoopbackBridge(ZMQWebSocketBridge):
    def make_app(self):
        app = super().make_app()
        listen = app.listen
        # meshcat calls app.listen(port) while it searches for a free port; tornado binds every
        # interface unless it is given an address.
        app.listen = lambda port, **kw: listen(port, address=HOST, **kw)
        return app


bridge = LoopbackBridge(host=HOST)  # host also binds the ZMQ socket (tcp://HOST:6000+)
# One write (atomic on a pipe) so the parent never closes its end between two of our writes.
os.write(1, ("zmq_url=%s\nweb_url=%s\n" % (bridge.zmq_url, bridge.web_url)).encode())
devnull = os.open(os.devnull, os.O_WRONLY)
os.dup2(devnull, 1)  # the parent stops reading our pipes: later prints must not block or fail
os.dup2(devnull, 2)


def exit_if_orphaned():
    if os.getppid() != PARENT_PID:  # parent died (kernel crash, kill -9): free the ports
        tornado.ioloop.IOLoop.current().stop()


tornado.ioloop.PeriodicCallback(exit_if_orphaned, PARENT_POLL_S * 1000).start()
bridge.run()
"""


def _start_server(startup_timeout_s: float) -> tuple[subprocess.Popen, str, str]:
    """Start the loopback server; returns (process, zmq_url, web_url) or raises ViewerError."""
    meshcat_dir = os.path.dirname(os.path.abspath(meshcat.__file__))
    args = [sys.executable, "-u", "-c", _SERVER_SCRIPT, LOOPBACK, str(os.getpid()), str(_PARENT_POLL_S), meshcat_dir]
    env = dict(os.environ)
    # The child must import this very meshcat (and tornado, zmq beside it), also after sys.path edits.
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [os.path.dirname(meshcat_dir), env.get("PYTHONPATH")]))
    # start_new_session: interrupting a notebook cell must not kill the server (SIGINT to group).
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                            start_new_session=True)
    urls, buf, deadline = {}, b"", time.monotonic() + startup_timeout_s
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while len(urls) < 2 and time.monotonic() < deadline and proc.poll() is None:
            if sel.select(timeout=0.1):
                buf += os.read(proc.stdout.fileno(), 4096)
                for line in buf.decode(errors="replace").split("\n")[:-1]:  # complete lines only
                    key, _, value = line.partition("=")
                    if key in ("zmq_url", "web_url"):
                        urls[key] = value.strip()
    if len(urls) < 2:
        proc.kill()
        _, err = proc.communicate(timeout=5)
        raise ViewerError(f"meshcat server did not start within {startup_timeout_s} s "
                          f"(exit code {proc.returncode}): {err.decode(errors='replace')[-2000:]}")
    proc.stdout.close()
    proc.stderr.close()
    return proc, urls["zmq_url"], urls["web_url"]


def _shutdown(proc: subprocess.Popen, socket: zmq.Socket) -> None:
    """Close the request socket without lingering, then kill and reap the server."""
    socket.close(linger=0)
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=10)


class _LoopbackWindow(ViewerWindow):
    """meshcat ``ViewerWindow`` talking to our loopback server, with timeouts on every request."""

    def __init__(self, timeout_s: float, startup_timeout_s: float):  # noqa: D107 (no super().__init__)
        self.timeout_s = timeout_s
        self.server_proc, self.zmq_url, self.web_url = _start_server(startup_timeout_s)
        try:
            self.connect_zmq()
        except BaseException:
            self.server_proc.kill()
            self.server_proc.wait()
            raise

    def connect_zmq(self) -> None:
        self.zmq_socket = zmq.Context.instance().socket(zmq.REQ)
        ms = int(self.timeout_s * 1000)
        for opt, value in ((zmq.RCVTIMEO, ms), (zmq.SNDTIMEO, ms), (zmq.LINGER, 0)):
            self.zmq_socket.setsockopt(opt, value)
        self.zmq_socket.connect(self.zmq_url)

    def _request(self, frames: list[bytes]) -> bytes:
        if self.zmq_socket.closed:
            raise ViewerError("the viewer is closed")
        if self.server_proc.poll() is not None:
            raise ViewerError(f"meshcat server exited with code {self.server_proc.returncode}")
        try:
            self.zmq_socket.send_multipart(frames)
            return self.zmq_socket.recv()
        except zmq.Again:
            # A REQ socket that missed its reply cannot send again: the window is unusable now.
            self.zmq_socket.close(linger=0)
            raise ViewerError(f"meshcat server did not answer within {self.timeout_s} s; "
                              "the viewer is closed, create a new one") from None

    def send(self, command) -> None:
        data = command.lower()
        self._request([data["type"].encode(), data["path"].encode(), umsgpack.packb(data)])

    def get_scene(self) -> str:
        return self._request([b"get_scene"]).decode("utf-8")

    def request_web_url(self) -> str:
        return self._request([b"url"]).decode("utf-8")

    def wait(self) -> str:
        return self._request([b"wait"]).decode("utf-8")


class LiveViewer:
    """A meshcat server on 127.0.0.1 that mirrors a pybullet client on ``update()``.

    Args:
        client_id: pybullet client to mirror; None to use ``vis`` by hand only.
        timeout_s: longest wait for any one server reply (a big mesh upload takes ~1 s per 9 MB).
        startup_timeout_s: longest wait for the server process to print its URLs.
        root: meshcat group holding the mirrored bodies.

    Use one viewer per kernel (each starts a server process, ~60 MB); ``with LiveViewer(c) as v:``
    or ``close()`` releases it. ``vis`` is the underlying ``meshcat.Visualizer`` for extra drawing.
    """

    def __init__(self, client_id: int | None = None, *, timeout_s: float = 10.0,
                 startup_timeout_s: float = 20.0, root: str = "pybullet"):
        self._window = _LoopbackWindow(timeout_s, startup_timeout_s)
        self._finalizer = weakref.finalize(self, _shutdown, self._window.server_proc,
                                           self._window.zmq_socket)
        self.vis = meshcat.Visualizer(window=self._window)
        self.client_id, self.root, self.scene = client_id, root, None
        if client_id is not None:
            try:
                self.update()
            except BaseException:  # a half-made viewer must not keep a server running
                self.close()
                raise

    @property
    def web_url(self) -> str:
        """URL of the viewer page (``http://127.0.0.1:<port>/static/``)."""
        return self._window.web_url

    @property
    def server_pid(self) -> int:
        """Process id of the meshcat server."""
        return self._window.server_proc.pid

    @property
    def closed(self) -> bool:
        return not self._finalizer.alive

    def update(self) -> None:
        """Send bodies added since the last call, delete removed ones, then move every link node.

        One ``set_transform`` round trip per link node (about 0.25 ms each on loopback).
        """
        if self.client_id is None:
            raise ValueError("this viewer mirrors no pybullet client (client_id=None)")
        if self.closed:
            raise ViewerError("the viewer is closed")
        if self._window.server_proc.poll() is not None:  # fail fast even with nothing to send
            raise ViewerError(f"meshcat server exited with code {self._window.server_proc.returncode}")
        if self.scene is None:
            self.scene = PybulletScene(self.client_id, root=self.root)
            self.vis[self.root].delete()
            added, removed = self.scene.records, []
        else:
            change = self.scene.sync()
            added, removed = change.added_records, change.removed_links
        for node in removed:
            self.vis["/".join(node.path)].delete()
        for rec in added:
            node = self.vis["/".join(rec.path)]
            node.set_object(meshcat_object(rec))
            node.set_transform(rec.X_L_S)
        idx, X_W_L = self.scene.link_world_transforms()
        for i, X in zip(idx, X_W_L):
            self.vis["/".join(self.scene.links[i].path)].set_transform(X)

    def jupyter_cell(self, height: int = 400) -> "IPython.display.HTML":  # noqa: F821
        """Live iframe on ``web_url``; needs a browser on the kernel's machine (local JupyterLab)."""
        return self.vis.jupyter_cell(height=height)

    def render_static(self, height: int = 400) -> "IPython.display.HTML":  # noqa: F821
        """Frozen but orbitable snapshot in an ``srcdoc`` iframe; works for remote kernels too."""
        return self.vis.render_static(height=height)

    def static_html(self) -> str:
        """The current scene as a self-contained HTML page (from the server's scene tree)."""
        return self.vis.static_html()

    def close(self) -> None:
        """Close the socket (linger 0), kill and reap the server. Safe to call more than once."""
        self._finalizer()

    def __enter__(self) -> "LiveViewer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else f"pid {self.server_pid}"
        return f"<LiveViewer {self.web_url} ({state})>"
