"""Mirror of a pybullet client's visual shapes as meshcat scene-tree records.

Everything is read from ``getVisualShapeData`` (no URDF parsing): it already resolves mesh paths,
includes primitives and bakes in ``globalScaling``. Every pybullet call passes ``physicsClientId``.

Frames and units (metres; 4x4 homogeneous transforms ``X_a_b`` map points in frame b to frame a):
    W  world frame.
    L  URDF link frame. For the base, ``getBasePositionAndOrientation`` returns the base *centre of
       mass* frame C, so X_W_L = X_W_C @ inv(X_L_C) with X_L_C = ``getDynamicsInfo(body, -1)[3:5]``.
       For links, ``getLinkState(..., computeForwardKinematics=True)[4:6]`` is already X_W_L.
    S  meshcat shape frame. X_L_S = visual origin (``getVisualShapeData()[5:7]``, relative to L)
       @ geometry fix (cylinder +Y -> +Z, mesh scale, plane slab offset).

meshcat tree: ``<root>/<body>/<link>`` nodes carry the rigid X_W_L (animated, position + quaternion);
their ``visual<k>`` children carry the static X_L_S and the geometry. Scale lives only in X_L_S
because meshcat animations carry position and quaternion only.

Geometry mapping (pybullet dims -> meshcat):
    box       dims = full extents               -> Box(dims)
    sphere    dims = (radius, 0, 0)             -> Sphere(radius)
    cylinder  dims = (length, radius)           -> Cylinder(length, radius), +90 deg about X
    capsule   dims = (length, radius); length is the cylinder part between the two sphere centres.
              meshcat has no capsule: approximated by a cylinder plus two full spheres at +-length/2
              (exact outline, the spheres' inner halves are hidden inside the cylinder).
    mesh      dims = mesh scale                 -> OBJ/STL/DAE file, diag(scale) in X_L_S. OBJ
              texture coordinates are stripped: the viewer silently drops multi-part OBJs that mix
              parts with and without UVs. Colours from .mtl/textures are not carried (rgba only).
    plane     dims not reported; pybullet does not draw plane visuals itself. Shown as a thin
              PLANE_SIZE_M square slab whose top face is the local z = 0 plane (normal +Z assumed:
              ``getVisualShapeData`` does not report the plane normal).
    in-memory mesh (created from vertices; pybullet reports no file name and cannot give its
              vertices back): drawn from OBJ text its creator stored in pybullet user data under
              ``MESH_OBJ_KEY`` on that visual shape (``gem_lite.sim.shapes`` does so).
Heightfields and meshes without a readable file or stored OBJ text are skipped with a warning.
"""
from __future__ import annotations

import functools
import os
import re
import uuid
import warnings
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop, deprecated in pyzmq 17
    warnings.simplefilter("ignore", DeprecationWarning)
    from meshcat import geometry as mg  # the first meshcat import: recorder and viewer import this module first

from ..perception.cameras import quat_to_matrix

PLANE_SIZE_M = 4.0  # side of the slab drawn for a GEOM_PLANE visual, metres
PLANE_THICKNESS_M = 0.002
MESH_OBJ_KEY = "gem_lite.mesh_obj"  # user-data key of an in-memory mesh's OBJ text (see above)
_UUID_NS = uuid.UUID("6f1d2a7e-4c3b-4e55-9a57-0c4b1f0e9d21")  # deterministic meshcat uuids
_ROT_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])  # +90 deg about X


# ----------------------------------------------------------------------------- pose maths
def poses_to_matrices(pos: np.ndarray, quat_xyzw: np.ndarray) -> np.ndarray:
    """(N, 3) positions in metres and (N, 4) quaternions (x, y, z, w) -> (N, 4, 4) transforms."""
    pos = np.asarray(pos, dtype=float).reshape(-1, 3)
    out = np.tile(np.eye(4), (len(pos), 1, 1))
    out[:, :3, :3] = quat_to_matrix(np.asarray(quat_xyzw, dtype=float).reshape(-1, 4))
    out[:, :3, 3] = pos
    return out


def pose_to_matrix(pos, quat_xyzw) -> np.ndarray:
    """One position (3,) metres and quaternion (x, y, z, w) -> (4, 4) transform."""
    return poses_to_matrices(pos, quat_xyzw)[0]


# ----------------------------------------------------------------------------- records
@dataclass(frozen=True)
class LinkNode:
    """A meshcat group node that follows one pybullet link frame L (or the base link frame)."""

    path: tuple[str, ...]  # meshcat path relative to the viewer root
    body: int  # pybullet body unique id
    link: int  # -1 for the base


