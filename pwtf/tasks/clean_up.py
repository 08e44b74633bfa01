"""Clean up: "Wipe the tea with the sponge".

The spill is a thin patch printed on the table (visual only, a static object plus a goal region);
success is the sponge touching it: the sponge's footprint overlaps the spill and its bottom is
down on the table (within a few millimetres; the sponge's contacts are compliant).
"""

from __future__ import annotations

import itertools

import numpy as np

from pwtf.schemas import Pose, Region, World
from pwtf.synth import objects_more as O
from pwtf.synth import world as W
from pwtf.tasks import register_task
from pwtf.tasks.base import Layout, Task
from pwtf.tasks.more_common import carry_yaws, poses, rot, yaw_of
from pwtf.tasks.state import SceneState

DOWN_TOL = 0.004
"""The sponge's lowest corner at most this high above the table counts as down on it, metres."""
PLAN_DOWN_TOL = 0.0005
"""The planner's goal (:meth:`CleanUp.plan_goal`): the sponge's lowest corner this close to the
table (a twin's rigid sponge resting on it reads 0, its frame height bound at the start). Held in
the world's fingers the foam sits higher in the grip than the twin's sponge: clean_up_s1 seed 1
stopped at the twin's 1.3 mm with the world's at 4.0 mm, a hair over :data:`DOWN_TOL`."""
GRIP_ABOVE = 0.008
"""A pinch counts as holding the sponge only with the fingertips' centre at most this far (m) over
its mid-height (:func:`pwtf.tasks.more_common.holding`): in the suite (clean_up_s1 seed 1, default
twin) the planner closed 1.7 cm over it, on the 2.9 cm sponge's top edge; the twin's rigid hull
held, the world's foam squeezed to 4.5 cm and slipped out of the fingers mid-carry."""


