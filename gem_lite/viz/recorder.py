"""Server-less meshcat recorder: a self-contained HTML replay of a pybullet episode.

No server, no ports, no subprocess, so it cannot hang or leak; it works in CI and on remote kernels.
The page is meshcat's own viewer bundle (``meshcat/viewer/dist/main.min.js`` of the installed
package) plus the scene as meshcat commands, encoded exactly as meshcat's server does (command
``.lower()`` -> msgpack), plus one ``meshcat.animation.Animation`` of the captured frames.

Pinned: this uses meshcat 0.3.2 internals (command classes, bundle location, the viewer's
``handle_command_bytearray``); ``pyproject.toml`` pins ``meshcat==0.3.2`` for that reason.

Hooking into a simulator: ``capture`` is the per-frame callback and ignores any arguments, e.g.
``env.frame_callbacks.append(recorder.capture)``. For real-time playback pass
``fps = physics rate / physics steps per callback`` (480 Hz / 10 = 48 with the kit's defaults).
"""
from __future__ import annotations

import base64
import html as html_lib
import json
import os
from pathlib import Path as FsPath

from gem_lite.viz.scene import PybulletScene, meshcat_object, pose_to_matrix  # first: it imports meshcat quietly

import meshcat
import numpy as np
import umsgpack
from meshcat.animation import AnimationClip, AnimationTrack
from meshcat.commands import SetAnimation, SetObject, SetProperty, SetTransform
from meshcat.path import Path

from gem_lite.io import atomic_write_bytes

from ..errors import InputError, MissingError