@dataclass(frozen=True)
class ShapeRecord:
    """One meshcat object mirroring (part of) one pybullet visual shape.

    ``X_L_S`` (4, 4) is the static transform from the shape frame S to the link frame L, metres,
    including the visual origin, the cylinder axis fix and the mesh scale.
    """

    path: tuple[str, ...]  # meshcat path relative to the viewer root; parent is the LinkNode path
    body: int
    link: int
    visual_index: int  # row of getVisualShapeData(body) this record comes from
    source: str  # pybullet geometry: box, sphere, cylinder, capsule, mesh, plane
    kind: str  # meshcat geometry drawn: box, sphere, cylinder, mesh
    size: tuple[float, ...]  # box full extents (x, y, z); sphere (r,); cylinder (length, r); mesh ()
    rgba: tuple[float, float, float, float]
    X_L_S: np.ndarray = field(repr=False, compare=False)
    mesh_file: str | None = None
    mesh_obj: str | None = field(default=None, repr=False, compare=False)  # OBJ text of an in-memory mesh


_GEOM_NAMES = {pb.GEOM_BOX: "box", pb.GEOM_SPHERE: "sphere", pb.GEOM_CYLINDER: "cylinder",
               pb.GEOM_CAPSULE: "capsule", pb.GEOM_MESH: "mesh", pb.GEOM_PLANE: "plane"}


