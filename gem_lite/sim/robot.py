"""The UR5-like arm with its suction gripper: inverse kinematics, joint motion, suction.

Motion follows the benchmark: joint-space position control towards a target that moves a fixed
0.01 rad per physics step (so the arm moves at constant joint speed), with IK on the suction tip.
Unlike the benchmark, every loop is bounded by a **step budget**, never by wall-clock time, so
results do not depend on how fast the machine is.
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import pybullet as p

from ..config import ASSETS_DIR

HOME_JOINTS = np.pi * np.array([-1.0, -0.5, 0.5, -0.5, -0.5, 0.0])
"""Home configuration (rad), the benchmark's: tool tip at about (0.545, 0.109, 0.377) with our
slightly longer arm, above the agent z cap of 0.28 m so the arm is never in the heightmap."""

# IK limits of the benchmark (joints 3-6 are practically unlimited).
_IK_LOWER = [-1.5 * np.pi, -2.3562, -17, -17, -17, -17]
_IK_UPPER = [-0.5 * np.pi, 0, 17, 17, 17, 17]
_IK_RANGE = [np.pi, 2.3562, 34, 34, 34, 34]

# The tip pointing straight down with yaw 0; a yaw theta is Rz(theta) @ this.
_R_DOWN = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def _matrix_to_quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """(3, 3) rotation -> quaternion (x, y, z, w), by Shepperd's method: it divides by the largest
    of the four components, so it stays exact for half turns (w = 0). The pointing-down tool is a
    half turn at every yaw; taking each sign from an antisymmetric part that is zero there turned
    yaw theta into pi - theta whenever cos(theta) > 0."""
    t = np.trace(R)
    k = int(np.argmax([t, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        w = np.sqrt(1 + t) / 2
        x, y, z = (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)
    elif k == 1:
        x = np.sqrt(1 + R[0, 0] - R[1, 1] - R[2, 2]) / 2
        w, y, z = (R[2, 1] - R[1, 2]) / (4 * x), (R[0, 1] + R[1, 0]) / (4 * x), (R[0, 2] + R[2, 0]) / (4 * x)
    elif k == 2:
        y = np.sqrt(1 - R[0, 0] + R[1, 1] - R[2, 2]) / 2
        w, x, z = (R[0, 2] - R[2, 0]) / (4 * y), (R[0, 1] + R[1, 0]) / (4 * y), (R[1, 2] + R[2, 1]) / (4 * y)
    else:
        z = np.sqrt(1 - R[0, 0] - R[1, 1] + R[2, 2]) / 2
        w, x, y = (R[1, 0] - R[0, 1]) / (4 * z), (R[0, 2] + R[2, 0]) / (4 * z), (R[1, 2] + R[2, 1]) / (4 * z)
    return (float(x), float(y), float(z), float(w))


def tool_quat(yaw: float) -> tuple[float, float, float, float]:
    """Orientation (x, y, z, w) of the suction tip pointing down, turned by ``yaw`` about world z."""
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return _matrix_to_quat(Rz @ _R_DOWN)


@dataclass(frozen=True)
class MotionConfig:
    """Joint motion settings. speed: rad per physics step (benchmark 0.01).
    max_steps: budget of one ``movej`` (benchmark: 5 s wall clock; 2400 steps = 5 s of sim time).
    tolerance: rad, every joint within it ends the move. ik_tolerance: m, larger IK residual =
    unreachable."""

    speed: float = 0.01
    max_steps: int = 2400
    tolerance: float = 0.01
    ik_tolerance: float = 0.01


class UR5Suction:
    """The arm and its suction cup in one pybullet client (``client`` passed to every call)."""

    URDF = ASSETS_DIR / "ur5_suction.urdf"

    def __init__(self, client: int, motion: MotionConfig = MotionConfig()):
        self.client = client
        self.motion = motion
        self.body = p.loadURDF(str(self.URDF), useFixedBase=True, physicsClientId=client)
        n = p.getNumJoints(self.body, physicsClientId=client)
        self.joints = [j for j in range(n)
                       if p.getJointInfo(self.body, j, physicsClientId=client)[2] == p.JOINT_REVOLUTE]
        self.tip = n - 1  # tool_tip is the last link of the URDF
        self.held: int | None = None  # body held by suction
        self._constraint: int | None = None
        self.reset()

    # ----- joints ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Teleport to home and release anything held."""
        self.release()
        for j, q in zip(self.joints, HOME_JOINTS):
            p.resetJointState(self.body, j, q, physicsClientId=self.client)

    def joint_positions(self) -> np.ndarray:
        states = p.getJointStates(self.body, self.joints, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def tip_pose(self) -> tuple[np.ndarray, tuple]:
        """World pose of the suction tip: ((3,) metres, quaternion xyzw)."""
        s = p.getLinkState(self.body, self.tip, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(s[4]), s[5]

    def ik(self, position, yaw: float, check: bool = True) -> np.ndarray | None:
        """Joint angles placing the tip at ``position`` (world, m) pointing down with ``yaw``.
        None when ``check`` and the pose is unreachable (IK residual above ``ik_tolerance``);
        the 1 mm descent steps skip the check, their start pose was checked already."""
        q = p.calculateInverseKinematics(
            self.body, self.tip, targetPosition=list(map(float, position)), targetOrientation=tool_quat(yaw),
            lowerLimits=_IK_LOWER, upperLimits=_IK_UPPER, jointRanges=_IK_RANGE,
            restPoses=HOME_JOINTS.tolist(), maxNumIterations=100, residualThreshold=1e-5,
            physicsClientId=self.client)
        q = np.array(q[: len(self.joints)])
        q[2:] = (q[2:] + np.pi) % (2 * np.pi) - np.pi  # wrap the wrist joints to [-pi, pi)
        if check and np.linalg.norm(self._fk(q) - np.asarray(position)) > self.motion.ik_tolerance:
            return None
        return q

    @contextmanager
    def posed(self, q: np.ndarray):
        """Temporarily teleport the arm to joints ``q`` (no physics step), restoring state after."""
        saved = [(s[0], s[1]) for s in p.getJointStates(self.body, self.joints, physicsClientId=self.client)]
        for j, qj in zip(self.joints, q):
            p.resetJointState(self.body, j, qj, physicsClientId=self.client)
        try:
            yield
        finally:
            for j, (qj, vj) in zip(self.joints, saved):
                p.resetJointState(self.body, j, qj, vj, physicsClientId=self.client)

    def _fk(self, q: np.ndarray) -> np.ndarray:
        """Tip position for joints ``q``, computed on the live body and restored afterwards."""
        with self.posed(q):
            return self.tip_pose()[0]

    def out_of_view(self):
        """Context: the arm swung behind its base (pan + pi), e.g. for the oracle's top-down render."""
        return self.posed(self.joint_positions() + np.array([np.pi, 0, 0, 0, 0, 0]))

    def movej(self, target: np.ndarray, step_fn, speed: float | None = None, stop=None) -> bool:
        """Move towards joint angles ``target`` at constant joint speed; ``step_fn()`` advances
        physics by one step. Returns True when reached (or when ``stop()`` became true, checked
        before every step), False when the step budget ran out."""
        speed = self.motion.speed if speed is None else speed
        for _ in range(self.motion.max_steps):
            q = self.joint_positions()
            delta = target - q
            if np.all(np.abs(delta) < self.motion.tolerance) or (stop is not None and stop()):
                return True
            norm = np.linalg.norm(delta)
            p.setJointMotorControlArray(self.body, self.joints, p.POSITION_CONTROL,
                                        targetPositions=q + delta / norm * min(speed, norm),
                                        positionGains=[1.0] * len(self.joints), physicsClientId=self.client)
            step_fn()
        return False

    # ----- suction ---------------------------------------------------------------------------
    def contact_bodies(self) -> list[int]:
        """Bodies touching the suction tip (or, while holding, touching the held body)."""
        if self.held is None:
            pts = p.getContactPoints(bodyA=self.body, linkIndexA=self.tip, physicsClientId=self.client)
            return [c[2] for c in pts]
        pts = p.getContactPoints(bodyA=self.held, physicsClientId=self.client)
        return [c[2] for c in pts if c[2] != self.body]

    def detect_contact(self) -> bool:
        return bool(self.contact_bodies())

    def activate(self, movable: set[int]) -> bool:
        """Suction on: attach the touched body with a fixed constraint if it is movable (rigid).
        Returns True when something is now held."""
        if self.held is not None:
            return True
        touching = [b for b in self.contact_bodies() if b in movable]
        if not touching:
            return False
        body = touching[-1]
        p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_WAKE_UP, physicsClientId=self.client)
        tip_com = p.getLinkState(self.body, self.tip, physicsClientId=self.client)[:2]  # COM frame
        obj_com = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        inv = p.invertTransform(*tip_com)
        rel_pos, rel_quat = p.multiplyTransforms(inv[0], inv[1], obj_com[0], obj_com[1])
        self._constraint = p.createConstraint(
            self.body, self.tip, body, -1, p.JOINT_FIXED, (0, 0, 0), rel_pos, (0, 0, 0),
            parentFrameOrientation=rel_quat, physicsClientId=self.client)
        self.held = body
        return True

    def release(self) -> None:
        if self._constraint is not None:
            p.removeConstraint(self._constraint, physicsClientId=self.client)
        self._constraint, self.held = None, None
