"""gem_lite.viz: frames of the pybullet -> meshcat mirror, the replay HTML, the loopback live viewer.

Frame ground truth is pybullet: each test body's collision shape equals its visual shape, so pybullet's
world AABB (``getAABB``) must equal the AABB of the mirrored geometry at the mirrored world transform."""
from __future__ import annotations

import base64
import collections
import contextlib
import gc
import html
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import time
from unittest import mock

import numpy as np
import pybullet as pb
import pytest
import umsgpack

from gem_lite.viz import (LiveViewer, MeshcatRecorder, PybulletScene, ViewerError, decode_commands, show_html,
                          strip_obj_uvs)
from gem_lite.viz.recorder import VIEWER_JS

try:
    import psutil
except ImportError:  # the live-viewer tests are skipped then
    psutil = None

OBJ_MIXED_UV = "\n".join([  # two parts, one with texture coordinates and one without
    "o with_uv", "v 0 0 0", "v 0.1 0 0", "v 0 0.1 0", "v 0 0 0.1", "vt 0 0", "vt 1 0", "vt 0 1",
    "vn 0 0 1", "f 1/1/1 2/2/1 3/3/1", "f 1/1 2/2 4/3",
    "o without_uv", "v 0.2 0.2 0.2", "v 0.3 0.2 0.2", "v 0.2 0.3 0.25", "f 5//1 6//1 7//1", "f 4 5 6", ""])


def _urdf_link(name: str, inertial: str, origin: str, geometry: str) -> str:
    """A URDF link whose visual and collision are the same geometry at the same origin."""
    shapes = "".join(f"<{t}><origin {origin}/><geometry>{geometry}</geometry></{t}>" for t in ("visual", "collision"))
    return (f'<link name="{name}"><inertial><origin {inertial}/><mass value="0.5"/><inertia ixx="0.01" '
            f'iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>{shapes}</link>')


URDF = "".join([  # offset inertial origins (one rotated) and offset visual origins on every link
    '<?xml version="1.0"?><robot name="offset_arm">',
    _urdf_link("base", 'xyz="0.1 0.05 0" rpy="0 0 0.4"', 'xyz="0 0 0.2" rpy="0.3 0 0"',
               '<cylinder length="0.3" radius="0.04"/>'),
    _urdf_link("upper", 'xyz="0 0.07 0.1"', 'xyz="0.02 0 0.15" rpy="0 0.2 0.1"', '<box size="0.05 0.08 0.3"/>'),
    _urdf_link("tip", 'xyz="0.03 0 0"', 'xyz="0 0 0.05"', '<sphere radius="0.03"/>'),
    *(f'<joint name="{c}_joint" type="revolute"><parent link="{p}"/><child link="{c}"/><origin {o}/><axis xyz="{a}"/>'
      '<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>' for p, c, o, a in
      [("base", "upper", 'xyz="0 0 0.4" rpy="0 0 0.5"', "0 1 0"), ("upper", "tip", 'xyz="0 0 0.3"', "1 0 0")]),
    "</robot>"])


# ----------------------------------------------------------------------------- scene
def _shape(client: int, geom: int, **kw) -> tuple[int, int]:
    """(collision, visual) shape ids of one geometry at one origin (pybullet names differ a little)."""
    col_kw = {k.replace("visualFrame", "collisionFrame"): v for k, v in kw.items() if k != "length"}
    return (pb.createCollisionShape(geom, physicsClientId=client, **col_kw),
            pb.createVisualShape(geom, physicsClientId=client, **{k: v for k, v in kw.items() if k != "height"}))


@pytest.fixture
def client():
    cid = pb.connect(pb.DIRECT)
    yield cid
    pb.disconnect(physicsClientId=cid)