def _safe(name: str) -> str:
    """A meshcat path element: '/' would split the path, keep names readable otherwise."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "unnamed"


def _shape_parts(source: str, dims, X_L_V: np.ndarray) -> list[tuple[str, str, tuple, np.ndarray]]:
    """(name suffix, kind, size, X_L_S) for each meshcat object of one visual (V = visual origin)."""
    if source == "box":
        return [("", "box", tuple(dims[:3]), X_L_V)]
    if source == "sphere":
        return [("", "sphere", (dims[0],), X_L_V)]
    if source == "cylinder":
        return [("", "cylinder", (dims[0], dims[1]), X_L_V @ _ROT_Y_TO_Z)]
    if source == "capsule":
        length, radius = dims[0], dims[1]
        ends = [X_L_V @ pose_to_matrix((0, 0, s * length / 2), (0, 0, 0, 1)) for s in (1, -1)]
        return [("/cylinder", "cylinder", (length, radius), X_L_V @ _ROT_Y_TO_Z),
                ("/cap_top", "sphere", (radius,), ends[0]), ("/cap_bottom", "sphere", (radius,), ends[1])]
    if source == "plane":
        slab = pose_to_matrix((0, 0, -PLANE_THICKNESS_M / 2), (0, 0, 0, 1))
        return [("", "box", (PLANE_SIZE_M, PLANE_SIZE_M, PLANE_THICKNESS_M), X_L_V @ slab)]
    if source == "mesh":
        return [("", "mesh", (), X_L_V @ np.diag([*dims[:3], 1.0]))]
    return []


def body_records(body: int, client_id: int,
                 body_path: tuple[str, ...]) -> tuple[list[LinkNode], list[ShapeRecord]]:
    """Link nodes and shape records for every visual shape of one body.

    Returns ``(links, records)``; ``links`` holds only links that have at least one drawable visual.
    """
    link_names = {-1: "base"}
    for j in range(pb.getNumJoints(body, physicsClientId=client_id)):
        link_names[j] = f"link{j}_{_safe(pb.getJointInfo(body, j, physicsClientId=client_id)[12].decode())}"
    links: dict[int, LinkNode] = {}
    records: list[ShapeRecord] = []
    counts: dict[int, int] = {}
    rows = pb.getVisualShapeData(body, physicsClientId=client_id)
    for row, vis in enumerate(rows):
        link, geom, dims, fname, pos, orn, rgba = vis[1], vis[2], vis[3], vis[4], vis[5], vis[6], vis[7]
        source = _GEOM_NAMES.get(geom)
        k = counts.get(link, 0)
        index_in_link = sum(v[1] == link for v in rows[:row])  # pybullet's visualShapeIndex
        mesh_file = os.fsdecode(fname) if source == "mesh" and fname else None
        mesh_obj = _stored_obj(body, link, index_in_link, client_id) if source == "mesh" and not fname else None
        if source is None or (mesh_file is not None and _mesh_format(mesh_file) is None) or \
                (source == "mesh" and mesh_file is None and mesh_obj is None):
            warnings.warn(f"gem_lite.viz: body {body} link {link}: visual geometry {geom} "
                          f"({fname!r}) cannot be drawn in meshcat; skipped", stacklevel=2)
            continue
        counts[link] = k + 1
        node = links.setdefault(link, LinkNode(body_path + (link_names[link],), body, link))
        X_L_V = pose_to_matrix(pos, orn)
        for suffix, kind, size, X_L_S in _shape_parts(source, dims, X_L_V):
            path = node.path + tuple(f"visual{k}{suffix}".split("/"))
            records.append(ShapeRecord(path, body, link, row, source, kind, tuple(map(float, size)),
                                       tuple(map(float, rgba)), X_L_S, mesh_file, mesh_obj))
    return list(links.values()), records


def _stored_obj(body: int, link: int, visual: int, client_id: int) -> str | None:
    """OBJ text stored under ``MESH_OBJ_KEY`` on one visual shape, or None."""
    uid = pb.getUserDataId(body, MESH_OBJ_KEY, link, visual, physicsClientId=client_id)
    return None if uid < 0 else pb.getUserData(uid, physicsClientId=client_id).decode()


@dataclass
class SceneChange:
    """What ``PybulletScene.sync`` found: link nodes and shape records added, link nodes removed."""

    added_links: list[LinkNode]
    added_records: list[ShapeRecord]
    removed_links: list[LinkNode]


class PybulletScene:
    """The visual shapes of every body in one pybullet client, and their world transforms.

    ``sync()`` notices bodies added or removed since the last call. It also compares each body's
    ``getVisualShapeData`` with the one it was mirrored from (about 35 us per body): pybullet reuses
    the ids of removed bodies, so "box 3 removed, ball 3 added" between two calls, or a colour change
    by ``changeVisualShape``, shows up as a changed body, which is then mirrored afresh under a new
    node name (suffix ``_g<n>``) while its old nodes count as removed.
    """

    def __init__(self, client_id: int, root: str = "pybullet"):
        if not pb.isConnected(physicsClientId=client_id):
            raise ValueError(f"pybullet client {client_id} is not connected")
        self.client_id = client_id
        self.root = (root,)
        self.links: list[LinkNode] = []  # every node ever seen, in creation order (stable indices)
        self.records: list[ShapeRecord] = []
        self.active: list[bool] = []  # per link node: body still present
        self.record_link: list[int] = []  # per record: index of its node in self.links
        self._bodies: dict[int, tuple[int, ...]] = {}  # uid -> indices into self.links
        self._X_C_L: dict[int, tuple] = {}  # uid -> inverse base inertial frame (pos, quat xyzw)
        self._generation: dict[int, int] = {}
        self._signature: dict[int, tuple] = {}  # uid -> getVisualShapeData it was mirrored from
        self.sync()

    def body_ids(self) -> list[int]:
        """Unique ids of the bodies now in the client, sorted."""
        n = pb.getNumBodies(physicsClientId=self.client_id)
        return sorted(pb.getBodyUniqueId(i, physicsClientId=self.client_id) for i in range(n))

    def sync(self) -> SceneChange:
        """Read visual shapes of bodies added since the last call; deactivate removed ones."""
        now = set(self.body_ids())
        removed = [uid for uid in self._bodies if uid not in now or self._visual_data(uid) != self._signature[uid]]
        change = SceneChange([], [], [])
        for uid in removed:
            for i in self._bodies.pop(uid):
                self.active[i] = False
                change.removed_links.append(self.links[i])
        for uid in sorted(now - set(self._bodies)):
            change_links, change_records = self._add_body(uid)
            change.added_links += change_links
            change.added_records += change_records
        return change

    def _add_body(self, uid: int) -> tuple[list[LinkNode], list[ShapeRecord]]:
        gen = self._generation.get(uid, 0)
        self._generation[uid] = gen + 1
        name = pb.getBodyInfo(uid, physicsClientId=self.client_id)[1].decode() or "body"
        body_path = self.root + (f"{uid}_{_safe(name)}" + (f"_g{gen}" if gen else ""),)
        self._signature[uid] = self._visual_data(uid)
        links, records = body_records(uid, self.client_id, body_path)
        start = len(self.links)
        self.links += links
        self.active += [True] * len(links)
        self.records += records
        node_of = {(n.body, n.link): start + k for k, n in enumerate(links)}
        self.record_link += [node_of[(r.body, r.link)] for r in records]
        self._bodies[uid] = tuple(range(start, len(self.links)))
        inertial = pb.getDynamicsInfo(uid, -1, physicsClientId=self.client_id)  # [3:5] = X_L_C
        self._X_C_L[uid] = pb.invertTransform(inertial[3], inertial[4], physicsClientId=self.client_id)
        return links, records

    def _visual_data(self, uid: int) -> tuple:
        return tuple(pb.getVisualShapeData(uid, physicsClientId=self.client_id))

    def link_world_poses(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World poses of the active link nodes (link frames L) for the current state.

        Returns ``(indices, pos, quat)``: (K,) int indices into ``self.links``, (K, 3) positions in
        metres and (K, 4) quaternions (x, y, z, w). One ``getBasePositionAndOrientation`` and one
        batched ``getLinkStates`` per body.
        """
        cid = self.client_id
        idx, pos, quat = [], [], []
        for uid, node_ids in self._bodies.items():
            link_ids = [self.links[i].link for i in node_ids if self.links[i].link >= 0]
            states = iter(pb.getLinkStates(uid, link_ids, computeForwardKinematics=1,
                                           physicsClientId=cid) if link_ids else ())
            for i in node_ids:
                if self.links[i].link < 0:  # base: X_W_L = X_W_C @ X_C_L (C = centre of mass)
                    com = pb.getBasePositionAndOrientation(uid, physicsClientId=cid)
                    p, q = pb.multiplyTransforms(*com, *self._X_C_L[uid], physicsClientId=cid)
                else:  # [4:6] is the URDF link frame; [0:2] would be the link's centre of mass
                    p, q = next(states)[4:6]
                idx.append(i), pos.append(p), quat.append(q)
        return (np.array(idx, dtype=int), np.array(pos, dtype=float).reshape(-1, 3),
                np.array(quat, dtype=float).reshape(-1, 4))

    def link_world_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """``(indices, X_W_L)``: as ``link_world_poses`` with (K, 4, 4) transforms, metres."""
        idx, pos, quat = self.link_world_poses()
        return idx, poses_to_matrices(pos, quat)

    def shape_world_transforms(self) -> np.ndarray:
        """(N, 4, 4) world transforms X_W_S = X_W_L @ X_L_S of ``self.records``, metres.

        Records of removed bodies get NaN.
        """
        idx, X_W_L = self.link_world_transforms()
        by_node = dict(zip(idx.tolist(), X_W_L))
        out = np.full((len(self.records), 4, 4), np.nan)
        for n, (r, i) in enumerate(zip(self.records, self.record_link)):
            if i in by_node:
                out[n] = by_node[i] @ r.X_L_S
        return out


