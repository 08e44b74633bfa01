"""Pair up shoes: "Pair up the shoes".

Two pairs of shoes, a colour per pair; each shoe is a left or a right (mirror-image soles).
Success: in each pair the two shoes stand upright, point the same way (within
:data:`YAW_TOL`) and stand side by side with the left shoe on the left: the right shoe's centre
:data:`SIDE` metres to the left shoe's right, give or take, and level with it (within
:data:`LEVEL_TOL` along the shoes). Anti-parallel, swapped or mixed pairs fail.
"""

from __future__ import annotations

import math

import numpy as np

from pwtf.schemas import World
from pwtf.synth import objects_more as O
from pwtf.synth import world as W
from pwtf.tasks import register_task
from pwtf.tasks.base import Layout, Task
from pwtf.tasks.more_common import carry_yaws, home_yaw, poses, rot, yaw_of
from pwtf.tasks.state import SceneState

YAW_TOL = math.radians(20.0)
SIDE = (0.06, 0.15)
"""Allowed distance of the right shoe's centre to the right of the left one, metres."""
SPACING = 0.10
"""Where the scripted solution puts a shoe beside its partner."""
LEVEL_TOL = 0.04
UPRIGHT_TOL = math.radians(20.0)
REGION = (0.34, 0.9, -0.28, 0.3)
TURN_W = 0.3
"""Metres of carry cost per radian the held shoe still has to turn. An action turns at most 0.2 rad
but moves up to 0.1 m, so at 0.3 m/rad a full turn step is worth as much as a 6 cm move: the turn
(the long part, up to ~16 steps for half a turn) goes on while the shoe is carried, not after."""
PAIR_NAMES = ["red", "blue"]
"""Colour names of :data:`PAIR_COLOURS`, for the subtasks."""
PAIR_COLOURS = [((0.75, 0.1, 0.1), (0.9, 0.25, 0.2)), ((0.1, 0.3, 0.75), (0.2, 0.45, 0.9))]


def _relative(state: SceneState, left: str, right: str) -> tuple[float, float, float]:
    """(right shoe to the left shoe's right, along the shoes, heading difference)."""
    a, b = state.objects[left], state.objects[right]
    local = rot(a.quaternion).T @ (np.asarray(b.position) - np.asarray(a.position))
    dyaw = math.remainder(yaw_of(b.quaternion) - yaw_of(a.quaternion), 2 * math.pi)
    return float(-local[1]), float(local[0]), float(dyaw)


def _upright(state: SceneState, name: str) -> bool:
    return rot(state.objects[name].quaternion)[2, 2] > math.cos(UPRIGHT_TOL)