@pytest.fixture
def scene_ids(client, tmp_path) -> dict[str, int]:
    """Bodies with offset inertial and visual origins; name -> body id."""
    quat, cid = pb.getQuaternionFromEuler, {"physicsClientId": client}
    col, vis = _shape(client, pb.GEOM_BOX, halfExtents=[0.05, 0.03, 0.02],
                      visualFramePosition=[0, 0, 0.2], visualFrameOrientation=quat([0, 0, 0.5]))
    ids = {"box": pb.createMultiBody(1.0, col, vis, basePosition=[1, 0.5, 0.3], baseOrientation=quat([0.1, 0.2, 0.3]),
                                     baseInertialFramePosition=[0.1, 0, 0], **cid)}
    (tmp_path / "arm.urdf").write_text(URDF)  # implicit cylinders: no hull approximation, exact AABBs
    ids["arm"] = pb.loadURDF(str(tmp_path / "arm.urdf"), [-0.5, 0.2, 0.1], quat([0, 0, 0.7]), useFixedBase=True,
                             flags=pb.URDF_USE_IMPLICIT_CYLINDER, **cid)
    for joint, angle in enumerate([0.6, -0.9]):
        pb.resetJointState(ids["arm"], joint, angle, **cid)
    # Capsule chain at 90 deg angles: Bullet's capsule AABB (a transformed box) is tight only then.
    col, vis = _shape(client, pb.GEOM_CAPSULE, radius=0.02, length=0.2, height=0.2, visualFramePosition=[0, 0, 0.12])
    ids["chain"] = pb.createMultiBody(
        1.0, col, vis, basePosition=[0, -1, 0.5], baseInertialFramePosition=[0, 0.05, 0],
        linkMasses=[1, 1], linkCollisionShapeIndices=[col, col], linkVisualShapeIndices=[vis, vis],
        linkPositions=[[0, 0, 0.3]] * 2, linkOrientations=[[0, 0, 0, 1]] * 2,
        linkInertialFramePositions=[[0.05, 0, 0.02]] * 2, linkInertialFrameOrientations=[[0, 0, 0, 1]] * 2,
        linkParentIndices=[0, 1], linkJointTypes=[pb.JOINT_REVOLUTE] * 2, linkJointAxis=[[1, 0, 0]] * 2, **cid)
    pb.resetJointState(ids["chain"], 0, np.pi / 2, **cid)
    (tmp_path / "mixed_uv.obj").write_text(OBJ_MIXED_UV)
    col, vis = _shape(client, pb.GEOM_MESH, fileName=str(tmp_path / "mixed_uv.obj"), meshScale=[2, 1, 0.5],
                      visualFramePosition=[0.01, 0, 0.03])
    ids["mesh"] = pb.createMultiBody(0.5, col, vis, basePosition=[0.3, 0.3, 0.8], baseOrientation=quat([0, 0, 1.0]),
                                     baseInertialFramePosition=[0.05, 0, 0], **cid)
    col, vis = _shape(client, pb.GEOM_PLANE)
    ids["plane"] = pb.createMultiBody(0, col, vis, basePosition=[0, 0, -0.1], **cid)
    return ids


def _add_ball(client: int, xyz=(0, 0, 1), rgba=(1, 1, 1, 1)) -> int:
    vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.05, rgbaColor=rgba, physicsClientId=client)
    return pb.createMultiBody(0, -1, vis, basePosition=list(xyz), physicsClientId=client)


# ----------------------------------------------------------------------------- frames
def _box_transform(lo: np.ndarray, hi: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """AABB of the box [lo, hi] mapped by X (4, 4), the way Bullet's btTransformAabb does it."""
    c, h = X[:3, :3] @ ((lo + hi) / 2) + X[:3, 3], np.abs(X[:3, :3]) @ ((hi - lo) / 2)
    return c - h, c + h


def _pose(pos, quat_xyzw) -> np.ndarray:
    """4x4 transform built with pybullet's own quaternion conversion, not the code under test."""
    return np.block([[np.reshape(pb.getMatrixFromQuaternion(quat_xyzw), (3, 3)), np.reshape(pos, (3, 1))],
                     [np.array([[0.0, 0, 0, 1]])]])


def _com_frame(client: int, body: int, link: int) -> np.ndarray:
    """X_W_C from pybullet: the base or link centre-of-mass frame."""
    return _pose(*pb.getBasePositionAndOrientation(body, physicsClientId=client) if link < 0 else
                 pb.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)[0:2])


