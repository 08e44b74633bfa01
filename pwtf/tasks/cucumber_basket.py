"""Cucumber basket: "Put the green cucumber into the basket"."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p

from pwtf.schemas import Region, World
from pwtf.synth import world as W
from pwtf.tasks import register_task
from pwtf.tasks.base import Layout, Task
from pwtf.tasks.state import SceneState


def _yaw(quat) -> float:
    return float(p.getEulerFromQuaternion(quat)[2])


def _in_frame(point, position, quat) -> np.ndarray:
    """``point`` expressed in the frame (position, quat)."""
    R = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    return R.T @ (np.asarray(point) - np.asarray(position))


@register_task
class CucumberBasket(Task):
    name = "cucumber_basket"
    instruction = "Put the green cucumber into the basket"
    subtask_names = ("grasp the green cucumber", "put it into the basket")

    def build(self, rng, distractors, assets, keep_out=()) -> Layout:
        cucumber = W.make_cucumber(assets, rng)
        basket, dims = W.make_basket(assets, rng)
        extra = [W.make_distractor(assets, rng, i) for i in range(distractors)]
        W.place(rng, [basket, cucumber] + extra, keep_out=keep_out)
        b, c = basket.obj.pose.position, cucumber.obj.pose.position
        start = float(np.linalg.norm(np.array(c) - self._target(b, dims["floor_z"])))
        goal = {
            "type": "in_container",
            "object": "cucumber",
            "container": "basket",
            **dims,
            "start_distance": start,
            "start_distance_xy": float(np.hypot(c[0] - b[0], c[1] - b[1])),
            "start_height": float(c[2]),
        }
        hx, hy = dims["inner_half_extents"]
        region = Region(
            "basket_interior_at_start",
            [b[0], b[1], (dims["floor_z"] + dims["rim_z"]) / 2],
            [max(hx, hy), max(hx, hy), (dims["rim_z"] - dims["floor_z"]) / 2],
        )
        return Layout([basket.obj, cucumber.obj] + [d.obj for d in extra], [region], goal)

    @staticmethod
    def _target(basket_pos, floor_z) -> np.ndarray:
        return np.asarray(basket_pos, float) + [0.0, 0.0, floor_z + 0.02]

    def bind(self, goal: dict, start: SceneState) -> dict:
        """The basket's frame height at the start: its floor and rim are given from its bottom
        (see :func:`pwtf.tasks.more_common.bind_frame_heights`)."""
        from pwtf.tasks.more_common import bind_frame_heights

        return bind_frame_heights(goal, start, [goal["container"]])

    def success(self, state: SceneState, goal: dict) -> bool:
        from pwtf.tasks.more_common import frame_height

        obj, box = state.objects[goal["object"]], state.objects[goal["container"]]
        local = _in_frame(obj.position, box.position, box.quaternion)
        local[2] += frame_height(goal, goal["container"])  # from the basket's bottom
        hx, hy = goal["inner_half_extents"]
        inside = abs(local[0]) < hx and abs(local[1]) < hy and goal["floor_z"] < local[2] < goal["rim_z"]
        # "In the basket" means resting there: not still held by the gripper.
        return bool(inside and not state.touching(goal["object"], "robot"))

    def progress(self, state: SceneState, goal: dict) -> float:
        """Dense and staged: the open gripper comes down onto the cucumber (never flat: a funnel
        distance over the whole table, the fingers turned across it), holds it, carries it above
        the rim to over the basket and lowers it in; 1.0 only on success (released inside).
        See :func:`pwtf.tasks.more_common.staged`."""
        from pwtf.tasks.more_common import approach, frame_height, funnel_cost, holding, staged

        if self.success(state, goal):
            return 1.0
        obj, box = state.objects[goal["object"]], state.objects[goal["container"]]
        c, b = np.asarray(obj.position, float), np.asarray(box.position, float)
        grasp = np.array([c[0], c[1], max(c[2], 0.018)])
        held = holding(state, goal["object"], grasp)
        if not held:
            # Resting in the basket but still touched: open the fingers (success) is all that is left.
            return staged(False, approach(state, grasp, _yaw(obj.quaternion)), 0.0)
        hx, hy = goal["inner_half_extents"]
        target = self._target(b, goal["floor_z"] - frame_height(goal, goal["container"])) + [0.0, 0.0, 0.01]
        clear = goal["rim_z"] - goal["floor_z"] + 0.05
        cost = funnel_cost(c, target, clear, 0.5 * min(hx, hy))
        d0 = goal.get("start_distance_xy", goal["start_distance"]) + clear
        return staged(True, 0.0, 1.0 - cost / max(d0 + 0.1, 1e-6))

    def scripted_solution(self, world: World, state: SceneState | None = None) -> list:
        from pwtf.sim.robot import Waypoint, down_quat

        goal = world.goal
        poses = {o.name: (o.pose.position, o.pose.quaternion) for o in world.objects}
        if state is not None:
            poses.update({n: (s.position, s.quaternion) for n, s in state.objects.items()})
        c_pos, c_quat = poses[goal["object"]]
        b_pos, b_quat = poses[goal["container"]]
        # Fingers close across the cucumber's long (x) axis; pick the yaw nearest the home yaw.
        yaw = _grasp_yaw(_yaw(c_quat), world)
        grasp = down_quat(yaw)
        cx, cy, cz = c_pos
        gz = max(cz, 0.018)
        bx, by, bz = b_pos
        rim = bz + goal["rim_z"]
        # Cucumber along the basket's long side, turning the wrist as little as possible while
        # holding (a half turn with the cucumber in hand can wedge it between the fingers).
        place_yaw = _nearest_turn(_yaw(b_quat), yaw)
        return [
            Waypoint("open"),
            Waypoint("move", (cx, cy, gz + 0.12), grasp),
            Waypoint("move", (cx, cy, gz), grasp, speed=0.06),
            Waypoint("close", force=40.0, steps=90),
            Waypoint("move", (cx, cy, rim + 0.10), grasp, speed=0.1),
            Waypoint("move", (bx, by, rim + 0.10), down_quat(place_yaw), speed=0.15),
            Waypoint("move", (bx, by, rim + 0.035), down_quat(place_yaw), speed=0.06),
            Waypoint("open", steps=90),
            Waypoint("move", (bx, by, rim + 0.15), down_quat(place_yaw), speed=0.1),
            Waypoint("wait", steps=120),
        ]


def _grasp_yaw(axis_yaw: float, world: World) -> float:
    """Gripper yaw that closes the fingers across an object axis, nearest the robot's home yaw.

    With :func:`pwtf.sim.robot.down_quat`, yaw = the object's axis yaw closes the fingers across
    it; yaw and yaw + pi are the same grasp, so take the one needing the least wrist turn.
    """
    home = _yaw(world.robot.base_pose.quaternion)  # at home the hand's yaw equals the base's
    best = min(
        (axis_yaw + k * math.pi for k in (-2, -1, 0, 1, 2)),
        key=lambda y: abs(math.remainder(y - home, 2 * math.pi)),
    )
    return math.remainder(best, 2 * math.pi)


def _nearest_turn(axis_yaw: float, yaw: float) -> float:
    """The yaw equivalent to ``axis_yaw`` modulo pi that is closest to ``yaw``."""
    return min((axis_yaw + k * math.pi for k in range(-3, 4)), key=lambda y: abs(y - yaw))
