"""Unplug charger: "Unplug the charger".

The power strip is static; the charger's core sits in the strip's socket recess, held there by a
breakable joint to the strip (:class:`pwtf.schemas.BreakableJoint` in world.json, simulated by
:class:`pwtf.synth.world.Breakable`): a fixed connection that gives way once the pull out of the
socket (along the strip's up axis, averaged over 8 simulation steps) exceeds
:data:`pwtf.synth.objects_more.PLUG_BREAK_FORCE` (15 N). Gravity, pushes into the socket or
sideways, and brief contact spikes do not unplug it; a grasp pulling up does. The score stage grasps
with the planner's finger force (:attr:`pwtf.sim.actions.ActionConfig.finger_force`, 40 N by
default), as the twin's rollouts do; a Franka grasp held ~60 N already at 20 N (measured), well
above the break force. Once out it stays out: dropped back into the recess it is not plugged in
again. :meth:`pwtf.synth.world.LoadedWorld.broken` gives the step at which it broke. The
ground-truth twin carries the same joint, and saved states carry its state (connected or broken).

Success (unchanged by the joint): the charger is out of the socket by a distance, its core's bottom
at least :data:`OUT_HEIGHT` above the strip's top, or the charger moved :data:`OUT_SIDE` sideways
from the socket (set down elsewhere). The planner aims further (:meth:`UnplugCharger.plan_goal`).
"""

from __future__ import annotations

import numpy as np

from pwtf.schemas import Pose, World
from pwtf.synth import objects_more as O
from pwtf.synth import world as W
from pwtf.tasks import register_task
from pwtf.tasks.base import Layout, Task
from pwtf.tasks.more_common import carry_yaws, point, poses, rot, yaw_of
from pwtf.tasks.state import SceneState

OUT_HEIGHT = 0.01
"""Core bottom this far above the strip's top counts as out, metres."""
OUT_SIDE = 0.03
"""Or the charger this far (horizontally) from its socket."""
PLAN_OUT_HEIGHT = 0.03
"""The planner's goal (:meth:`UnplugCharger.plan_goal`): the core's bottom this far over the strip."""
PLAN_OUT_SIDE = 0.05
"""Or the charger this far from its socket, in the planner's goal."""


