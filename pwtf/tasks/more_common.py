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