# ----------------------------------------------------------------------------- meshcat objects
def _mesh_format(path: str) -> str | None:
    """meshcat mesh format for a file, or None when it cannot be drawn (unknown type, no file)."""
    fmt = {".obj": "obj", ".stl": "stl", ".dae": "dae"}.get(os.path.splitext(path)[1].lower())
    return fmt if fmt and os.path.isfile(path) else None


def strip_obj_uvs(text: str) -> str:
    """OBJ text without texture coordinates: drops ``vt`` lines, turns ``f a/t/n`` into ``f a//n``.

    Why: the meshcat viewer merges an OBJ's parts and silently drops the whole mesh when only some
    parts have UVs (three.js mergeBufferGeometries needs the same attributes everywhere).
    """
    out = []
    for line in text.splitlines():
        head = line.lstrip()[:3]
        if head.startswith("vt ") or head == "vt\t":
            continue
        if head.startswith("f "):
            verts = []
            for v in line.split()[1:]:
                parts = v.split("/")
                verts.append(parts[0] if len(parts) < 3 or not parts[2] else f"{parts[0]}//{parts[2]}")
            line = "f " + " ".join(verts)
        out.append(line)
    return "\n".join(out) + "\n"


@functools.lru_cache(maxsize=64)
def _mesh_contents(path: str, mtime_ns: int, size: int) -> str | bytes:
    """File contents ready for meshcat, cached per (path, mtime, size) so edits are picked up."""
    if _mesh_format(path) == "obj":
        with open(path, encoding="utf-8", errors="replace") as f:
            return strip_obj_uvs(f.read())
    with open(path, "rb") as f:
        data = f.read()
    return data if _mesh_format(path) == "stl" else data.decode("utf-8", errors="replace")


def _geometry(record: ShapeRecord) -> mg.Geometry:
    if record.kind == "box":
        return mg.Box(list(record.size))
    if record.kind == "sphere":
        return mg.Sphere(record.size[0])
    if record.kind == "cylinder":
        return mg.Cylinder(record.size[0], record.size[1])
    if record.mesh_file is None:
        return mg.MeshGeometry(record.mesh_obj, "obj")
    st = os.stat(record.mesh_file)
    return mg.MeshGeometry(_mesh_contents(record.mesh_file, st.st_mtime_ns, st.st_size),
                           _mesh_format(record.mesh_file))


def meshcat_object(record: ShapeRecord) -> mg.Mesh:
    """meshcat Mesh (geometry + Phong material from the pybullet rgba) for one record.

    uuids are derived from the record path so that the same scene encodes to the same bytes.
    """
    r, g, b, a = record.rgba
    colour = (int(round(r * 255)) << 16) | (int(round(g * 255)) << 8) | int(round(b * 255))
    geom = _geometry(record)
    mat = mg.MeshPhongMaterial(color=colour, opacity=a, transparent=a < 1.0)
    obj = mg.Mesh(geom, mat)
    key = "/".join(record.path)
    geom.uuid, mat.uuid, obj.uuid = (str(uuid.uuid5(_UUID_NS, f"{key}#{p}")) for p in "gmo")
    return obj