@register_task
class UnplugCharger(Task):
    name = "unplug_charger"
    instruction = "Unplug the charger"
    subtask_names = ("grasp the charger's plug", "pull the plug out of the socket")

    def build(self, rng, distractors, assets, keep_out=()) -> Layout:
        strip, plug, info = O.make_power_strip(assets, rng)
        extra = [W.make_distractor(assets, rng, i) for i in range(distractors)]
        W.place(rng, [strip] + extra, keep_out=keep_out, margin=0.03)
        x, y, _ = strip.obj.pose.position
        strip.obj.pose = Pose([x, y, 0.0], strip.obj.pose.quaternion)
        # Exactly at its joint's connected pose: the joint holds it from the first step.
        seat = point([x, y, 0.0], strip.obj.pose.quaternion, info["seat"])
        plug.obj.pose = Pose([float(v) for v in seat], list(strip.obj.pose.quaternion))
        goal = {"type": "unplug", "object": "charger", "socket_of": "power_strip", **info}
        return Layout([strip.obj, plug.obj] + [d.obj for d in extra], [], goal)

    def plan_goal(self, goal: dict) -> dict:
        """The planner pulls the charger well clear (:data:`PLAN_OUT_HEIGHT`, 3 cm, not 1 cm; or
        :data:`PLAN_OUT_SIDE` sideways): a grasp on a reconstructed charger's hull lifts the real
        one by less. On the default unplug_charger_s0 twin, full seed 0 stopped at the twin's first
        success (the core 1 cm out) with the world's charger held but only 6.4 mm out."""
        return {**goal, "out_height": PLAN_OUT_HEIGHT, "out_side": PLAN_OUT_SIDE}

    def bind(self, goal: dict, start: SceneState) -> dict:
        """Record where the charger starts in the strip's frame (``start_local``): plugged in, that is
        its seat, in this world's frames. A reconstructed twin's charger and strip frames sit at
        their solids (the charger's above the strip's top, the strip's mid-height), not at the
        asset's socket floor and base, so the asset's ``socket_offset`` put the twin's charger
        2-3 cm "out" before anything moved (every full-method plan "succeeded" in 1 step there)."""
        plug, strip = start.objects[goal["object"]], start.objects[goal["socket_of"]]
        start_local = rot(strip.quaternion).T @ (np.asarray(plug.position) - np.asarray(strip.position))
        # The grasp height is given over the asset's frame, the seat (goal["seat"][2] over the
        # table, the strip standing on it); taken over this world's frame instead. The twin's
        # charger frame sat 23 mm above the seat (unplug_charger_s0's default twin), so its grasp
        # point hung in the air over the charger's top.
        grip = goal["seat"][2] + goal["grip_height"] - float(plug.position[2])
        return {**goal, "start_local": [float(v) for v in start_local], "grip_height": float(grip)}

    @staticmethod
    def measure(state: SceneState, goal: dict) -> tuple[float, float]:
        """(core bottom's height above the strip's top, horizontal distance from the socket).
        With ``start_local`` (:meth:`bind`): measured from where the charger started, seated."""
        plug, strip = state.objects[goal["object"]], state.objects[goal["socket_of"]]
        rel = rot(strip.quaternion).T @ (np.asarray(plug.position) - np.asarray(strip.position))
        if "start_local" in goal:  # the seat as this world had it: seat height over the floor kept
            seat_gap = goal["seat"][2] - goal["socket_offset"][2]
            local = rel - np.asarray(goal["start_local"]) + [0.0, 0.0, seat_gap]
        else:
            local = rel - np.asarray(goal["socket_offset"])
        return float(local[2] - goal["socket_depth"]), float(np.hypot(local[0], local[1]))

    def success(self, state: SceneState, goal: dict) -> bool:
        up, side = self.measure(state, goal)
        return up > goal.get("out_height", OUT_HEIGHT) or side > goal.get("out_side", OUT_SIDE)

    def progress(self, state: SceneState, goal: dict) -> float:
        """Dense and staged: the open gripper comes down onto the charger (a funnel distance over
        the whole table, fingers across its narrow side), holds it and pulls it out; 1.0 only on
        success. See :func:`pwtf.tasks.more_common.staged`."""
        from pwtf.tasks.more_common import approach, holding, staged

        if self.success(state, goal):
            return 1.0
        up, side = self.measure(state, goal)
        out_h, out_s = goal.get("out_height", OUT_HEIGHT), goal.get("out_side", OUT_SIDE)
        out = float(
            np.clip(max((up + goal["socket_depth"]) / (goal["socket_depth"] + out_h), side / out_s), 0, 1)
        )
        plug = state.objects[goal["object"]]
        grasp = np.asarray(plug.position, float) + [0.0, 0.0, goal["grip_height"]]
        if not holding(state, goal["object"], grasp):
            return max(staged(False, approach(state, grasp, yaw_of(plug.quaternion)), 0.0), 0.25 * out)
        return staged(True, 0.0, out)

    def scripted_solution(self, world: World, state: SceneState | None = None) -> list:
        """Grasp the charger across its narrow side and pull it straight up (ends holding it)."""
        from pwtf.sim.robot import Waypoint, down_quat

        goal = world.goal
        (x, y, z), q = poses(world, state)[goal["object"]]
        yaw, _ = carry_yaws(yaw_of(q), yaw_of(q), world)
        o = down_quat(yaw)
        gz = z + goal["grip_height"]
        return [
            Waypoint("open"),
            Waypoint("move", (x, y, gz + 0.10), o),
            Waypoint("move", (x, y, gz), o, speed=0.05),
            Waypoint("close", force=40.0, steps=90),
            Waypoint("move", (x, y, gz + 0.02), o, speed=0.02),
            Waypoint("move", (x, y, gz + 0.07), o, speed=0.06),
            Waypoint("wait", steps=30),
        ]