@register_task
class CleanUp(Task):
    name = "clean_up"
    instruction = "Wipe the tea with the sponge"
    subtask_names = ("grasp the sponge", "wipe the tea with the sponge")

    def build(self, rng, distractors, assets, keep_out=()) -> Layout:
        sponge, s_info = O.make_sponge(assets, rng)
        spill, info = O.make_spill(assets, rng)
        extra = [W.make_distractor(assets, rng, i) for i in range(distractors)]
        W.place(rng, [spill, sponge] + extra, keep_out=keep_out, margin=0.04)
        c = spill.obj.pose.position
        spill.obj.pose = Pose([c[0], c[1], 0.0001], spill.obj.pose.quaternion)
        s = sponge.obj.pose.position
        goal = {
            "type": "touch_region",
            "object": "sponge",
            "region": "spill",
            "spill_center": [c[0], c[1]],
            "spill_radius": info["radius"],
            "sponge_half_extents": s_info["half_extents"],
            "start_distance_xy": float(np.hypot(s[0] - c[0], s[1] - c[1])),
        }
        r = info["radius_max"]
        region = Region("spill", [c[0], c[1], 0.0002], [r, r, 0.0002])
        return Layout([spill.obj, sponge.obj] + [d.obj for d in extra], [region], goal)

    def plan_goal(self, goal: dict) -> dict:
        """The planner sets the sponge down to :data:`PLAN_DOWN_TOL` (the task asks
        :data:`DOWN_TOL`)."""
        return {**goal, "down_tol": PLAN_DOWN_TOL}

    def bind(self, goal: dict, start: SceneState) -> dict:
        """The sponge's frame height at the start: its box is given from its bottom (see
        :func:`pwtf.tasks.more_common.bind_frame_heights`). A reconstructed sponge's frame sits at
        its centre of mass, 15 mm up on clean_up_s0's default twin: read from there its bottom
        corners stood 15 mm above the table, so only a sponge pressed 11 mm into it counted as down
        on the spill in the twin, and the grasp point sat on its top."""
        from pwtf.tasks.more_common import bind_frame_heights

        return bind_frame_heights(goal, start, [goal["object"]])

    @staticmethod
    def _measure(state: SceneState, goal: dict) -> tuple[float, float]:
        """(gap between the sponge's footprint and the spill centre minus its radius, lowest z)."""
        from pwtf.tasks.more_common import frame_height

        s = state.objects[goal["object"]]
        hx, hy, hz = goal["sponge_half_extents"]
        R = rot(s.quaternion)
        pos = np.asarray(s.position)
        mid = hz - frame_height(goal, goal["object"])  # the box's centre over the frame
        corners = [
            pos + R @ [sx * hx, sy * hy, mid + sz * hz] for sx, sy, sz in itertools.product((-1, 1), repeat=3)
        ]
        low = min(c[2] for c in corners)
        local = R.T @ (np.r_[goal["spill_center"], 0.0] - pos)
        dx, dy = max(abs(local[0]) - hx, 0.0), max(abs(local[1]) - hy, 0.0)
        return float(np.hypot(dx, dy) - goal["spill_radius"]), float(low)

    def success(self, state: SceneState, goal: dict) -> bool:
        gap, low = self._measure(state, goal)
        return gap < 0.0 and low < goal.get("down_tol", DOWN_TOL)

    def progress(self, state: SceneState, goal: dict) -> float:
        """Dense and staged: the open gripper comes down onto the sponge (a funnel distance over
        the whole table, fingers across its width), holds it, carries it above the table to over
        the spill and sets it down there; 1.0 only on success (the criterion does not ask for a
        release). See :func:`pwtf.tasks.more_common.staged`."""
        from pwtf.tasks.more_common import approach, frame_height, funnel_cost, holding, staged

        if self.success(state, goal):
            return 1.0
        sp = state.objects[goal["object"]]
        s = np.asarray(sp.position, float)
        hz = goal["sponge_half_extents"][2] - frame_height(goal, goal["object"])
        grasp = np.array([s[0], s[1], max(s[2] + hz, 0.016)])
        c = np.asarray(goal["spill_center"], float)
        d0 = max(goal["start_distance_xy"], 1e-6)
        if not holding(state, goal["object"], grasp, GRIP_ABOVE):
            pushed = float(np.clip(1.0 - np.hypot(*(s[:2] - c)) / d0, 0.0, 1.0))
            return staged(False, 0.8 * approach(state, grasp, yaw_of(sp.quaternion)) + 0.2 * pushed, 0.0)
        rest = frame_height(goal, goal["object"])  # the frame's height with the sponge down
        cost = funnel_cost(s, [c[0], c[1], rest], 0.05, 0.5 * goal["spill_radius"])
        return staged(True, 0.0, 1.0 - cost / (d0 + 0.2))

    def scripted_solution(self, world: World, state: SceneState | None = None) -> list:
        """Grasp the sponge across its width, set it down on the spill and wipe (ends pressing)."""
        from pwtf.sim.robot import Waypoint, down_quat

        goal = world.goal
        (sx, sy, sz), squat = poses(world, state)[goal["object"]]
        hz = goal["sponge_half_extents"][2]
        cx, cy = goal["spill_center"]
        axis = yaw_of(squat)
        g0, g1 = carry_yaws(axis, axis, world)
        gz = max(sz + hz, 0.016)
        above = hz * 2 + 0.08
        press = gz - sz - 0.004  # sponge bottom 4 mm into its foam
        d = 0.02 * np.array([np.cos(axis), np.sin(axis)])
        o = down_quat(g1)
        return [
            Waypoint("open"),
            Waypoint("move", (sx, sy, gz + 0.10), down_quat(g0)),
            Waypoint("move", (sx, sy, gz), down_quat(g0), speed=0.06),
            Waypoint("close", force=20.0, steps=90),
            Waypoint("move", (sx, sy, above), down_quat(g0), speed=0.1),
            Waypoint("move", (cx, cy, above), o, speed=0.15),
            Waypoint("move", (cx, cy, press + 0.01), o, speed=0.06),
            Waypoint("move", (cx, cy, press), o, speed=0.02),
            Waypoint("move", (cx + d[0], cy + d[1], press), o, speed=0.04),
            Waypoint("move", (cx - d[0], cy - d[1], press), o, speed=0.04),
            Waypoint("move", (cx, cy, press), o, speed=0.04),
            Waypoint("wait", steps=30),
        ]
