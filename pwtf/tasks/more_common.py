"""Helpers shared by the tool-use tasks (clean up, water plant, play drum, lowest tune, ...)."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p

from pwtf.schemas import World
from pwtf.tasks.state import SceneState


def yaw_of(quat) -> float:
    return float(p.getEulerFromQuaternion(quat)[2])


def rot(quat) -> np.ndarray:
    return np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)


def point(position, quat, offset) -> np.ndarray:
    """``offset`` (object frame) in the table frame."""
    return np.asarray(position, float) + rot(quat) @ np.asarray(offset, float)


def poses(world: World, state: SceneState | None) -> dict:
    """name -> (position, quaternion), from ``state`` where given, else world.json."""
    out = {o.name: (list(o.pose.position), list(o.pose.quaternion)) for o in world.objects}
    if state is not None:
        out.update({n: (s.position, s.quaternion) for n, s in state.objects.items()})
    return out


def home_yaw(world: World) -> float:
    """At home the hand's yaw equals the robot base's."""
    return yaw_of(world.robot.base_pose.quaternion)


def carry_yaws(axis_now: float, axis_goal: float, world: World) -> tuple[float, float]:
    """Hand yaws to grasp across an object axis and to put that axis at ``axis_goal``.

    With :func:`pwtf.sim.robot.down_quat`, hand yaw = axis yaw (mod pi) closes the fingers across
    the axis. The hand turns by the object's turn; of the two grasps (yaw and yaw + pi) take the
    one that keeps the wrist nearest its home yaw at both ends.
    """
    home = home_yaw(world)
    turn = math.remainder(axis_goal - axis_now, 2 * math.pi)
    best = None
    for k in range(-3, 4):
        g = axis_now + k * math.pi
        cost = max(abs(g - home), abs(g + turn - home))
        if best is None or cost < best[0]:
            best = (cost, g)
    return best[1], best[1] + turn


def held(state: SceneState, name: str) -> bool:
    return state.touching(name, "robot")


def reach(state: SceneState, target, scale: float = 0.4) -> float:
    if state.robot is None:
        return 0.0
    d = float(np.linalg.norm(np.asarray(state.robot.ee_position) - np.asarray(target)))
    return float(np.clip(1.0 - d / scale, 0.0, 1.0))


def head_point(state: SceneState, goal: dict) -> np.ndarray:
    """Centre of the drum stick's head, table frame."""
    s = state.objects[goal["stick"]]
    return point(s.position, s.quaternion, goal["head_offset"])


def strike(
    world: World, state: SceneState | None, head_target, axis_goal: float, clear_z: float, pitch: float = 0.15
) -> list:
    """Pick the stick up by its handle and bring its head down onto ``head_target`` (ends pressing).

    The stick's axis (tail to head) ends pointing along ``axis_goal``, tipped head-down by
    ``pitch`` radians so the head, not the handle, meets the target first; it travels at
    ``clear_z`` (head's bottom clear of everything below).
    """
    import pybullet as p

    from pwtf.sim.robot import Waypoint, down_quat

    goal = world.goal
    pos, quat = poses(world, state)[goal["stick"]]
    R = rot(quat)
    axis_pt = point(pos, quat, goal["grasp_offset"])
    gz = max(float(axis_pt[2]) + 0.001, 0.012)
    grip = np.array([axis_pt[0], axis_pt[1], gz])
    rel = point(pos, quat, goal["head_offset"]) - grip  # grasp point -> head centre
    axis_now = math.atan2(R[1, 0], R[0, 0])
    g0, g1 = carry_yaws(axis_now, axis_goal, world)
    turn = g1 - g0
    c, s = math.cos(turn), math.sin(turn)
    rel_goal = np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1], rel[2]])
    w = [-math.sin(axis_goal), math.cos(axis_goal), 0.0]
    tip = p.getQuaternionFromAxisAngle(w, pitch)
    rel_goal = rot(tip) @ rel_goal
    hand = np.asarray(head_target, float) - rel_goal
    lift = clear_z + goal["head_radius"] - rel_goal[2]
    o1 = p.multiplyTransforms([0, 0, 0], tip, [0, 0, 0], down_quat(g1))[1]
    return [
        Waypoint("open"),
        Waypoint("move", (grip[0], grip[1], gz + 0.10), down_quat(g0)),
        Waypoint("move", tuple(grip), down_quat(g0), speed=0.06),
        Waypoint("close", force=40.0, steps=90),
        Waypoint("move", (grip[0], grip[1], lift), down_quat(g0), speed=0.1),
        Waypoint("move", (hand[0], hand[1], lift), o1, speed=0.15),
        Waypoint("move", (hand[0], hand[1], hand[2] + 0.02), o1, speed=0.08),
        Waypoint("move", tuple(hand), o1, speed=0.03),
        Waypoint("wait", steps=30),
    ]