def _bullet_style_aabb(rec, X_C_S: np.ndarray, X_W_C: np.ndarray, compound_margin: float):
    """World AABB (lo, hi) of a mirrored shape, computed the way Bullet computes a link's AABB.

    Bullet keeps a link's shapes in a compound at the link's centre-of-mass frame C: each child's local
    AABB is box-transformed to C (spheres: centre +- r), then C's AABB to the world. Convex hulls (meshes)
    carry a 0.002 m margin in their own frame; URDF compounds a 0.001 m margin (pybullet's default) in C.
    """
    if rec.kind == "sphere":
        lo, hi = X_C_S[:3, 3] - rec.size[0], X_C_S[:3, 3] + rec.size[0]
    elif rec.kind == "mesh":
        scale = np.linalg.norm(rec.X_L_S[:3, :3], axis=0)
        pts = np.array([ln.split()[1:4] for ln in open(rec.mesh_file) if ln.startswith("v ")], float) * scale
        lo, hi = _box_transform(pts.min(0) - 0.002, pts.max(0) + 0.002, X_C_S @ np.diag([*(1 / scale), 1.0]))
    else:  # meshcat cylinders run along their local +Y
        half = np.asarray(rec.size) / 2 if rec.kind == "box" else np.array([rec.size[1], rec.size[0] / 2, rec.size[1]])
        lo, hi = _box_transform(-half, half, X_C_S)
    return _box_transform(lo - compound_margin, hi + compound_margin, X_W_C)


def frame_errors(scene: PybulletScene, X_W_S: np.ndarray) -> dict[tuple[int, int], float]:
    """Largest |mirrored AABB - pybullet AABB| per (body, link), metres; a link's records merged."""
    boxes = collections.defaultdict(list)
    for rec, X in zip(scene.records, X_W_S):
        if rec.source == "plane":  # pybullet's plane AABB is +-1e30: checked by hand below
            continue
        X_W_C = _com_frame(scene.client_id, rec.body, rec.link)
        urdf = pb.getBodyInfo(rec.body, physicsClientId=scene.client_id)[1] == b"offset_arm"
        boxes[(rec.body, rec.link)].append(_bullet_style_aabb(rec, np.linalg.inv(X_W_C) @ X, X_W_C, 0.001 * urdf))
    merged = {key: (np.min([p[0] for p in parts], 0), np.max([p[1] for p in parts], 0)) for key, parts in boxes.items()}
    return {(body, link): float(np.abs(np.array(box) - pb.getAABB(body, link, physicsClientId=scene.client_id)).max())
            for (body, link), box in merged.items()}


def _mutated(bug: str):
    """A deliberately broken bridge (mutation control): the frame test must reject it."""
    def transforms(scene: PybulletScene) -> np.ndarray:
        out, cid = scene.shape_world_transforms(), scene.client_id
        for n, rec in enumerate(scene.records):
            if bug == "ignores_inertial_offset" and rec.link < 0:  # base COM frame used as link frame
                out[n] = _com_frame(cid, rec.body, -1) @ rec.X_L_S
            elif bug == "link_com_not_link_frame" and rec.link >= 0:  # getLinkState[0:2] is the COM
                out[n] = _com_frame(cid, rec.body, rec.link) @ rec.X_L_S
            elif bug == "cylinder_axis_y" and rec.kind == "cylinder":  # undo the +90 deg about X
                out[n] = out[n] @ np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]])
        return out
    return transforms


@pytest.mark.parametrize("bug, moved", [(None, False), (None, True), ("ignores_inertial_offset", False),
                                        ("link_com_not_link_frame", False), ("cylinder_axis_y", False)],
                         ids=["mirror", "mirror_moved", "ignores_inertial_offset", "link_com", "cylinder_axis_y"])
def test_frames_match_pybullet_aabbs(client, scene_ids, bug, moved):
    scene = PybulletScene(client)
    if moved:  # physics moves the free bodies, a velocity motor the arm
        pb.setGravity(0, 0, -9.8, physicsClientId=client)
        pb.setJointMotorControlArray(scene_ids["arm"], [0, 1], pb.VELOCITY_CONTROL, targetVelocities=[1.0, -2.0],
                                     physicsClientId=client)
        for _ in range(30):
            pb.stepSimulation(physicsClientId=client)
    errors = frame_errors(scene, _mutated(bug)(scene) if bug else scene.shape_world_transforms())
    if moved:  # the capsule chain tumbles off its 90 deg angles (see scene_ids)
        errors = {k: v for k, v in errors.items() if k[0] != scene_ids["chain"]}
    assert len(errors) == (5 if moved else 8)  # box, arm x3, chain x3, mesh: every drawn link compared
    assert max(errors.values()) < 1e-5 if bug is None else max(errors.values()) > 1e-2, errors  # mutants: clearly