VIEWER_JS = FsPath(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
MESHCAT_ROOT = ("meshcat",)  # every meshcat viewer path starts here


def encode_command(command) -> bytes:
    """msgpack bytes of one meshcat command, the same bytes meshcat's server would forward."""
    return umsgpack.packb(command.lower())


def decode_commands(page: str) -> list[dict]:
    """The meshcat commands embedded in a page written by ``MeshcatRecorder`` (for tests/debugging)."""
    start = page.index('<script id="gem-lite-commands" type="application/json">')
    body = page[page.index(">", start) + 1: page.index("</script>", start)]
    return [umsgpack.unpackb(base64.b64decode(s)) for s in json.loads(body)]


_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>{viewer_js}</script>
<script id="gem-lite-commands" type="application/json">{commands}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
// Decoded synchronously and in order (no fetch of data: URLs) so that the animation always
// arrives after the objects it moves.
JSON.parse(document.getElementById("gem-lite-commands").textContent).forEach(function (b64) {{
  var raw = atob(b64), bytes = new Uint8Array(raw.length);
  for (var i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
  viewer.handle_command_bytearray(bytes);
}});
</script>
</body>
</html>
"""


class MeshcatRecorder:
    """Records the world poses of every visual shape of a pybullet client, frame by frame.

    Args:
        client_id: pybullet physics client to mirror (always passed explicitly).
        fps: playback frames per second of the replay (one captured frame = one animation frame).
        root: name of the meshcat group that holds the mirrored bodies.

    Memory: 7 floats per link node per frame (position metres, quaternion x, y, z, w).
    Bodies added after construction appear from the first frame captured after they exist; bodies
    removed are hidden from the first frame after removal (``visible`` animation track).
    """

    def __init__(self, client_id: int, fps: float = 30.0, root: str = "pybullet"):
        if fps <= 0:
            raise InputError(f"fps must be positive, got {fps}")
        self.scene = PybulletScene(client_id, root=root)
        self.fps = float(fps)
        self._frames: list[tuple[np.ndarray, np.ndarray]] = []  # (node indices (K,), poses (K, 7))

    @property
    def num_frames(self) -> int:
        """Number of frames captured so far."""
        return len(self._frames)

    def capture(self, *_ignored: object, **_ignored_kw: object) -> int:
        """Append one frame with the current world pose of every link node; returns its index.

        Extra arguments (a step counter or an env passed by a simulator callback) are ignored so
        that this method can be handed over as a per-frame callback as it is.
        """
        self.scene.sync()
        idx, pos, quat = self.scene.link_world_poses()
        self._frames.append((idx, np.concatenate([pos, quat], axis=1)))
        return len(self._frames) - 1

    def clear(self) -> None:
        """Forget the captured frames (the scene records are kept)."""
        self._frames.clear()

    def _pose_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(F, L, 7) poses and (F, L) presence. Where a node is absent it holds its last known pose
        (its first one before it appears), so hidden nodes never jump to the origin."""
        n_frames, n_links = len(self._frames), len(self.scene.links)
        poses = np.full((n_frames, n_links, 7), np.nan)
        for f, (idx, p) in enumerate(self._frames):
            poses[f, idx] = p
        present = ~np.isnan(poses[..., 0])
        for j in range(n_links):
            seen = np.flatnonzero(present[:, j])
            if len(seen):
                last_seen = np.searchsorted(seen, np.arange(n_frames), side="right") - 1
                poses[:, j] = poses[seen[np.maximum(last_seen, 0)], j]
        return poses, present

    def commands(self, repetitions: int = 1) -> list[bytes]:
        """Every meshcat command of the replay, msgpack-encoded, in the order the page applies them.

        Objects and their static shape transforms X_L_S first, then each link node's first pose
        (so the page is correct even before the animation plays), then the animation.
        """
        cmds, animation = self.scene_commands(repetitions)
        cmds += camera_commands()
        if animation.animation.clips:  # nothing moved (or one frame): a still scene, no animation
            cmds.append(encode_command(animation))
        return cmds

    def scene_commands(self, repetitions: int = 1) -> tuple[list[bytes], SetAnimation]:
        """(the objects, their static transforms and first poses, as encoded commands; the
        animation, not yet encoded): ``commands`` without the camera, so that several recorders
        can share one page (``combined_html``)."""
        cmds = []
        for rec in self.scene.records:
            path = Path(MESHCAT_ROOT + rec.path)
            cmds.append(encode_command(SetObject(meshcat_object(rec), path=path)))
            cmds.append(encode_command(SetTransform(rec.X_L_S, path)))
        if not self._frames:
            self.capture()  # a page with no frame would show every link at the origin
        poses, present = self._pose_table()
        for j, node in enumerate(self.scene.links):
            path = Path(MESHCAT_ROOT + node.path)
            if not present[:, j].any():
                cmds.append(encode_command(SetProperty("visible", False, path)))
                continue
            cmds.append(encode_command(SetTransform(_pose_matrix(poses[0, j]), path)))
            if not present[0, j]:
                cmds.append(encode_command(SetProperty("visible", False, path)))
        return cmds, self._animation(poses, present, repetitions)

    def _animation(self, poses: np.ndarray, present: np.ndarray, repetitions: int) -> SetAnimation:
        """One AnimationClip per link node that moves or appears/disappears.

        Tracks: position + quaternion (three.js order x, y, z, w, the same as pybullet) at the key
        frames of ``_key_frames``; ``visible`` (discrete) at the frames where it changes.
        """
        anim = meshcat.animation.Animation(default_framerate=self.fps)
        last = len(poses) - 1
        for j, node in enumerate(self.scene.links):
            moves, blinks = bool((poses[:, j] != poses[0, j]).any()), not present[:, j].all()
            if not present[:, j].any() or not (moves or blinks):
                continue  # the static SetTransform of commands() already places it
            keys = _key_frames(poses[:, j]).tolist()
            tracks = {"position": AnimationTrack("position", "vector3", keys, poses[keys, j, :3].tolist()),
                      "quaternion": AnimationTrack("quaternion", "quaternion", keys, poses[keys, j, 3:].tolist())}
            if blinks:
                changes = np.flatnonzero(np.r_[True, present[1:, j] != present[:-1, j]]).tolist()
                changes += [last] if changes[-1] != last else []
                tracks["visible"] = AnimationTrack("visible", "boolean", changes,
                                                   [bool(present[f, j]) for f in changes])
            anim.clips[Path(MESHCAT_ROOT + node.path)] = AnimationClip(tracks, fps=self.fps)
        return SetAnimation(anim, play=True, repetitions=repetitions)

    def to_html(self, title: str = "gem_lite replay", repetitions: int = 1) -> str:
        """The self-contained replay page (viewer JS + scene + animation); needs no network."""
        return _page(self.commands(repetitions), title)

    def save_html(self, path: str | os.PathLike, **kwargs) -> FsPath:
        """Write ``to_html(**kwargs)`` to ``path`` atomically (temp file + rename); returns the path."""
        return atomic_write_bytes(path, self.to_html(**kwargs).encode("utf-8"))


def combined_html(recorders: list["MeshcatRecorder"], offsets, title: str = "gem_lite replay") -> str:
    """One page of several recorders (distinct ``root`` names, the same captured frames, e.g. K
    composed tables captured by one callback): recorder k's group is shifted by ``offsets[k]``
    (x, y, z) world metres, and their animations play as one."""
    roots = [r.scene.root for r in recorders]
    if len(set(roots)) != len(roots) or len({r.num_frames for r in recorders}) > 1:
        raise InputError(f"combined_html needs recorders with distinct roots and equal frame counts; got roots "
                         f"{roots}, frames {[r.num_frames for r in recorders]}")
    cmds, clips = [], {}
    for recorder, offset in zip(recorders, offsets):
        shift = np.eye(4)
        shift[:3, 3] = offset
        cmds.append(encode_command(SetTransform(shift, Path(MESHCAT_ROOT + recorder.scene.root))))
        scene, animation = recorder.scene_commands()
        cmds += scene
        clips.update(animation.animation.clips)
    middle = np.asarray(CAMERA_TARGET) + np.mean(np.asarray(offsets, float), axis=0)
    cmds += camera_commands(tuple(middle), distance=len(recorders))  # back off until every table is in view
    if clips:
        merged = meshcat.animation.Animation(default_framerate=recorders[0].fps)
        merged.clips = clips
        cmds.append(encode_command(SetAnimation(merged, play=True, repetitions=1)))
    return _page(cmds, title)


def _page(commands: list[bytes], title: str) -> str:
    """The self-contained page of encoded meshcat commands."""
    encoded = [base64.b64encode(c).decode("ascii") for c in commands]
    return _PAGE.format(title=html_lib.escape(title), viewer_js=_viewer_js(), commands=json.dumps(encoded))


CAMERA_TARGET = (0.5, 0.0, 0.05)
"""World point (metres) the replay's camera orbits: the middle of the workspace (x 0.25-0.75, y -0.5-0.5)."""
CAMERA_OFFSET = (0.85, 0.0, 0.75)
"""Camera position relative to the target, world metres: beyond the table's far edge, facing the
robot, high enough to see into bowls and boxes. meshcat's default camera sits at (3, 1, 1) from the
origin, where the table fills a tenth of the page."""


def camera_commands(target_xyz=CAMERA_TARGET, distance: float = 1.0) -> list[bytes]:
    """meshcat commands that frame the table: the orbit target (world metres), then the camera's
    offset from it (``CAMERA_OFFSET`` times ``distance``).

    The camera node ``/Cameras/default/rotated`` is turned so that its y axis is world z (three.js is
    y-up), so a world offset (dx, dy, dz) is (dx, dz, -dy) there.
    """
    dx, dy, dz = distance * np.asarray(CAMERA_OFFSET)
    target = np.eye(4)
    target[:3, 3] = target_xyz
    position = [float(dx), float(dz), float(-dy)]
    return [encode_command(SetTransform(target, Path(("Cameras", "default")))),
            encode_command(SetProperty("position", position, Path(("Cameras", "default", "rotated", "<object>"))))]


def _key_frames(values: np.ndarray) -> np.ndarray:
    """Indices of the frames of (F, D) ``values`` to keep as animation keys.

    A frame is dropped only inside a run of equal values (equal to both neighbours), so linear and
    slerp interpolation between the kept keys reproduces every frame exactly. The first and last
    frames are always kept, so every clip spans the whole episode.
    """
    keep = np.ones(len(values), dtype=bool)
    if len(values) > 2:
        keep[1:-1] = ~((values[1:-1] == values[:-2]).all(1) & (values[1:-1] == values[2:]).all(1))
    return np.flatnonzero(keep)


def _pose_matrix(pose7: np.ndarray) -> np.ndarray:
    """(7,) position (metres) + quaternion (x, y, z, w) -> (4, 4) transform."""
    return pose_to_matrix(pose7[:3], pose7[3:])


def _viewer_js() -> str:
    """meshcat's bundled viewer, made safe to inline: '</script' inside it would end the tag."""
    if not VIEWER_JS.is_file():
        raise MissingError(f"meshcat viewer bundle not found at {VIEWER_JS}; "
                           "gem_lite needs meshcat==0.3.2 (pip install meshcat==0.3.2)")
    return VIEWER_JS.read_text(encoding="utf-8").replace("</script", "<\\/script")


def show_html(page: str, height: int = 400) -> "IPython.display.HTML":  # noqa: F821 (lazy import)
    """IPython HTML that shows a self-contained page in an iframe (``srcdoc``); works on any kernel."""
    from IPython.display import HTML

    return HTML(f'<div style="height: {int(height)}px; width: 100%; resize: both; overflow: hidden">'
                f'<iframe srcdoc="{html_lib.escape(page, quote=True)}" '
                'style="width: 100%; height: 100%; border: none"></iframe></div>')
