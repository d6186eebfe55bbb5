"""The UR5-like arm with its tool: inverse kinematics, joint motion, suction or a pushing spatula.

Motion follows the benchmark: joint-space position control towards a target that moves a fixed
0.01 rad per physics step (so the arm moves at constant joint speed), with IK on the suction tip.
Unlike the benchmark, every loop is bounded by a **step budget**, never by wall-clock time, so
results do not depend on how fast the machine is.

Tools (the benchmark swaps the end-effector per task): ``"suction"`` (every pick-and-place task)
or ``"spatula"`` (separating-piles, the push primitive). The spatula is a second body, a flat blade
held under the tip by a fixed constraint, as the benchmark attaches its spatula; the arm's URDF and
the suction tasks stay exactly as they are.
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import pybullet as p

from ..errors import InputError
from ..config import ASSETS_DIR

HOME_JOINTS = np.pi * np.array([-1.0, -0.5, 0.5, -0.5, -0.5, 0.0])
"""Home configuration (rad), the benchmark's: tool tip at about (0.545, 0.109, 0.377) with our
slightly longer arm, above the agent z cap of 0.28 m so the arm is never in the heightmap."""

# IK limits of the benchmark (joints 3-6 are practically unlimited).
_IK_LOWER = [-1.5 * np.pi, -2.3562, -17, -17, -17, -17]
_IK_UPPER = [-0.5 * np.pi, 0, 17, 17, 17, 17]
_IK_RANGE = [np.pi, 2.3562, 34, 34, 34, 34]

TOOLS = ("suction", "spatula")

SPATULA_BLADE = (0.10, 0.004, 0.02)
"""Blade extents (m) in the tip frame: 10 cm across the push, 4 mm thick along it, 2 cm tall."""
SPATULA_REACH = 0.003
"""How far (m) the blade's lower edge reaches below the tip: at the benchmark's push height (tip at
5 mm) the edge skims 2 mm above the table. The arm tracks the push line a few mm high rather than
low (joint tolerance 0.01 rad), and 1 cm blocks must still be caught low: pushed at their lower
half they slide; pushed at the top edge they tip over or slip under the blade (mu = 0.5)."""
SPATULA_MASS = 0.05  # kg: light, so the constraint that carries it barely lags the tip

# The tip pointing straight down with yaw 0; a yaw theta is Rz(theta) @ this.
_R_DOWN = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def wrists_near(q: np.ndarray, near: np.ndarray) -> np.ndarray:
    """(6,) joints ``q`` with the wrist joints (index 2 on, practically unlimited) shifted by
    multiples of 2 pi to within pi of ``near``'s: the same tool pose, reached the short way."""
    q = np.array(q, float)
    q[2:] = near[2:] + (q[2:] - near[2:] + np.pi) % (2 * np.pi) - np.pi
    return q


def tool_quat(yaw: float) -> tuple[float, float, float, float]:
    """Orientation (x, y, z, w) of the tip pointing down, turned by ``yaw`` about world z: the
    rotation Rz(yaw) @ _R_DOWN, tool y along (-cos yaw, -sin yaw), tool x along (sin yaw, -cos yaw).

    _R_DOWN is a half turn about (1, -1, 0)/sqrt(2), and so is every tip-down orientation (w = 0).
    Converting the matrix with signs taken from R - R^T (zero for half turns) used to give the yaw
    pi - yaw; the closed form of Rz(yaw) composed with that half turn has no sign to guess."""
    c, s = np.cos(yaw / 2), np.sin(yaw / 2)
    return (float((c + s) / np.sqrt(2)), float((s - c) / np.sqrt(2)), 0.0, 0.0)


@dataclass(frozen=True)
class MotionConfig:
    """Joint motion settings. speed: rad per physics step (benchmark 0.01).
    max_steps: budget of one ``movej`` at ``speed`` (benchmark: 5 s wall clock; 2400 steps = 5 s of
    sim time); slower moves get proportionally more.
    tolerance: rad, every joint within it ends the move. ik_tolerance: m, larger IK residual =
    unreachable."""

    speed: float = 0.01
    max_steps: int = 2400
    tolerance: float = 0.01
    ik_tolerance: float = 0.01