def test_hand_computed_box_and_cylinder_axis(client, scene_ids):
    """Box: base link at (1, 0.5, 0.3), inertial x=0.1 (must not matter), visual z=0.2 in L."""
    scene = PybulletScene(client)
    X = {r.body: T for r, T in zip(scene.records, scene.shape_world_transforms()) if r.link == -1}
    rot = lambda rpy: _pose([0, 0, 0], pb.getQuaternionFromEuler(rpy))[:3, :3]  # noqa: E731
    np.testing.assert_allclose(X[scene_ids["box"]][:3, 3], [1, 0.5, 0.3] + rot([0.1, 0.2, 0.3]) @ [0, 0, 0.2],
                               atol=1e-6)
    # URDF base link at (-0.5, 0.2, 0.1) yaw 0.7, visual rpy (0.3, 0, 0): meshcat's +Y axis = visual +Z.
    cyl = X[scene_ids["arm"]]
    np.testing.assert_allclose(cyl[:3, 1], rot([0, 0, 0.7]) @ rot([0.3, 0, 0])[:, 2], atol=1e-6)
    np.testing.assert_allclose(cyl[:3, 3], [-0.5, 0.2, 0.1] + rot([0, 0, 0.7]) @ [0, 0, 0.2], atol=1e-6)
    assert X[scene_ids["plane"]][2, 3] + 0.001 == pytest.approx(-0.1)  # slab's top face is z = -0.1


# ----------------------------------------------------------------------------- replay HTML
_GEOMETRY_TYPES = {  # pybullet visual geometry -> meshcat geometry types it must become (no meshcat capsule)
    pb.GEOM_BOX: ["BoxGeometry"], pb.GEOM_SPHERE: ["SphereGeometry"], pb.GEOM_CYLINDER: ["CylinderGeometry"],
    pb.GEOM_MESH: ["_meshfile"], pb.GEOM_PLANE: ["BoxGeometry"],
    pb.GEOM_CAPSULE: ["CylinderGeometry", "SphereGeometry", "SphereGeometry"]}


def _expected_shapes(client: int) -> collections.Counter:
    """(body, link, meshcat geometry type) for every row of getVisualShapeData in the client."""
    out = collections.Counter()
    for body in (pb.getBodyUniqueId(i, physicsClientId=client) for i in range(pb.getNumBodies(physicsClientId=client))):
        for row in pb.getVisualShapeData(body, physicsClientId=client):
            out.update((body, row[1], t) for t in _GEOMETRY_TYPES[row[2]])
    return out


def _embedded_shapes(commands: list[dict]) -> collections.Counter:
    """The same triples read back from set_object commands (path /meshcat/pybullet/<id>_<name>/<link>/...)."""
    out = collections.Counter()
    for cmd in (c for c in commands if c["type"] == "set_object"):
        parts = cmd["path"].split("/")
        link = -1 if parts[4] == "base" else int(re.match(r"link(\d+)_", parts[4]).group(1))
        out[(int(parts[3].split("_")[0]), link, cmd["object"]["geometries"][0]["type"])] += 1
    return out


@pytest.fixture
def recording(client, scene_ids):
    """Four frames of the free bodies falling; ``rec.truth`` holds the link poses at each capture."""
    pb.setGravity(0, 0, -9.8, physicsClientId=client)
    rec, rec.truth = MeshcatRecorder(client, fps=24), []
    for step in range(12):
        pb.stepSimulation(physicsClientId=client)
        if step % 3 == 0:
            rec.capture(step)  # as a simulator's per-frame callback would call it
            rec.truth.append(rec.scene.link_world_transforms())
    return rec


def test_html_contains_every_visual_shape(client, recording):
    commands = decode_commands(recording.to_html())
    assert _embedded_shapes(commands) == _expected_shapes(client)
    mesh = [g for c in commands if "object" in c for g in c["object"]["geometries"] if g["type"] == "_meshfile"]
    assert len(mesh) == 1 and mesh[0]["format"] == "obj" and mesh[0]["data"] == strip_obj_uvs(OBJ_MIXED_UV)
    faces = [ln for ln in mesh[0]["data"].splitlines() if ln.startswith("f ")]  # UVs gone, normals kept
    assert faces == ["f 1//1 2//1 3//1", "f 1 2 4", "f 5//1 6//1 7//1", "f 4 5 6"] and "vt " not in mesh[0]["data"]


def _interp(keys: list[dict], frame: int) -> np.ndarray:
    """A track's value at ``frame``, linear between keys as three.js does (slerp = lerp on equal keys)."""
    t = [k["time"] for k in keys]
    return np.array([np.interp(frame, t, [k["value"][d] for k in keys]) for d in range(len(keys[0]["value"]))])


