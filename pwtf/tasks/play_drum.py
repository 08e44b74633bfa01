"""Play drum: "Hit the drum with the drum stick".

Success: the stick is held by the robot and touches the drum, with its head down on the
membrane (inside the membrane's circle, at its height). A stick lying against the drum, or one
touching only the shell or rim, does not count.
"""

from __future__ import annotations

import math

import numpy as np

from pwtf.schemas import Pose, World
from pwtf.synth import objects_more as O
from pwtf.synth import world as W
from pwtf.tasks import register_task
from pwtf.tasks.base import Layout, Task
from pwtf.tasks.more_common import head_point, held, point, poses, strike
from pwtf.tasks.state import SceneState

ON_TOL = 0.005
"""Head bottom at most this far above the membrane counts as on it, metres."""

PLAN_MAX_AXIS_Z = 0.0
"""The planner's hit has the stick level or head-down (sin of its pitch at most this, see
:meth:`PlayDrum.plan_goal`)."""
HEAD_UP_W = 0.5
"""Metres of held-stage cost per unit of head-up pitch (sin) beyond ``max_axis_z`` (planner's goal)."""


@register_task
class PlayDrum(Task):
    name = "play_drum"
    instruction = "Hit the drum with the drum stick"
    subtask_names = ("grasp the drum stick by its handle", "bring the stick's head down on the drum")

    def build(self, rng, distractors, assets, keep_out=()) -> Layout:
        stick, s_info = O.make_stick(assets, rng)
        drum, d_info = O.make_drum(assets, rng)
        extra = [W.make_distractor(assets, rng, i) for i in range(distractors)]
        W.place(rng, [drum, stick] + extra, keep_out=keep_out, margin=0.04)
        O.rest_stick(stick, s_info)
        x, y, _ = drum.obj.pose.position
        drum.obj.pose = Pose([x, y, 0.0], drum.obj.pose.quaternion)
        goal = {"type": "tool_contact", "stick": "drum_stick", "target": "drum", **s_info, **d_info}
        head = point(stick.obj.pose.position, stick.obj.pose.quaternion, s_info["head_offset"])
        goal["start_distance_xy"] = float(np.hypot(head[0] - x, head[1] - y))
        return Layout([drum.obj, stick.obj] + [d.obj for d in extra], [], goal)

    def bind(self, goal: dict, start: SceneState) -> dict:
        """The drum's frame height at the start: the membrane's height is given from the drum's
        bottom (see :func:`pwtf.tasks.more_common.bind_frame_heights`). A reconstructed drum's
        frame sits at its solid's centre of mass, about half its height up: read from there the
        membrane stood 5 cm above the real one, so a held stick touching the drum anywhere inside
        its radius counted as a hit in the twin (play_drum_s0). The stick's offsets: :func:`bind_stick`."""
        from pwtf.tasks.more_common import bind_frame_heights, bind_stick

        return bind_stick(bind_frame_heights(goal, start, [goal["target"]]), start)

    def plan_goal(self, goal: dict) -> dict:
        """The planner's hit has the stick level or pointing head-down (``max_axis_z``), as the
        scripted strike has it: a head-up stick (the hand lower than the head) pivots in the
        fingers when the head meets the membrane, and differently in a twin and in the world. On
        the default play_drum_s0 twin, full seeds 2 and 5 hit with the stick 1.1-1.4 degrees head-up
        in the twin, where the world's stick pivoted to 5.6-6.3 degrees and left the head 8.6-9 mm
        over the membrane; every ground-truth-twin hit there was head-down (1.6-8 degrees)."""
        return {**goal, "max_axis_z": PLAN_MAX_AXIS_Z}

    @staticmethod
    def membrane_centre(state: SceneState, goal: dict) -> np.ndarray:
        """Centre of the drum's membrane (its top), table frame."""
        from pwtf.tasks.more_common import frame_height

        drum = state.objects[goal["target"]]
        return point(
            drum.position, drum.quaternion, [0, 0, goal["membrane_z"] - frame_height(goal, goal["target"])]
        )

    @staticmethod
    def measure(state: SceneState, goal: dict) -> tuple[float, float]:
        """(head centre's horizontal distance from the drum axis, head bottom above the membrane)."""
        head = head_point(state, goal)
        top = PlayDrum.membrane_centre(state, goal)
        return float(np.hypot(*(head[:2] - top[:2]))), float(head[2] - goal["head_radius"] - top[2])

    def success(self, state: SceneState, goal: dict) -> bool:
        d, h = self.measure(state, goal)
        return bool(
            held(state, goal["stick"])
            and state.touching(goal["stick"], goal["target"])
            and d < goal["membrane_radius"]
            and h < ON_TOL
            and _axis_z(state, goal) <= goal.get("max_axis_z", math.inf)
        )

    def progress(self, state: SceneState, goal: dict) -> float:
        """Dense and staged: the open gripper comes down onto the stick's handle (a funnel distance
        over the whole table, fingers across the stick), holds it, brings the head above the drum
        and down onto the membrane, the hand kept above the drum's top; 1.0 only on success.
        See :func:`pwtf.tasks.more_common.staged`."""
        from pwtf.tasks.more_common import approach, funnel_cost, holding, staged, stick_grasp

        if self.success(state, goal):
            return 1.0
        grasp, axis = stick_grasp(state, goal)
        if not holding(state, goal["stick"], grasp):
            return staged(False, approach(state, grasp, axis), 0.0)
        top = self.membrane_centre(state, goal)
        target = top + [0.0, 0.0, goal["head_radius"] - 0.004]
        cost = funnel_cost(head_point(state, goal), target, 0.08, 0.5 * goal["membrane_radius"])
        # The hand stays above the drum's top (the handle is outside the shell when the head is
        # over the membrane): the head goes down by pitching the stick, not by sweeping it low.
        cost += 0.5 * max(0.0, float(top[2]) + 0.005 - float(grasp[2]))
        if "max_axis_z" in goal:  # the planner's goal: level or head-down at the hit
            cost += HEAD_UP_W * max(0.0, _axis_z(state, goal) - goal["max_axis_z"])
        return staged(True, 0.0, 1.0 - cost / (goal["start_distance_xy"] + 0.3))

    def scripted_solution(self, world: World, state: SceneState | None = None) -> list:
        from pwtf.tasks.more_common import frame_height

        goal = world.goal
        pz = poses(world, state)
        (dx, dy, dz), _ = pz[goal["target"]]
        bx, by, _ = world.robot.base_pose.position
        top = dz + goal["membrane_z"] - frame_height(goal, goal["target"])
        target = (dx, dy, top + goal["head_radius"] - 0.004)
        # Head pointing away from the robot: the hand stays between the robot and the drum.
        return strike(world, state, target, math.atan2(dy - by, dx - bx), top + 0.06)


def _axis_z(state: SceneState, goal: dict) -> float:
    """Sin of the stick's pitch, tail to head (> 0: head up)."""
    from pwtf.tasks.more_common import rot

    s = state.objects[goal["stick"]]
    u = np.asarray(goal["head_offset"], float)
    return float((rot(s.quaternion) @ (u / np.linalg.norm(u)))[2])
