"""Lowest tune: "Play the lowest pitch with the drum stick".

The xylophone's bars are separate static bodies (contacts are per body), graded in length;
the longest plays the lowest pitch. Success: the stick is held by the robot, touches the longest
bar with its head down on it, and touches no other bar.
"""

from __future__ import annotations

import math

import numpy as np

from pwtf.schemas import Pose, World
from pwtf.synth import objects_more as O
from pwtf.synth import world as W
from pwtf.tasks import register_task
from pwtf.tasks.base import Layout, Task
from pwtf.tasks.more_common import head_point, held, point, poses, rot, strike
from pwtf.tasks.state import SceneState

REGION = (0.34, 0.9, -0.28, 0.3)
"""Where the xylophone and the stick go: a little more of the table than the default workspace."""

ON_TOL = 0.005
"""Head bottom at most this far above the bar's top counts as on it, metres."""

HEAD_UP_W = 0.3
"""Metres of held-stage cost per unit of :func:`pwtf.tasks.more_common.head_up_cost`."""


@register_task
class LowestTune(Task):
    name = "lowest_tune"
    instruction = "Play the lowest pitch with the drum stick"
    subtask_names = ("grasp the drum stick by its handle", "bring the stick's head down on the longest bar")

    def build(self, rng, distractors, assets, keep_out=()) -> Layout:
        stick, s_info = O.make_stick(assets, rng)
        xylo, bars, x_info = O.make_xylophone(assets, rng)
        extra = [W.make_distractor(assets, rng, i) for i in range(distractors)]
        W.place(rng, [xylo, stick] + extra, region=REGION, keep_out=keep_out, margin=0.02)
        O.rest_stick(stick, s_info)
        x, y, _ = xylo.obj.pose.position
        xylo.obj.pose = Pose([x, y, 0.0], xylo.obj.pose.quaternion)
        O.place_bars(xylo.obj, bars, x_info)
        longest = max(x_info["bars"], key=lambda b: b["length"])
        goal = {
            "type": "tool_contact_one_of",
            "stick": "drum_stick",
            "target": longest["name"],
            "instrument": xylo.obj.name,
            "target_half_extents": [
                x_info["bar_half_width"],
                longest["length"] / 2,
                x_info["bar_half_thickness"],
            ],
            **s_info,
            **x_info,
        }
        bar = next(b for b in bars if b.name == longest["name"])
        head = point(stick.obj.pose.position, stick.obj.pose.quaternion, s_info["head_offset"])
        goal["start_distance_xy"] = float(np.hypot(*(head[:2] - np.asarray(bar.pose.position[:2]))))
        return Layout([xylo.obj] + bars + [stick.obj] + [d.obj for d in extra], [], goal)

    def bind(self, goal: dict, start: SceneState) -> dict:
        """The stick's head and grasp offsets at the heights it shows at the start
        (:func:`pwtf.tasks.more_common.bind_stick`), and how the target bar lies in its own frame:
        ``target_turn``, the angle from the frame's x to the direction the bars are laid along
        (to the nearest neighbour's centre, mod pi). An asset bar's frame has its width along x
        (0); a reconstructed bar's frame has the table's axes, so its rectangle read in them was
        turned by the xylophone's yaw (lowest_tune_s0's default twin: the head's distance outside
        the bar read 3.4 cm off at the start)."""
        from pwtf.tasks.more_common import bind_stick

        bar = start.objects[goal["target"]]
        centre = np.asarray(bar.position, float)
        others = [
            np.asarray(start.objects[b["name"]].position, float)
            for b in goal["bars"]
            if b["name"] != goal["target"]
        ]
        turn = 0.0
        if others:
            nearest = min(others, key=lambda c: float(np.linalg.norm((c - centre)[:2])))
            local = rot(bar.quaternion).T @ (nearest - centre)
            turn = math.remainder(math.atan2(local[1], local[0]), math.pi)
        out = {**bind_stick(goal, start), "target_turn": float(turn)}
        entry = next((b for b in goal.get("bars", []) if b["name"] == goal["target"]), None)
        if entry is not None and "offset" in entry:
            # The bar's top over the table, from the xylophone's bottom (it stands on the table):
            # a reconstructed bar's frame sits at its solid's centre of mass, which the fused
            # rails below pull down (lowest_tune_s0's default twin: the head touching the bar read
            # 8-10 mm above its top, never within ON_TOL).
            out["target_top_z"] = float(entry["offset"][2] + goal["target_half_extents"][2])
        return out

    @staticmethod
    def measure(state: SceneState, goal: dict) -> tuple[float, float]:
        """(head centre's distance outside the target bar's top rectangle, head bottom above it)."""
        head = head_point(state, goal)
        bar = state.objects[goal["target"]]
        hx, hy, hz = goal["target_half_extents"]
        local = rot(bar.quaternion).T @ (head - np.asarray(bar.position))
        c, s = math.cos(goal.get("target_turn", 0.0)), math.sin(goal.get("target_turn", 0.0))
        local[:2] = [c * local[0] + s * local[1], -s * local[0] + c * local[1]]  # into the bar's axes
        out = math.hypot(max(abs(local[0]) - hx, 0.0), max(abs(local[1]) - hy, 0.0))
        if "target_top_z" in goal:
            return float(out), float(head[2] - goal["head_radius"] - goal["target_top_z"])
        return float(out), float(local[2] - goal["head_radius"] - hz)

    def success(self, state: SceneState, goal: dict) -> bool:
        s = goal["stick"]
        others = [b["name"] for b in goal["bars"] if b["name"] != goal["target"]]
        out, h = self.measure(state, goal)
        return bool(
            held(state, s)
            and state.touching(s, goal["target"])
            and not any(state.touching(s, b) for b in others)
            and out < 0.5 * goal["head_radius"]
            and h < ON_TOL
        )

    def progress(self, state: SceneState, goal: dict) -> float:
        """Dense and staged: the open gripper comes down onto the stick's handle (a funnel distance
        over the whole table, fingers across the stick), holds it, brings the head above the
        longest bar and down onto its centre; 1.0 only on success.
        See :func:`pwtf.tasks.more_common.staged`."""
        from pwtf.tasks.more_common import (
            approach,
            funnel_cost,
            head_up_cost,
            holding,
            staged,
            stick_grasp,
        )

        if self.success(state, goal):
            return 1.0
        grasp, axis = stick_grasp(state, goal)
        if not holding(state, goal["stick"], grasp):
            return staged(False, approach(state, grasp, axis), 0.0)
        bar = state.objects[goal["target"]]
        hx, hy, hz = goal["target_half_extents"]
        target = point(bar.position, bar.quaternion, [0, 0, hz]) + [0.0, 0.0, goal["head_radius"] - 0.003]
        if "target_top_z" in goal:
            target[2] = goal["target_top_z"] + goal["head_radius"] - 0.003
        cost = funnel_cost(head_point(state, goal), target, 0.08, 0.5 * goal["head_radius"])
        # The head goes down by tipping the stick head-down, the hand clear of the bars.
        cost += HEAD_UP_W * head_up_cost(state, goal)
        return staged(True, 0.0, 1.0 - cost / (goal["start_distance_xy"] + 0.3))

    def scripted_solution(self, world: World, state: SceneState | None = None) -> list:
        """Stick across the bars from beyond the longest end, head on the longest bar's middle.

        Coming in across the bars, any slip of the stick along the fingers moves the head along the
        bar, where it has room, not onto a neighbour.
        """
        goal = world.goal
        pz = poses(world, state)
        (bx, by, bz), _ = pz[goal["target"]]
        (cx, cy, _), _ = pz[goal["instrument"]]
        top = bz + goal["target_half_extents"][2]
        along = math.atan2(cy - by, cx - bx)  # from the longest bar towards the others
        target = (bx, by, top + goal["head_radius"] - 0.003)
        return strike(world, state, target, along, top + 0.06)
