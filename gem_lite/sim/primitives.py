"""The benchmark's two motion primitives: pick-and-place (suction) and push (spatula).

pick_place: approach 0.32 m above the pick point -> descend in 1 mm steps until the tip touches
something -> suction on (attaches only movable rigid bodies) -> lift -> move 0.32 m above the place
point -> descend in 1 mm steps until the held object touches something -> release -> lift.
Only the xy and yaw of the two poses really matter: both descents stop on contact.

push (separating-piles): the same ``Action`` record, read as push start (``pick``) and push end
(``place``); only their xy are used. The spatula goes down behind the start, slides in a straight
line at tip height 5 mm towards the end and lifts (details in ``push``).

``PRIMITIVES`` maps the name a task declares (``Task.primitive``) to the function and the tool the
robot needs for it.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..config import ConfigBase
from ..perception.action import Action
from .robot import wrists_near

FLOOR = -0.01
"""Descents stop below this z (m): the ground at z = 0 is always touched before."""


@dataclass(frozen=True)
class PickPlaceConfig(ConfigBase):
    """approach: height above the pick/place point where the descents start (benchmark 0.32 m).
    lift: height of the lift after pick and the approach before place (benchmark 0.32; align-rope
    uses 0.02). descend_step: metres per descent step (benchmark 1 mm). speed: rad per physics step.
    carry_speed: rad per physics step of the lift, the carry and the place descent (the benchmark's
    primitive ``speed``; align-rope 0.001); None = ``speed``. short_turn: turn the wrist the short
    way while carrying; False keeps the benchmark's wrapped wrist angles, with which a held object
    may spin a full extra turn on the way (harmless for a block, it winds up a rope).
    grip: how the suction holds, "rigid" (the benchmark) or "pivot" (``UR5Suction.activate``).
    descend_tolerance: rad, joint tolerance of each 1 mm descent step; a 1 mm step turns the joints
    by ~0.003 rad, under the arm's 0.01 rad tolerance, so with that (the benchmark's, align-rope's)
    the targets are skipped and the tip comes down at 0.01 rad/step, 3-4 mm a step, which tips a
    2 cm kitting shape over before the suction holds it."""

    approach: float = 0.32
    lift: float = 0.32
    descend_step: float = 0.001
    speed: float = 0.01
    carry_speed: float | None = None
    short_turn: bool = False
    grip: str = "rigid"
    descend_tolerance: float = 1e-3


def _descend(env, start: np.ndarray, yaw: float, speed: float, step: float, tolerance: float,
             ik_every: int = 10, near: np.ndarray | None = None) -> bool:
    """Lower the tip target from ``start`` in ``step`` increments until contact; False if FLOOR is
    reached first or the motion budget runs out. tolerance: joint tolerance of each step (rad).
    near: joint angles to keep the wrists next to (``UR5Suction.ik``).

    IK is solved every ``ik_every`` increments (1 cm) and the joint targets in between are linearly
    interpolated: the same 1 mm straight descent as the benchmark up to micrometres, at a tenth
    of the IK cost (IK was half of the step time).
    """
    robot = env.robot
    z = start[2]
    q_prev = robot.ik(start, yaw, check=False, near=near)
    while z > FLOOR:
        z_next = z - step * ik_every
        q_next = robot.ik((start[0], start[1], z_next), yaw, check=False, near=None if near is None else q_prev)
        for k in range(1, ik_every + 1):
            if robot.detect_contact():
                return True
            # A target below the surface is never reached: stop the move at the first contact.
            if not robot.movej(q_prev + (q_next - q_prev) * k / ik_every, env.step_simulation, speed,
                               stop=robot.detect_contact, tolerance=tolerance):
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
    yaws = [action.pick.yaw] * 2 + [action.place.yaw] * 2
    q = [robot.ik(w, yaw) for w, yaw in zip(waypoints, yaws)]
    if any(qi is None for qi in q):
        return "unreachable: inverse kinematics found no joint angles for a waypoint"
    if config.short_turn:  # carry and place with the wrists within pi of the lift's
        q[2] = wrists_near(q[2], q[1])
        q[3] = wrists_near(q[3], q[2])
    carry = config.speed if config.carry_speed is None else config.carry_speed

    if not robot.movej(q[0], env.step_simulation, config.speed):
        return "motion step budget exhausted on the approach to the pick"
    if not _descend(env, waypoints[0], action.pick.yaw, config.speed, config.descend_step,
                    config.descend_tolerance):
        robot.movej(q[0], env.step_simulation, config.speed)
        return "nothing touched during the pick descent"
    robot.activate(env.movable, grip=config.grip)
    if not robot.movej(q[1], env.step_simulation, carry):
        return "motion step budget exhausted on the lift"
    if robot.held is None:  # missed grasp: release and back up, as the benchmark
        robot.release()
        robot.movej(q[0], env.step_simulation, config.speed)
        return None
    if not robot.movej(q[2], env.step_simulation, carry):
        return "motion step budget exhausted on the way to the place"
    _descend(env, waypoints[2], action.place.yaw, carry, config.descend_step, config.descend_tolerance,
             near=q[2] if config.short_turn else None)
    robot.release()
    robot.movej(q[3], env.step_simulation, config.speed)
    return None


@dataclass(frozen=True)
class PushConfig(ConfigBase):
    """The benchmark's push. height: tip z during the push (m). start_back / end_back: the start
    is moved this far backwards along the push direction (so the blade lands behind what it should
    push) and so is the end (so the push stops short). above: z of the approach and retreat (m).
    speed: rad per physics step while pushing (benchmark 0.003); travel_speed: elsewhere.
    segment: m between the straight-line waypoints of the push. land_tolerance: rad, how close
    every joint must come to the push start before the blade moves on (the arm's default 0.01 rad
    leaves the tip up to 2 cm high, trailing the descent, and the blade would then come down on
    the blocks it should get behind)."""

    height: float = 0.005
    start_back: float = 0.02
    end_back: float = 0.05
    above: float = 0.31
    speed: float = 0.003
    travel_speed: float = 0.01
    segment: float = 0.01
    land_tolerance: float = 0.001


def push_path(start_xy, end_xy, config: PushConfig = PushConfig()) -> tuple[np.ndarray, np.ndarray, float]:
    """The tip's push line: (first point (3,), last point (3,), spatula yaw), world frame, metres.

    As in the benchmark, the start moves ``start_back`` and the end ``end_back`` backwards along
    the push direction, so a push shorter than their difference (3 cm) runs backwards.
    Raises ValueError when start and end coincide (no direction).
    """
    start = np.array([*np.asarray(start_xy, float)[:2], config.height])
    end = np.array([*np.asarray(end_xy, float)[:2], config.height])
    length = np.linalg.norm(end - start)
    if not length > 1e-6:
        raise ValueError(f"push start and end are the same point {np.round(start[:2], 4).tolist()}")
    direction = (end - start) / length
    yaw = float(np.arctan2(direction[1], direction[0]))
    return start - config.start_back * direction, end - config.end_back * direction, yaw


def _move_line(env, a: np.ndarray, b: np.ndarray, yaw: float, config: PushConfig) -> bool:
    """Move the tip along the straight segment a -> b (world, m) at ``config.speed``.

    The benchmark's push commands a single joint-space move to b (its sub-move loop targets the
    same end point every time), which bows the tip off the line; here IK is solved every
    ``segment`` metres so the blade stays on the line and at its height. Each solution keeps the
    wrists next to the previous one: a wrist turning by 2 pi mid-push would sweep the blade through
    the pile.
    """
    robot = env.robot
    n = max(1, int(np.ceil(np.linalg.norm(b - a) / config.segment)))
    q_prev = robot.joint_positions()
    for k in range(1, n + 1):
        q = robot.ik(a + (b - a) * k / n, yaw, check=False, near=q_prev)
        if not robot.movej(q, env.step_simulation, config.speed):
            return False
        env.sleep_resting()
        q_prev = q
    return True


def push(env, action: Action, config: PushConfig = PushConfig()) -> str | None:
    """Push with the spatula from ``action.pick`` to ``action.place`` (xy only, see ``push_path``):
    move above the start, go down to it, slide to the end, lift. Returns None on a completed
    motion, else the failure reason (things may still have been pushed)."""
    if env.robot.tool_body is None:
        raise RuntimeError("push needs the spatula: this robot was built with the suction tool")
    try:
        start, end, yaw = push_path(action.pick.position, action.place.position, config)
    except ValueError as e:
        return str(e)
    robot, up = env.robot, np.array([0.0, 0.0, config.above - config.height])
    q = [robot.ik(w, yaw) for w in (start + up, start, end, end + up)]
    if any(qi is None for qi in q):
        return "unreachable: inverse kinematics found no joint angles for a push waypoint"
    if not robot.movej(q[0], env.step_simulation, config.travel_speed):
        return "motion step budget exhausted on the approach to the push"
    if not _move_line(env, start + up, start, yaw, replace(config, speed=config.travel_speed)):
        return "motion step budget exhausted on the way down to the push"
    q_start = robot.ik(start, yaw, check=False, near=robot.joint_positions())
    if not robot.movej(q_start, env.step_simulation, config.travel_speed, tolerance=config.land_tolerance):
        return "motion step budget exhausted on the way down to the push"
    if not _move_line(env, start, end, yaw, config):
        return "motion step budget exhausted during the push"
    if not _move_line(env, end, end + up, yaw, replace(config, speed=config.travel_speed)):
        return "motion step budget exhausted on the lift after the push"
    return None


PRIMITIVES = {"pick_place": (pick_place, "suction"), "push": (push, "spatula")}
"""Primitive name (``Task.primitive``) -> (function(env, action, config), robot tool)."""