class UR5Suction:
    """The arm and its tool in one pybullet client (``client`` passed to every call).

    tool: "suction" (pick-and-place) or "spatula" (push). With the spatula, the suction tip's
    collision is switched off, so the blade is the only part of the robot that touches anything;
    ``tool_body`` is then the spatula's body id (None with the suction).
    """

    URDF = ASSETS_DIR / "ur5_suction.urdf"

    def __init__(self, client: int, motion: MotionConfig = MotionConfig(), tool: str = "suction"):
        if tool not in TOOLS:
            raise InputError(f"unknown tool {tool!r}; valid tools: {', '.join(TOOLS)}")
        self.client = client
        self.motion = motion
        self.tool = tool
        self.body = p.loadURDF(str(self.URDF), useFixedBase=True, physicsClientId=client)
        n = p.getNumJoints(self.body, physicsClientId=client)
        self.joints = [j for j in range(n)
                       if p.getJointInfo(self.body, j, physicsClientId=client)[2] == p.JOINT_REVOLUTE]
        self.tip = n - 1  # tool_tip is the last link of the URDF
        self.held: int | None = None  # body held by suction
        self._constraint: int | None = None
        self.tool_body: int | None = None
        self.reset()
        if tool == "spatula":
            self.tool_body = self._attach_spatula()

    # ----- joints ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Teleport to home and release anything held."""
        self.release()
        for j, q in zip(self.joints, HOME_JOINTS):
            p.resetJointState(self.body, j, q, physicsClientId=self.client)
        if self.tool_body is not None:  # the spatula goes home with the tip
            pos, quat = self.tip_pose()
            p.resetBasePositionAndOrientation(self.tool_body, pos.tolist(), quat, physicsClientId=self.client)

    def _attach_spatula(self) -> int:
        """Build the blade at the tip (home pose) and hold it there with a fixed constraint.

        The spatula's base frame is the tip frame (z along the tool, i.e. down when pointing down;
        x across the blade). With the tip oriented by ``tool_quat(atan2 of the push direction)``,
        tool y lies on the push axis, so the blade's broad face meets what it pushes.
        """
        c = self.client
        half = [s / 2 for s in SPATULA_BLADE]
        blade_at = [0.0, 0.0, SPATULA_REACH - half[2]]  # tool z points down: the edge at +REACH
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, collisionFramePosition=blade_at,
                                     physicsClientId=c)
        # Visual: the blade and a short holder up to the suction rod (the benchmark's spatula has
        # a holder too); the holder has no collision, only the blade pushes.
        vis = p.createVisualShapeArray(
            [p.GEOM_BOX, p.GEOM_BOX], halfExtents=[half, [0.006, 0.006, 0.015]],
            visualFramePositions=[blade_at, [0.0, 0.0, SPATULA_REACH - SPATULA_BLADE[2] - 0.015]],
            rgbaColors=[[0.75, 0.75, 0.78, 1.0], [0.15, 0.15, 0.15, 1.0]], physicsClientId=c)
        pos, quat = self.tip_pose()
        spatula = p.createMultiBody(SPATULA_MASS, col, vis, pos.tolist(), quat, physicsClientId=c)
        p.changeDynamics(spatula, -1, lateralFriction=0.5, physicsClientId=c)
        p.createConstraint(self.body, self.tip, spatula, -1, p.JOINT_FIXED, (0, 0, 0), (0, 0, 0), (0, 0, 0),
                           physicsClientId=c)
        # The suction tip sits inside the blade's sweep: without this it would push blocks too.
        p.setCollisionFilterGroupMask(self.body, self.tip, 0, 0, physicsClientId=c)
        return spatula

    def joint_positions(self) -> np.ndarray:
        states = p.getJointStates(self.body, self.joints, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def tip_pose(self) -> tuple[np.ndarray, tuple]:
        """World pose of the suction tip: ((3,) metres, quaternion xyzw)."""
        s = p.getLinkState(self.body, self.tip, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(s[4]), s[5]

    def ik(self, position, yaw: float, check: bool = True, near: np.ndarray | None = None) -> np.ndarray | None:
        """Joint angles placing the tip at ``position`` (world, m) pointing down with ``yaw``.
        None when ``check`` and the pose is unreachable (IK residual above ``ik_tolerance``);
        the 1 mm descent steps skip the check, their start pose was checked already.
        The wrist joints come wrapped to [-pi, pi) (the benchmark's rule), or, given ``near``
        (joint angles), within pi of those, so that a move from ``near`` turns the wrists the
        short way (the tool's world yaw then does not sweep a full turn on the way)."""
        q = p.calculateInverseKinematics(
            self.body, self.tip, targetPosition=list(map(float, position)),
            targetOrientation=tool_quat(yaw),
            lowerLimits=_IK_LOWER, upperLimits=_IK_UPPER, jointRanges=_IK_RANGE,
            restPoses=HOME_JOINTS.tolist(), maxNumIterations=100, residualThreshold=1e-5,
            physicsClientId=self.client)
        q = np.array(q[: len(self.joints)])
        q[2:] = (q[2:] + np.pi) % (2 * np.pi) - np.pi  # wrap the wrist joints to [-pi, pi)
        if near is not None:
            q = wrists_near(q, near)
        if check and np.linalg.norm(self._fk(q) - np.asarray(position)) > self.motion.ik_tolerance:
            return None
        return q

    @contextmanager
    def posed(self, q: np.ndarray):
        """Temporarily teleport the arm to joints ``q`` (no physics step), restoring state after."""
        c = self.client
        saved = [(s[0], s[1]) for s in p.getJointStates(self.body, self.joints, physicsClientId=c)]
        tool_saved = None
        if self.tool_body is not None:  # the constrained spatula does not follow a teleport by itself
            tool_saved = (p.getBasePositionAndOrientation(self.tool_body, physicsClientId=c),
                          p.getBaseVelocity(self.tool_body, physicsClientId=c))
        for j, qj in zip(self.joints, q):
            p.resetJointState(self.body, j, qj, physicsClientId=c)
        if tool_saved is not None:
            pos, quat = self.tip_pose()
            p.resetBasePositionAndOrientation(self.tool_body, pos.tolist(), quat, physicsClientId=c)
        try:
            yield
        finally:
            for j, (qj, vj) in zip(self.joints, saved):
                p.resetJointState(self.body, j, qj, vj, physicsClientId=c)
            if tool_saved is not None:
                (pos, quat), (lin, ang) = tool_saved
                p.resetBasePositionAndOrientation(self.tool_body, pos, quat, physicsClientId=c)
                p.resetBaseVelocity(self.tool_body, lin, ang, physicsClientId=c)

    def _fk(self, q: np.ndarray) -> np.ndarray:
        """Tip position for joints ``q``, computed on the live body and restored afterwards."""
        with self.posed(q):
            return self.tip_pose()[0]

    def out_of_view(self):
        """Context: the arm swung behind its base (pan + pi), e.g. for the oracle's top-down render."""
        return self.posed(self.joint_positions() + np.array([np.pi, 0, 0, 0, 0, 0]))

    def movej(self, target: np.ndarray, step_fn, speed: float | None = None, stop=None,
              tolerance: float | None = None) -> bool:
        """Move towards joint angles ``target`` at constant joint speed; ``step_fn()`` advances
        physics by one step. Returns True when reached, every joint within ``tolerance`` rad
        (default ``motion.tolerance``), or when ``stop()`` became true (checked before every
        step); False when the step budget ran out."""
        speed = self.motion.speed if speed is None else speed
        tolerance = self.motion.tolerance if tolerance is None else tolerance
        # The budget is for moves at the default speed; a slower move (the rope's carry at 0.001
        # rad/step, a push at 0.003) gets proportionally more steps, not a timeout mid-carry.
        budget = int(self.motion.max_steps * max(1.0, self.motion.speed / speed))
        for _ in range(budget):
            q = self.joint_positions()
            delta = target - q
            if np.all(np.abs(delta) < tolerance) or (stop is not None and stop()):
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

    def activate(self, movable: set[int], grip: str = "rigid") -> bool:
        """Suction on: attach the touched body if it is movable (rigid). Returns True when
        something is now held.

        grip "rigid" (the benchmark): a fixed constraint. "pivot": a point-to-point constraint at
        the body's centre, so it may swivel under the tip; a rope bead needs it: pulled by its
        neighbours, a rigidly held 0.1 kg bead twists the wrist off its target. With either grip
        the tip stops colliding with the held body until release: the constraint froze the tip a
        little inside it (contact is detected a step late), and contact and constraint would fight.
        """
        if grip not in ("rigid", "pivot"):
            raise InputError(f"unknown grip {grip!r}; valid: rigid, pivot")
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
        joint = p.JOINT_FIXED if grip == "rigid" else p.JOINT_POINT2POINT
        self._constraint = p.createConstraint(
            self.body, self.tip, body, -1, joint, (0, 0, 0), rel_pos, (0, 0, 0),
            parentFrameOrientation=rel_quat, physicsClientId=self.client)
        p.setCollisionFilterPair(self.body, body, self.tip, -1, 0, physicsClientId=self.client)
        self.held = body
        return True

    def release(self) -> None:
        if self._constraint is not None:
            p.removeConstraint(self._constraint, physicsClientId=self.client)
            p.setCollisionFilterPair(self.body, self.held, self.tip, -1, 1, physicsClientId=self.client)
        self._constraint, self.held = None, None
