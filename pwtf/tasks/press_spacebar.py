"""Press spacebar: "Press the space on the keyboard"."""

from __future__ import annotations

import numpy as np
import pybullet as p

from pwtf.schemas import World
from pwtf.synth import world as W
from pwtf.tasks import register_task
from pwtf.tasks.base import Layout, Task
from pwtf.tasks.state import SceneState

PRESSED = 0.75
"""Fraction of the spacebar's travel that counts as pressed (half travel does not)."""


def _point(position, quat, offset) -> np.ndarray:
    R = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    return np.asarray(position) + R @ np.asarray(offset)


@register_task
class PressSpacebar(Task):
    name = "press_spacebar"
    instruction = "Press the space on the keyboard"
    needs_fingers = False  # pressed with the closed fingertips (the scripted solution turns the hand)
    keep_closed = True

    def build(self, rng, distractors, assets, keep_out=()) -> Layout:
        keyboard, info = W.make_keyboard(assets, rng)
        extra = [W.make_distractor(assets, rng, i) for i in range(distractors)]
        W.place(rng, [keyboard] + extra, keep_out=keep_out)
        goal = {"type": "press_joint", "object": "keyboard", **info, "pressed_fraction": PRESSED}
        return Layout([keyboard.obj] + [d.obj for d in extra], [], goal)

    @staticmethod
    def fraction(state: SceneState, goal: dict) -> float:
        """How far the spacebar is down, 0 (up) .. 1 (full travel)."""
        q = state.joints[goal["joint"]]
        return float(np.clip(-q / goal["travel"], 0.0, 1.0))

    def success(self, state: SceneState, goal: dict) -> bool:
        return self.fraction(state, goal) >= goal["pressed_fraction"]

    def progress(self, state: SceneState, goal: dict) -> float:
        press = min(1.0, self.fraction(state, goal) / goal["pressed_fraction"])
        if state.robot is None:
            return press
        kb = state.objects[goal["object"]]
        top = _point(kb.position, kb.quaternion, goal["spacebar_offset"])
        d = float(np.linalg.norm(np.asarray(state.robot.ee_position) - top))
        reach = float(np.clip(1.0 - d / 0.5, 0.0, 1.0))
        return 0.4 * reach + 0.6 * press

    def scripted_solution(self, world: World, state: SceneState | None = None) -> list:
        """Ends while the spacebar is held down: success is judged in that state."""
        from pwtf.sim.robot import TIP_DEPTH, Waypoint, down_quat

        goal = world.goal
        kb = next(o for o in world.objects if o.name == goal["object"])
        pos, quat = kb.pose.position, kb.pose.quaternion
        if state is not None:
            pos, quat = state.objects[kb.name].position, state.objects[kb.name].quaternion
        top = _point(pos, quat, goal["spacebar_offset"])
        yaw = float(p.getEulerFromQuaternion(quat)[2])
        # Closed fingers side by side along the spacebar's long axis: both tips land on it.
        o = down_quat(yaw + np.pi / 2)
        # Aim just short of the end stop: pushing into it only loads the joint limit.
        press = top[2] - 0.9 * goal["travel"] + TIP_DEPTH
        return [
            Waypoint("close", force=20.0, steps=60),
            Waypoint("move", (top[0], top[1], top[2] + 0.10), o),
            Waypoint("move", (top[0], top[1], top[2] + TIP_DEPTH + 0.01), o, speed=0.05),
            Waypoint("move", (top[0], top[1], press), o, speed=0.02),
            Waypoint("wait", steps=60),
        ]