def test_html_animation_reproduces_every_captured_pose(recording):
    commands, links = decode_commands(recording.to_html()), recording.scene.links
    assert commands[-1]["type"] == "set_animation" and commands[-1]["options"]["play"] is True
    clips = {a["path"]: {t["name"]: t["keys"] for t in a["clip"]["tracks"]} for a in commands[-1]["animations"]}
    still = {c["path"]: np.reshape(c["matrix"], (4, 4)).T for c in commands if c["type"] == "set_transform"}
    assert 0 < len(clips) < len(links)  # falling bodies are animated, the fixed arm base and plane not
    for frame, (idx, X_W_L) in enumerate(recording.truth):
        for i, X in zip(idx, X_W_L):
            path = "/meshcat/" + "/".join(links[i].path)
            if path not in clips:  # a node without a clip must be still at its static transform
                np.testing.assert_allclose(still[path], X, atol=1e-6)
                continue
            pos, quat = (_interp(clips[path][name], frame) for name in (".position", ".quaternion"))
            np.testing.assert_allclose(pos, X[:3, 3], atol=1e-6)
            np.testing.assert_allclose(_pose([0, 0, 0], quat)[:3, :3], X[:3, :3], atol=1e-6)  # (x, y, z, w)


def test_html_frames_the_table(recording):
    """The page's camera orbits the middle of the workspace (x 0.25-0.75, y -0.5-0.5), from above it;
    meshcat's default orbits the world origin, where the robot base stands."""
    commands = decode_commands(recording.to_html())
    target = [c for c in commands if c["path"] == "/Cameras/default" and c["type"] == "set_transform"]
    offset = [c for c in commands if c["path"] == "/Cameras/default/rotated/<object>" and c["type"] == "set_property"]
    assert len(target) == len(offset) == 1
    x, y, z = np.reshape(target[0]["matrix"], (4, 4)).T[:3, 3]
    assert (x, y) == (0.5, 0.0) and 0 <= z < 0.1
    assert offset[0]["property"] == "position" and offset[0]["value"][1] > 0.3  # three.js y is world up


def test_html_is_self_contained_deterministic_and_saved_atomically(recording, tmp_path, monkeypatch):
    page = recording.to_html()
    bundle = VIEWER_JS.read_text(encoding="utf-8").replace("</script", "<\\/script")
    assert bundle in page
    assert "http://" not in page.replace(bundle, "") and "https://" not in page.replace(bundle, "")
    assert re.search(r"<(script|link|img|iframe)[^>]*\b(src|href)=", page) is None and page.count("<script") == 3
    assert html.escape(page, quote=True) in show_html(page).data  # the notebook helper: an srcdoc iframe
    assert recording.to_html() == page  # deterministic uuids: same episode, same bytes
    folder = tmp_path / "out"
    target = recording.save_html(folder / "replay.html")
    assert target.read_text(encoding="utf-8") == recording.to_html() and os.listdir(folder) == ["replay.html"]
    target.write_text("previous")
    monkeypatch.setattr(os, "fsync", mock.Mock(side_effect=OSError("disk full")))
    with pytest.raises(OSError, match="disk full"):
        recording.save_html(target)
    assert target.read_text() == "previous" and os.listdir(folder) == ["replay.html"]  # no temp file left


def test_bodies_added_and_removed_during_recording(client):
    first = _add_ball(client)
    rec = MeshcatRecorder(client)
    rec.capture()
    second = _add_ball(client, (0.5, 0, 1))
    rec.capture()
    pb.removeBody(first, physicsClientId=client)
    assert _add_ball(client, rgba=(1, 0, 0, 1)) == first  # pybullet reuses the id: a new, red body
    rec.capture()
    commands = decode_commands(rec.to_html())
    visible = {a["path"].split("/")[3]: [(k["time"], k["value"]) for t in a["clip"]["tracks"]
                                         if t["name"] == ".visible" for k in t["keys"]]
               for a in commands[-1]["animations"]}  # discrete track: keys where visibility changes
    assert visible == {"0_body": [(0, True), (2, False)], "1_body": [(0, False), (1, True), (2, True)],
                       "0_body_g1": [(0, False), (2, True)]} and (first, second) == (0, 1)
    hidden = [c["path"].split("/")[3] for c in commands if c["type"] == "set_property" and c["value"] is False]
    assert hidden == ["1_body", "0_body_g1"]  # absent in frame 0


