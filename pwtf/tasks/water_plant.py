"""Water plant: "Water the plant with the cup".

Success: the cup's mouth is over the pot (inside the rim's circle, above the rim) and the cup is
tilted beyond :data:`TILT` from upright, as if pouring.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p

from pwtf.schemas import World
from pwtf.synth import objects_more as O
from pwtf.synth import world as W
from pwtf.tasks import register_task
from pwtf.tasks.base import Layout, Task
from pwtf.tasks.more_common import home_yaw, point, poses, rot
from pwtf.tasks.state import SceneState

TILT = math.radians(45.0)
"""Tilt from upright that counts as pouring."""

POUR_CLEAR = 0.02
"""Where the progress carries the upright cup: its bottom this far (m) above the pot's rim, the
mouth over the pot's axis. The pot is solid up to its rim (soil), so a target lower than the
cup's height above the rim (it was the mouth 4 cm above the rim: the cup's bottom 5 cm inside the
pot) is reached only by ramming the cup into the pot, where it tips in the fingers: the ground-truth
twin "poured" by such knocks in the suite (water_plant_s0, _s1: the pot pushed 2 cm and tipped up
to 55 degrees), knocks whose outcome the ground-truth world's other masses and frictions did not
repeat (issue 8)."""
POT_CONTACT_W = 0.1
"""Metres of carry cost while the cup touches the pot (pouring never needs to press it)."""
PLAN_TILT_MARGIN = 0.2
"""Radians past :data:`TILT` the planner tilts the cup and the hand (:meth:`WaterPlant.plan_goal`)."""
PLAN_RIM_FRACTION = 0.7
"""Fraction of the rim's radius the planner keeps the mouth within (:meth:`WaterPlant.plan_goal`)."""


