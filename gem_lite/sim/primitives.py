"""The benchmark's pick-and-place motion primitive for a suction gripper.

approach 0.32 m above the pick point -> descend in 1 mm steps until the tip touches something ->
suction on (attaches only movable rigid bodies) -> lift -> move 0.32 m above the place point ->
descend in 1 mm steps until the held object touches something -> release -> lift.
Only the xy and yaw of the two poses really matter: both descents stop on contact.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FLOOR = -0.01
"""Descents stop below this z (m): the ground at z = 0 is always touched before."""


@dataclass(frozen=True)
class Pose:
    """A suction tool pose: position (3,) metres in the world frame and yaw (rad) about world z."""

    position: tuple[float, float, float]
    yaw: float = 0.0

    def to_dict(self) -> dict:
        return {"position": [float(v) for v in self.position], "yaw": float(self.yaw)}

    @staticmethod
    def from_dict(d: dict) -> "Pose":
        return Pose(tuple(d["position"]), float(d["yaw"]))


@dataclass(frozen=True)
class Action:
    """One pick-and-place step: where to pick and where to place (tool poses).

    The object turns with the tool: its yaw changes by ``place.yaw - pick.yaw``.
    """

    pick: Pose
    place: Pose

    def to_dict(self) -> dict:
        return {"pick": self.pick.to_dict(), "place": self.place.to_dict()}

    @staticmethod
    def from_dict(d: dict) -> "Action":
        return Action(Pose.from_dict(d["pick"]), Pose.from_dict(d["place"]))


@dataclass(frozen=True)
class PickPlaceConfig:
    """approach: height above the pick/place point where the descents start (benchmark 0.32 m).
    lift: height of the lift after pick and the approach before place (benchmark 0.32; align-rope
    uses 0.02). descend_step: metres per descent step (benchmark 1 mm). speed: rad per physics step.
    touch_height / touch_speed: within touch_height m above the given pick/place z the descents
    move at touch_speed rad per step (about 1 mm per step instead of 3.4 mm): hitting a 2 cm
    kitting shape at full speed tips it by up to 14 deg before suction grabs it, and a held shape
    driven into the 5 mm kit plate is ejected on release."""

    approach: float = 0.32
    lift: float = 0.32
    descend_step: float = 0.001
    speed: float = 0.01
    touch_height: float = 0.03
    touch_speed: float = 0.003


def _descend(env, start: np.ndarray, yaw: float, speed: float, step: float, slow_below: float,
             slow_speed: float, ik_every: int = 10) -> bool:
    """Lower the tip target from ``start`` in ``step`` increments until contact; False if FLOOR is
    reached first or the motion budget runs out. Below z = ``slow_below`` the arm moves at
    ``slow_speed``.

    IK is solved every ``ik_every`` increments (1 cm) and the joint targets in between are linearly
    interpolated: the same 1 mm straight descent as the benchmark up to micrometres, at a tenth
    of the IK cost (IK was half of the step time).
    """
    robot = env.robot
    z = start[2]
    q_prev = robot.ik(start, yaw, check=False)
    while z > FLOOR:
        z_next = z - step * ik_every
        q_next = robot.ik((start[0], start[1], z_next), yaw, check=False)
        spd = speed if z_next > slow_below else slow_speed
        for k in range(1, ik_every + 1):
            if robot.detect_contact():
                return True
            # A target below the surface is never reached: stop the move at the first contact.
            if not robot.movej(q_prev + (q_next - q_prev) * k / ik_every, env.step_simulation, spd,
                               stop=robot.detect_contact):
                return False
        z, q_prev = z_next, q_next
    return robot.detect_contact()


def pick_place(env, action: Action, config: PickPlaceConfig = PickPlaceConfig()) -> str | None:
    """Run the primitive in ``env``. Returns None on a completed motion, else the failure reason
    (the object may still have been moved). A missed grasp is not a failure of the motion."""
    robot = env.robot
    pick, place = np.asarray(action.pick.position, float), np.asarray(action.place.position, float)
    up = np.array([0.0, 0.0, 1.0])
    waypoints = [pick + config.approach * up, pick + config.lift * up,
                 place + config.lift * up, place + config.approach * up]
    q = [robot.ik(w, yaw) for w, yaw in zip(waypoints, [action.pick.yaw] * 2 + [action.place.yaw] * 2)]
    if any(qi is None for qi in q):
        return "unreachable: inverse kinematics found no joint angles for a waypoint"

    if not robot.movej(q[0], env.step_simulation, config.speed):
        return "motion step budget exhausted on the approach to the pick"
    if not _descend(env, waypoints[0], action.pick.yaw, config.speed, config.descend_step,
                    pick[2] + config.touch_height, config.touch_speed):
        robot.movej(q[0], env.step_simulation, config.speed)
        return "nothing touched during the pick descent"
    robot.activate(env.movable)
    if not robot.movej(q[1], env.step_simulation, config.speed):
        return "motion step budget exhausted on the lift"
    if robot.held is None:  # missed grasp: release and back up, as the benchmark
        robot.release()
        robot.movej(q[0], env.step_simulation, config.speed)
        return None
    if not robot.movej(q[2], env.step_simulation, config.speed):
        return "motion step budget exhausted on the way to the place"
    _descend(env, waypoints[2], action.place.yaw, config.speed, config.descend_step,
             place[2] + config.touch_height, config.touch_speed)
    robot.release()
    robot.movej(q[3], env.step_simulation, config.speed)
    return None