@pytest.mark.skipif(shutil.which("node") is None, reason="needs node")
def test_loader_script_feeds_every_command_in_order(recording, tmp_path):
    """Runs the page's own loader script under node with a stub viewer (no browser needed)."""
    page = recording.to_html()
    data = re.search(r'<script id="gem-lite-commands" type="application/json">(.*?)</script>', page, re.S).group(1)
    stub = ("const seen = []; const document = {getElementById: (id) => id === 'gem-lite-commands' ? "
            f"{{textContent: {json.dumps(data)}}} : {{}}}}; const MeshCat = {{Viewer: function () {{ "
            "this.handle_command_bytearray = (b) => seen.push(Buffer.from(b).toString('base64')); }};")
    script, loader = tmp_path / "loader.js", page.rsplit("<script>", 1)[1].split("</script>", 1)[0]
    script.write_text(stub + loader + "console.log(JSON.stringify(seen));")
    out = subprocess.run([shutil.which("node"), str(script)], capture_output=True, text=True, timeout=30, check=True)
    assert json.loads(out.stdout) == json.loads(data)


# ----------------------------------------------------------------------------- live viewer
def _can_listen_on_loopback() -> bool:
    with socket.socket() as s, contextlib.suppress(OSError):
        return s.bind(("127.0.0.1", 0)) is None  # None: bound
    return False


live = pytest.mark.skipif(psutil is None or not _can_listen_on_loopback(), reason="needs psutil, loopback ports")


def _server_scene(viewer: LiveViewer) -> list[dict]:
    """The commands in the static page that meshcat's own server writes (one data: URL each)."""
    found = re.findall(r'fetch\("data:application/octet-binary;base64,([^"]*)"\)', viewer.static_html())
    return [umsgpack.unpackb(base64.b64decode(b)) for b in found]


@live
def test_live_viewer_listens_on_loopback_only_and_mirrors(client, scene_ids):
    with LiveViewer(client) as viewer:
        sockets = [c.laddr.ip for c in psutil.Process(viewer.server_pid).net_connections("inet")
                   if c.status == psutil.CONN_LISTEN]
        assert sockets == ["127.0.0.1"] * 2, sockets  # ZMQ + HTTP, both on loopback only
        assert viewer.web_url.startswith("http://127.0.0.1:") and viewer.web_url in viewer.jupyter_cell().data
        pb.resetBasePositionAndOrientation(scene_ids["box"], [0.2, -0.3, 0.4], [0, 0, 0, 1], physicsClientId=client)
        viewer.update()
        commands = _server_scene(viewer)
        assert _embedded_shapes(commands) == _expected_shapes(client)
        box = "/meshcat/" + "/".join(next(n.path for n in viewer.scene.links if n.body == scene_ids["box"]))
        moved = [c for c in commands if c["type"] == "set_transform" and c["path"] == box][-1]
        X_W_L = np.reshape(moved["matrix"], (4, 4)).T  # meshcat sends column-major; COM placed, link -0.1 in x
        np.testing.assert_allclose(X_W_L[:3, 3], [0.2 - 0.1, -0.3, 0.4], atol=1e-6)
        pb.removeBody(scene_ids["box"], physicsClientId=client)
        _add_ball(client)
        viewer.update()  # the box's nodes deleted, the ball's sent
        assert _embedded_shapes(_server_scene(viewer)) == _expected_shapes(client)


@live
@pytest.mark.parametrize("how", ["killed", "stopped"])
def test_dead_server_raises_instead_of_hanging(client, how):
    _add_ball(client)  # so that update() has a transform to send
    with LiveViewer(client, timeout_s=0.5) as viewer:
        os.kill(viewer.server_pid, signal.SIGKILL if how == "killed" else signal.SIGSTOP)
        start = time.monotonic()
        with pytest.raises(ViewerError):
            viewer.update()
        assert time.monotonic() - start < 5
    assert viewer.closed


@live
def test_close_kills_server_and_twenty_cycles_leave_none(client):
    _add_ball(client)
    pids = []
    for i in range(20):
        viewer = LiveViewer(client)
        pids.append(viewer.server_pid)
        if i % 2:
            viewer.close()
            assert not psutil.pid_exists(pids[-1]) and viewer.closed  # killed and reaped at once
            viewer.close()  # idempotent
            with pytest.raises(ViewerError, match="closed"):
                viewer.update()
        else:  # a forgotten viewer is cleaned up when garbage-collected
            del viewer
            gc.collect()
    assert [p for p in pids if psutil.pid_exists(p)] == [], "servers left running"  # zombies count as alive