@register_task
class PairShoes(Task):
    name = "pair_shoes"
    instruction = "Pair up the shoes"

    def build(self, rng, distractors, assets, keep_out=()) -> Layout:
        shoes, pairs = [], []
        for i, (lo, hi) in enumerate(PAIR_COLOURS):
            length, width = float(rng.uniform(0.14, 0.15)), float(rng.uniform(0.055, 0.06))
            rgb = rng.uniform(lo, hi)
            names = [f"shoe_{i}_left", f"shoe_{i}_right"]
            for name, right in zip(names, (False, True)):
                shoes.append(O.make_shoe(assets, rng, name, length, width, right, rgb))
            pairs.append({"left": names[0], "right": names[1], "length": length, "width": width})
        extra = [W.make_distractor(assets, rng, i) for i in range(distractors)]
        W.place(rng, shoes + extra, region=REGION, keep_out=keep_out, margin=0.01)
        goal = {"type": "pair_up", "pairs": pairs}
        return Layout([s.obj for s in shoes] + [d.obj for d in extra], [], goal)

    @staticmethod
    def paired(state: SceneState, pair: dict) -> bool:
        side, along, dyaw = _relative(state, pair["left"], pair["right"])
        return bool(
            _upright(state, pair["left"])
            and _upright(state, pair["right"])
            and abs(dyaw) < YAW_TOL
            and SIDE[0] < side < SIDE[1]
            and abs(along) < LEVEL_TOL
        )

    def success(self, state: SceneState, goal: dict) -> bool:
        return all(self.paired(state, pair) for pair in goal["pairs"])

    def progress(self, state: SceneState, goal: dict) -> float:
        """Dense and staged, pair by pair in the goal's order: each finished pair counts 1; for the
        first unfinished one, of its two shoes the one whose spot beside its partner (turned
        parallel, :data:`SPACING` to the correct side) is nearer is the mover: the open gripper
        comes down onto it (a funnel distance over the whole table), holds it and carries it to
        that spot, turned. Mean over pairs, below 1 until success.
        See :func:`pwtf.tasks.more_common.staged`."""
        if self.success(state, goal):
            return 1.0
        pairs = goal["pairs"]
        done = [self.paired(state, pair) for pair in pairs]
        k = done.index(False)
        _, current = self._current(state, pairs[k])
        score = (sum(done) - done[k] + current) / len(pairs)
        return float(np.clip(score, 0.0, 0.95 if sum(done) < len(pairs) - 1 else 0.975))

    @staticmethod
    def _current(state: SceneState, pair: dict) -> tuple[bool, float]:
        """(the mover is held, the staged progress of the pair in hand); see :meth:`progress`."""
        from pwtf.tasks.more_common import approach, funnel_cost, holding, staged

        options = []
        for keep, mover, sign in ((pair["left"], pair["right"], -1.0), (pair["right"], pair["left"], 1.0)):
            kp, kq = state.objects[keep].position, state.objects[keep].quaternion
            target = np.asarray(kp, float) + rot(kq) @ [0.0, sign * SPACING, 0.0]
            m = state.objects[mover]
            turn = abs(math.remainder(yaw_of(m.quaternion) - yaw_of(kq), 2 * math.pi))
            options.append(
                (
                    float(np.hypot(*(np.asarray(m.position[:2]) - target[:2]))) + 0.1 * turn,
                    mover,
                    target,
                    turn,
                )
            )
        _, mover, target, turn = min(options)
        m = state.objects[mover]
        grasp = np.asarray(m.position, float) + [0.0, 0.0, 0.027]
        if not holding(state, mover, grasp):
            return False, staged(False, approach(state, grasp, yaw_of(m.quaternion)), 0.0)
        cost = funnel_cost(m.position, target, 0.05, 0.02) + TURN_W * turn
        return True, staged(True, 0.0, 1.0 - cost / (0.8 + TURN_W * math.pi))

    def subtasks(self, goal: dict) -> list[str]:
        """Per pair (the goal's order, as the progress takes them): grasp one shoe, put it beside
        its partner."""
        out = []
        for i, _ in enumerate(goal["pairs"]):
            colour = PAIR_NAMES[i] if i < len(PAIR_NAMES) else f"pair {i + 1}"
            out += [
                f"grasp a {colour} shoe",
                f"put it beside the other {colour} shoe, both pointing the same way, left shoe on the left",
            ]
        return out

    def current_subtask(self, state: SceneState, goal: dict) -> int:
        """2 k for the first unpaired pair k while its mover is not held, 2 k + 1 once it is."""
        done = [self.paired(state, pair) for pair in goal["pairs"]]
        if all(done):
            return 2 * len(done) - 1
        k = done.index(False)
        return 2 * k + int(self._current(state, goal["pairs"][k])[0])

    def scripted_solution(self, world: World, state: SceneState | None = None) -> list:
        """Per pair, carry one shoe beside the other (the side that is free), turned parallel."""
        from pwtf.sim.robot import Waypoint, down_quat

        goal = world.goal
        pz = {n: (np.asarray(pos, float), yaw_of(q)) for n, (pos, q) in poses(world, state).items()}
        sizes = {}
        for pair in goal["pairs"]:
            for n in (pair["left"], pair["right"]):
                sizes[n] = (pair["length"] / 2, pair["width"] / 2)
        others = [o.name for o in world.objects if o.kind == "movable" and o.name not in sizes]
        for n in others:
            sizes[n] = (0.045, 0.045)
        plan = [Waypoint("open")]
        # The hand's position and unwrapped yaw as the plan goes (home yaw at the start).
        cur = {"pos": None, "yaw": home_yaw(world)}
        if state is not None and state.robot is not None:
            cur["pos"] = np.asarray(state.robot.ee_position, float)

        def go(pos, yaw, speed=0.15):
            """Move to ``pos`` turning the hand to ``yaw`` in steps under a radian: a single move
            slerps the short way round, which can run the wrist into its limit."""
            pos = np.asarray(pos, float)
            start = pos if cur["pos"] is None else cur["pos"]
            n = max(1, math.ceil(abs(yaw - cur["yaw"]) / 1.0))
            for k in range(1, n + 1):
                t = k / n
                q = down_quat(cur["yaw"] + t * (yaw - cur["yaw"]))
                plan.append(Waypoint("move", tuple(start + t * (pos - start)), q, speed=speed))
            cur["pos"], cur["yaw"] = pos, yaw

        def free(centre, yaw, name, skip) -> bool:
            x, y = centre[0], centre[1]
            if not (0.3 < x < 0.85 and -0.33 < y < 0.35):
                return False
            rect = (np.asarray(centre[:2]), yaw, sizes[name])
            return all(
                not _overlap(rect, (pz[n][0][:2], pz[n][1], sizes[n]), 0.015) for n in sizes if n not in skip
            )

        def carry(mover, target, yaw_goal):
            (mx, my, mz), myaw = pz[mover]
            g0, g1 = carry_yaws(myaw, yaw_goal, world)
            gz = mz + 0.027
            tx, ty = target[0], target[1]
            go((mx, my, gz + 0.12), g0)
            go((mx, my, gz), g0, speed=0.06)
            plan.append(Waypoint("close", force=30.0, steps=90))
            go((mx, my, gz + 0.12), g0, speed=0.1)
            go((tx, ty, gz + 0.12), g1)
            go((tx, ty, gz + 0.004), g1, speed=0.06)
            plan.append(Waypoint("open", steps=60))
            go((tx, ty, gz + 0.12), g1, speed=0.1)
            pz[mover] = (np.array([tx, ty, mz]), yaw_goal)

        for pair in goal["pairs"]:
            left, right = pair["left"], pair["right"]
            skip = (left, right)
            moves = None
            for keep, mover, sign in ((left, right, -1.0), (right, left, 1.0)):
                kp, ky = pz[keep]
                target = kp + rot_z(ky) @ [0.0, sign * SPACING, 0.0]
                if free(target, ky, mover, skip):
                    moves = [(mover, target, ky)]
                    break
            if moves is None:
                # Neither side is free: move the left shoe to a spot with room for both, pointing
                # away from the robot, then the right one beside it.
                yaw = home_yaw(world)
                lp = pz[left][0]
                spots = [
                    np.array([x, y, lp[2]])
                    for x in np.arange(0.35, 0.85, 0.025)
                    for y in np.arange(-0.3, 0.33, 0.025)
                ]
                spots.sort(key=lambda q: float(np.hypot(*(q[:2] - lp[:2]))))
                for q in spots:
                    r = q + rot_z(yaw) @ [0.0, -SPACING, 0.0]
                    if free(q, yaw, left, (left,)) and free(r, yaw, right, skip):
                        moves = [(left, q, yaw), (right, r, yaw)]
                        break
            for mover, target, yaw_goal in moves or []:
                carry(mover, target, yaw_goal)
        plan.append(Waypoint("wait", steps=60))
        return plan


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _overlap(a, b, margin: float) -> bool:
    """Do two rectangles (centre, yaw, (half length, half width)) overlap, grown by ``margin``?"""

    def axes(yaw):
        return [np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])]

    def corners(r):
        c, yaw, (hl, hw) = r
        u, v = axes(yaw)
        return [
            np.asarray(c) + sx * (hl + margin) * u + sy * (hw + margin) * v
            for sx in (-1, 1)
            for sy in (-1, 1)
        ]

    ca, cb = corners(a), corners(b)
    for ax in axes(a[1]) + axes(b[1]):
        pa, pb = [float(c @ ax) for c in ca], [float(c @ ax) for c in cb]
        if max(pa) < min(pb) or max(pb) < min(pa):
            return False
    return True