@register_task
class WaterPlant(Task):
    name = "water_plant"
    instruction = "Water the plant with the cup"
    subtask_names = ("grasp the cup", "carry it to the plant and pour")

    def build(self, rng, distractors, assets, keep_out=()) -> Layout:
        cup, c_info = O.make_cup(assets, rng)
        pot, p_info = O.make_pot(assets, rng)
        extra = [W.make_distractor(assets, rng, i) for i in range(distractors)]
        W.place(rng, [pot, cup] + extra, keep_out=keep_out, margin=0.05)
        c, b = cup.obj.pose.position, pot.obj.pose.position
        goal = {
            "type": "pour_over",
            "object": "cup",
            "target": "plant_pot",
            "cup_height": c_info["height"],
            "cup_radius": c_info["radius"],
            **p_info,
            "tilt_threshold": TILT,
            "start_distance_xy": float(np.hypot(c[0] - b[0], c[1] - b[1])),
            "start_height": float(c[2]),
        }
        return Layout([pot.obj, cup.obj] + [d.obj for d in extra], [], goal)

    def plan_goal(self, goal: dict) -> dict:
        """The planner pours further in (:data:`PLAN_RIM_FRACTION` of the rim's radius) and
        further over (:data:`PLAN_TILT_MARGIN`), with the hand tilted that far too
        (``hand_tilt_threshold``), not only the cup: a cup pinched at its rim moves in the fingers
        differently in a twin and in the world. On the default water_plant_s0 twin, full seeds 1
        and 2 "poured" with the hand at 0.58 / 0.42 rad and the cup pivoted in the twin's fingers to
        0.95 / 1.06 rad, where the world's cup stayed at 0.74 / 0.48; with the hand at the threshold
        the world's cup hung 0.13 rad behind the hand (0.77 against 0.79 needed), or swung out of
        the rim's circle (8.6 cm from the pot's axis, the twin's 5.8 cm, rim 7.0 cm)."""
        tilt = goal["tilt_threshold"] + PLAN_TILT_MARGIN
        return {
            **goal,
            "tilt_threshold": tilt,
            "hand_tilt_threshold": tilt,
            "rim_radius": PLAN_RIM_FRACTION * goal["rim_radius"],
        }

    def bind(self, goal: dict, start: SceneState) -> dict:
        """The cup's and the pot's frame heights at the start: the mouth and the rim are given
        from their bottoms (see :func:`pwtf.tasks.more_common.bind_frame_heights`)."""
        from pwtf.tasks.more_common import bind_frame_heights

        return bind_frame_heights(goal, start, [goal["object"], goal["target"]])

    @staticmethod
    def measure(state: SceneState, goal: dict) -> tuple[float, float, float]:
        """(mouth's horizontal distance from the pot axis, mouth height above the rim, tilt)."""
        cup, pot = state.objects[goal["object"]], state.objects[goal["target"]]
        mouth = point(cup.position, cup.quaternion, [0, 0, _above_frame(goal, "object", goal["cup_height"])])
        axis = rot(cup.quaternion)[:, 2]
        tilt = math.acos(float(np.clip(axis[2], -1.0, 1.0)))
        rim = point(pot.position, pot.quaternion, [0, 0, _above_frame(goal, "target", goal["rim_z"])])
        return float(np.hypot(*(mouth[:2] - rim[:2]))), float(mouth[2] - rim[2]), tilt

    def success(self, state: SceneState, goal: dict) -> bool:
        d, h, tilt = self.measure(state, goal)
        return (
            d < goal["rim_radius"]
            and h > 0.0
            and tilt > goal["tilt_threshold"]
            and _hand_tilt(state) >= goal.get("hand_tilt_threshold", 0.0)
        )

    def progress(self, state: SceneState, goal: dict) -> float:
        """Dense and staged: the open gripper comes down onto the cup's rim (a funnel distance over
        the whole table), holds it, carries it over the pot's axis with its bottom clear of the
        rim (:data:`POUR_CLEAR`; touching the pot costs :data:`POT_CONTACT_W`), then tilts it
        there; 1.0 only on success. See :func:`pwtf.tasks.more_common.staged`."""
        from pwtf.tasks.more_common import approach, funnel_cost, holding, staged

        if self.success(state, goal):
            return 1.0
        d, h, tilt = self.measure(state, goal)
        cup, pot = state.objects[goal["object"]], state.objects[goal["target"]]
        grasp = point(
            cup.position, cup.quaternion, [0, 0, _above_frame(goal, "object", goal["cup_height"] - 0.02)]
        )
        if not holding(state, goal["object"], grasp):
            return staged(False, approach(state, grasp), 0.0)
        mouth = point(cup.position, cup.quaternion, [0, 0, _above_frame(goal, "object", goal["cup_height"])])
        rim = point(
            pot.position,
            pot.quaternion,
            [0, 0, _above_frame(goal, "target", goal["rim_z"]) + goal["cup_height"] + POUR_CLEAR],
        )
        cost = funnel_cost(mouth, rim, 0.05, 0.5 * goal["rim_radius"])
        cost += POT_CONTACT_W * float(state.touching(goal["object"], goal["target"]))
        carried = 1.0 - cost / (goal["start_distance_xy"] + 0.3)
        over = float(d < goal["rim_radius"] and h > 0.0)
        tilted = over * float(np.clip(tilt / goal["tilt_threshold"], 0.0, 1.0))
        if goal.get("hand_tilt_threshold"):  # the planner's goal: the hand must tilt too
            hand = float(np.clip(_hand_tilt(state) / goal["hand_tilt_threshold"], 0.0, 1.0))
            tilted = min(tilted, over * hand)
        return staged(True, 0.0, 0.7 * carried + 0.3 * tilted)

    def scripted_solution(self, world: World, state: SceneState | None = None) -> list:
        """Grasp the cup from above near its rim, carry it over the pot, tip it over (ends tipped)."""
        from pwtf.sim.robot import Waypoint, down_quat

        goal = world.goal
        pz = poses(world, state)
        (cx, cy, cz), _ = pz[goal["object"]]
        (px, py, pzz), _ = pz[goal["target"]]
        h = goal["cup_height"]
        yaw = home_yaw(world)
        o = down_quat(yaw)
        gz = cz + h - 0.02
        carry = pzz + goal["rim_z"] + 0.05 + (h - 0.02)
        # Tip about the horizontal axis across the finger axis: the pads clamp the cup in that turn.
        axis = [math.cos(yaw), math.sin(yaw), 0.0]
        tip = p.multiplyTransforms([0, 0, 0], p.getQuaternionFromAxisAngle(axis, 1.2), [0, 0, 0], o)[1]
        # The mouth sits 2 cm below the grasp point: put the grasp point over the pot's axis.
        return [
            Waypoint("open"),
            Waypoint("move", (cx, cy, gz + 0.10), o),
            Waypoint("move", (cx, cy, gz), o, speed=0.06),
            Waypoint("close", force=40.0, steps=90),
            Waypoint("move", (cx, cy, carry), o, speed=0.1),
            Waypoint("move", (px, py, carry), o, speed=0.15),
            Waypoint("move", (px, py, carry), tip, speed=0.1),
            Waypoint("wait", steps=60),
        ]


def _hand_tilt(state: SceneState) -> float:
    """The hand's tilt from pointing down (rad; 0 without a robot)."""
    from pwtf.tasks.more_common import hand_axes

    return 0.0 if state.robot is None else hand_axes(state)[1]


def _above_frame(goal: dict, role: str, height: float) -> float:
    """``height`` over the bottom of the goal's ``role`` object, as an offset from its frame."""
    from pwtf.tasks.more_common import frame_height

    return height - frame_height(goal, goal[role])
