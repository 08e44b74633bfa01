"""Pair up shoes: "Pair up the shoes".

Two pairs of shoes, a colour per pair; each shoe is a left or a right (mirror-image soles).
Success: in each pair the two shoes stand upright, point the same way (within
:data:`YAW_TOL`) and stand side by side with the left shoe on the left: the right shoe's centre
:data:`SIDE` metres to the left shoe's right, give or take, and level with it (within
:data:`LEVEL_TOL` along the shoes), both put down (neither touching the robot). Anti-parallel,
swapped, mixed or still-held pairs fail.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pwtf.io import StageError
from pwtf.schemas import World
from pwtf.synth import objects_more as O
from pwtf.synth import world as W
from pwtf.tasks import register_task
from pwtf.tasks.base import Layout, Task
from pwtf.tasks.more_common import carry_yaws, home_yaw, poses, rot, yaw_of
from pwtf.tasks.state import ObjectState, SceneState

YAW_TOL = math.radians(20.0)
SIDE = (0.06, 0.15)
"""Allowed distance of the right shoe's centre to the right of the left one, metres."""
SPACING = 0.10
"""Where the scripted solution puts a shoe beside its partner."""
LEVEL_TOL = 0.04
UPRIGHT_TOL = math.radians(20.0)
REGION = (0.34, 0.9, -0.28, 0.3)
HEADING_SPREAD = math.radians(45.0)
"""Each shoe starts heading within this (rad) of its layout's common heading (itself uniform
over the circle): the paper's scenes are shoes a person dropped roughly facing one way. Headings
uniform over the circle needed 17-22 steps of turning alone at the action bound
(:data:`TURN_STEP`) on 4 of 5 layouts, beyond the 30-step budget once the two approaches (6-13
steps each) are added. At 45 degrees a pair differs by at most 90, so the worst layout turns its
two movers 2 x (90 - 20) degrees beyond :data:`YAW_TOL`, 2.44 rad or 12.2 steps at the bound,
and most of that overlaps the carries' moves (separate action dimensions)."""
LAYOUT_TRIES = 100
"""Placements :meth:`PairShoes.build` draws at most for a layout with no pair already paired."""
BOTTLENECK_W = 1.0
"""Weight of the slowest of move across, move up/down and turn in :func:`_steps` (their sum 0.5)."""
TILT_W = 0.1
"""Metres of cost per radian of hand tilt (a tilted hand tips the shoe and turns less)."""
APPROACH_YAW_SLACK = 0.2
"""Hand yaw error (rad) the approach leaves: the fingers open 8 cm across a sole about 4 cm wide
close on it well beyond that, and each radian not turned is 5 steps of the budget saved."""
HOVER = 0.04
"""Height (m) above the grasp point the open hand travels at (fingertips 2 cm over the shoes'
tops): a short last descent, so few sampled descents overshoot into the table."""
CARRY_HOVER = 0.05
"""Height (m) the carried shoe travels at (its sole over the other shoes' tops); it comes down
onto its spot only once turned within :data:`CARRY_TURN_GATE` (a shoe put down across its
partner's side knocked the partner away in the suite)."""
CARRY_TURN_GATE = 0.5
LOW_W = 2.0
"""Extra metres of cost per metre the open hand (the carried shoe) is below its travel height
while away from the shoe (its spot): it rose last and swept a placed shoe off its spot, and a
shoe carried low pushed its partner away, in the suite."""
WRIST_LIMIT = 2.8973 - 0.25
"""|panda_joint7| the plan keeps to (the joint's limit less a margin; the arm's other joints
turn the hand a little too). The hand's yaw turns by about minus the wrist joint's turn."""
MIN_REACH = 0.29
"""Horizontal distance (m) from the robot base the scripted solution keeps a shoe's spot beyond:
pointing down at table height the Franka's elbow (panda_joint4) folds to its limit and IK misses
at 0.23-0.26 m (a straight sweep in toward the base, every direction and hand yaw tried); a spot
0.263 m away missed its descent by 22 mm."""
SET_DOWN_W = 0.97
"""Progress of a pair whose mover lies in its place, let go of, while the hand still touches it:
above the best carry (0.95), so that opening the hand at the spot scores above holding on
(before, a shoe held in its place scored 0.95 and opening there fell to the approach stage
unless the hand came clear in the same step: in the suite the carried shoe of the last pair sat
within the tolerances for up to 6 steps and was never let go)."""
SET_DOWN_MARGIN = (0.01, 0.01, math.radians(5.0))
"""How far inside the success tolerances (side, along, heading: m, m, rad) a let-go shoe must lie
for :data:`SET_DOWN_W`: let go at their edge (side 0.061 m against 0.06) it counted in the twin
and not in the ground-truth world."""
GRIP_HEIGHT = 0.027
"""Height (m) over the sole the fingers close at: mid-upper (the shoe is 4.5 cm tall)."""
ASSET_FRAME_REST = 0.001
"""Height (m) of a shoe asset's frame (at its sole) over the table once settled."""
REST_TOL = 0.01
"""Height difference (m) between the pair's shoes under which both rest on the table."""
TURN_STEP, MOVE_STEP = 0.2, 0.1
"""An action's bounds (rad, m), to count a plan's steps (see :data:`pwtf.sim.actions.ACTION_SCALE`)."""


def _steps(across: float, vertical: float, turn: float) -> float:
    """Cost in steps of a horizontal move (m), a vertical one (m) and a turn (rad) still to do,
    at the action's bounds (they go on at once, in separate action dimensions): the slowest of
    the three (:data:`BOTTLENECK_W`) plus half their sum. The oracle's CEM picks the best of each
    group of sampled actions, which shifts the sampling mean about as far in total whichever
    dimensions the cost weighs; weighing the bottleneck most spends that on what limits the step
    count (a fixed 0.3 m/rad turned a carried shoe 0.06-0.1 rad a step; 1.5 m/rad turned it 0.16
    but moved it 3 cm a step, 0.5 m/rad 0.1 rad and 7 cm)."""
    a, v, t = across / MOVE_STEP, vertical / MOVE_STEP, turn / TURN_STEP
    return BOTTLENECK_W * max(a, v, t) + 0.5 * (a + v + t)


APPROACH_NORM = _steps(1.2, 1.0, math.pi)
"""Approach cost that maps to zero (above any cost on the table: the approach is never flat)."""
CARRY_NORM = _steps(0.8, 0.4, 2 * math.pi)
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


def _in_place(state: SceneState, pair: dict, margin=(0.0, 0.0, 0.0)) -> bool:
    """The pair's shoes upright, parallel and side by side: the success tolerances, each shrunk
    by ``margin`` (side, along, heading), whoever touches the shoes."""
    side, along, dyaw = _relative(state, pair["left"], pair["right"])
    m_side, m_along, m_yaw = margin
    return bool(
        _upright(state, pair["left"])
        and _upright(state, pair["right"])
        and abs(dyaw) < YAW_TOL - m_yaw
        and SIDE[0] + m_side < side < SIDE[1] - m_side
        and abs(along) < LEVEL_TOL - m_along
    )


def _resting(state: SceneState, pair: dict) -> bool:
    """Both shoes of the pair at one height (within :data:`REST_TOL`): neither is still lifted."""
    za, zb = (float(state.objects[pair[side]].position[2]) for side in ("left", "right"))
    return abs(za - zb) < REST_TOL


def _hand(state: SceneState) -> tuple[float, float, float | None]:
    """(hand yaw, hand tilt, wrist joint angle or None without a reading)."""
    from pwtf.tasks.more_common import hand_axes

    if state.robot is None:
        return 0.0, 0.0, None
    yaw, tilt = hand_axes(state)
    joints = state.robot.joints
    return yaw, tilt, (float(joints[6]) if len(joints) >= 7 else None)


def _grasp_point(state: SceneState, goal: dict, name: str) -> np.ndarray:
    """Where the fingers close on shoe ``name``: :data:`GRIP_HEIGHT` over its frame where that sits
    as an asset's (at the sole, :data:`ASSET_FRAME_REST` up once settled), read from the frame's
    own start height in a bound goal (:func:`pwtf.tasks.more_common.bind_frame_heights`)."""
    rest = goal.get("frame_heights", {}).get(name)
    lift = GRIP_HEIGHT if rest is None else GRIP_HEIGHT + ASSET_FRAME_REST - rest
    return np.asarray(state.objects[name].position, float) + [0.0, 0.0, lift]


def _turns(turn: float) -> tuple[float, float]:
    """The short and the long way round for a turn of ``turn`` (rad)."""
    t = math.remainder(turn, 2 * math.pi)
    return t, t - math.copysign(2 * math.pi, t if t != 0 else 1.0)


def _wrist_over(q: float | None) -> float:
    """How far (rad) a wrist angle is beyond :data:`WRIST_LIMIT` (0 inside; 0 without a reading)."""
    return 0.0 if q is None else max(0.0, abs(q) - WRIST_LIMIT)


@dataclass
class _Plan:
    """How the current pair gets done: carry ``mover`` to ``target`` beside ``keep``."""

    mover: str
    keep: str
    target: np.ndarray
    held: bool
    turn: float
    """Signed hand (and shoe) turn still to do once held (rad), the way the wrist can go."""
    grasp_turn: float
    """Hand turn to the planned grasp yaw (0 once held)."""


def _sizes(goal: dict) -> dict[str, tuple[float, float]]:
    out = {}
    for pair in goal["pairs"]:
        for n in (pair["left"], pair["right"]):
            out[n] = (pair["length"] / 2, pair["width"] / 2)
    return out


def _target(state: SceneState, keep: str, sign: float) -> np.ndarray:
    """The mover's spot beside ``keep``: ``sign`` +1 on its left (a left shoe's place beside its
    right shoe), -1 on its right (a right shoe's place beside its left shoe)."""
    k = state.objects[keep]
    return np.asarray(k.position, float) + rot(k.quaternion) @ [0.0, sign * SPACING, 0.0]


def _blocked(state: SceneState, goal: dict, spot: np.ndarray, yaw: float, mover: str, skip) -> bool:
    """Is ``spot`` off the table's working area or on another shoe or distractor?"""
    x, y = float(spot[0]), float(spot[1])
    if not (REGION[0] - 0.04 < x < REGION[1] + 0.04 and REGION[2] - 0.04 < y < REGION[3] + 0.04):
        return True
    sizes = _sizes(goal)
    rect = (spot[:2], yaw, sizes[mover])
    for n, o in state.objects.items():
        if n in skip or not (n in sizes or n.startswith("distractor")):
            continue
        other = (np.asarray(o.position[:2], float), yaw_of(o.quaternion), sizes.get(n, (0.045, 0.045)))
        if _overlap(rect, other, 0.01):
            return True
    return False


def _plan(state: SceneState, goal: dict, k: int) -> _Plan:
    """The mover of pair ``k``, its spot and the turns: a held shoe of the pair is the mover;
    otherwise, of the two shoes, two grasp yaws (across the shoe, either way round) and two ways
    to turn it, the plan with the fewest steps (hand turns at :data:`TURN_STEP` a step, moves at
    :data:`MOVE_STEP`), the wrist within :data:`WRIST_LIMIT` and the spot free. It depends on the
    hand only through its yaw and wrist angle, and coming nearer a plan makes it cheaper, so it
    stays the same as the hand carries it out."""
    from pwtf.tasks.more_common import holding

    pair = goal["pairs"][k]
    yaw, _, q7 = _hand(state)
    ee = np.asarray(state.robot.ee_position, float) if state.robot is not None else None
    movers = ((pair["left"], pair["right"], -1.0), (pair["right"], pair["left"], 1.0))
    for keep, mover, sign in movers:
        if holding(state, mover, _grasp_point(state, goal, mover)):
            turn = yaw_of(state.objects[keep].quaternion) - yaw_of(state.objects[mover].quaternion)
            ways = sorted(_turns(turn), key=lambda t: (_wrist_over(None if q7 is None else q7 - t), abs(t)))
            return _Plan(mover, keep, _target(state, keep, sign), True, ways[0], 0.0)
    best = None
    for keep, mover, sign in movers:
        m = state.objects[mover]
        target = _target(state, keep, sign)
        axis = yaw_of(m.quaternion)
        turn = yaw_of(state.objects[keep].quaternion) - axis
        move = float(np.hypot(*(np.asarray(m.position[:2]) - target[:2])))
        reach = 0.0 if ee is None else float(np.linalg.norm(ee - _grasp_point(state, goal, mover)))
        blocked = _blocked(state, goal, target, yaw_of(state.objects[keep].quaternion), mover, (mover, keep))
        for grasp_yaw in (axis, axis + math.pi):
            g = math.remainder(grasp_yaw - yaw, 2 * math.pi)
            qg = None if q7 is None else q7 - g
            for t in _turns(turn):
                qf = None if qg is None else qg - t
                steps = max(max(abs(g) - APPROACH_YAW_SLACK, 0.0) / TURN_STEP, reach / MOVE_STEP) + max(
                    max(abs(t) - YAW_TOL, 0.0) / TURN_STEP, move / MOVE_STEP
                )
                steps += 20.0 * (_wrist_over(qg) + _wrist_over(qf)) + 5.0 * blocked
                option = (steps, mover, keep, target, t, g)
                if best is None or option[0] < best[0]:
                    best = option
    _, mover, keep, target, t, g = best
    return _Plan(mover, keep, target, False, t, g)


def _carry_cost(pos, target, turn: float, tilt: float) -> float:
    """Cost (:func:`_steps`) of the carried shoe on its way to ``target`` (as
    :func:`pwtf.tasks.more_common.funnel_cost`), held up at :data:`CARRY_HOVER` until it is near
    its spot and turned within :data:`CARRY_TURN_GATE`, with ``turn`` still to go."""
    pos, target = np.asarray(pos, float), np.asarray(target, float)
    dxy = float(np.hypot(*(pos[:2] - target[:2])))
    hover = min(CARRY_HOVER, 2.0 * max(dxy + 0.06 * max(abs(turn) - CARRY_TURN_GATE, 0.0) - 0.02, 0.0))
    dz = float(pos[2]) - (float(target[2]) + hover)
    vertical = abs(dz) + hover + TILT_W * tilt
    if dxy > 0.05:
        vertical += LOW_W * max(-dz, 0.0)
    return _steps(dxy, vertical, abs(turn))


def _approach_cost(state: SceneState, grasp, grasp_turn: float, tilt: float) -> float:
    """Cost (:func:`_steps`) of the open gripper coming down onto ``grasp`` from above, turned by
    ``grasp_turn`` still to go: it comes down only once above the shoe and turned across it."""
    from pwtf.tasks.more_common import OPEN_WIDTH

    if state.robot is None:
        return APPROACH_NORM
    ee, g = np.asarray(state.robot.ee_position, float), np.asarray(grasp, float)
    dxy = float(np.hypot(*(ee[:2] - g[:2])))
    yaw_err = max(abs(grasp_turn) - APPROACH_YAW_SLACK, 0.0)
    hover = min(HOVER, 2.0 * max(dxy + 0.06 * yaw_err - 0.015, 0.0))
    dz = float(ee[2]) - (float(g[2]) + hover)
    vertical = abs(dz) + hover + TILT_W * tilt
    if dxy > 0.05:
        vertical += LOW_W * max(-dz, 0.0)
    if state.robot.gripper_width < OPEN_WIDTH:
        vertical += 0.03
    return _steps(dxy, vertical, yaw_err)


@register_task
class PairShoes(Task):
    name = "pair_shoes"
    instruction = "Pair up the shoes"
    step_budget_scale = 1.5
    """Two pairs, two grasp-and-carry moves, each as long as a whole one-move task: at the action's
    bounds (0.1 m, 0.2 rad a step) the default pair_shoes_s0 ground-truth twin needed 7 steps to
    turn the open hand across the first shoe, 6-7 to carry it, 8-9 to reach the second: it won 1
    of 6 seeds in 30 steps, and 4 of its 5 failures ended at progress 0.93-0.96, one short carry
    from success (issue 8)."""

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
        heading = float(rng.uniform(-math.pi, math.pi))
        for s in shoes:
            s.yaw_range = (heading - HEADING_SPREAD, heading + HEADING_SPREAD)
        for _ in range(LAYOUT_TRIES):
            W.place(rng, shoes + extra, region=REGION, keep_out=keep_out, margin=0.01)
            start = SceneState(
                {
                    s.obj.name: ObjectState(list(s.obj.pose.position), list(s.obj.pose.quaternion))
                    for s in shoes
                }
            )
            # With the headings close, a pair can land side by side: the task must not start solved.
            if not any(self.paired(start, pair) for pair in pairs):
                break
        else:
            raise StageError(
                "scan",
                f"pair_shoes: every one of {LAYOUT_TRIES} placements started with a pair already paired",
                None,
                "use fewer distractors, or a larger pair_shoes.REGION",
            )
        goal = {"type": "pair_up", "pairs": pairs}
        return Layout([s.obj for s in shoes] + [d.obj for d in extra], [], goal)

    def bind(self, goal: dict, start: SceneState) -> dict:
        """The shoes' frame heights at the start: the grasp point is given from the sole (see
        :func:`pwtf.tasks.more_common.bind_frame_heights`). A reconstructed shoe's frame sits at its
        centre of mass, 22 mm up on pair_shoes_s2's default twin: read from there the grasp point
        sat at 49 mm, over the 45 mm upper's top edge, where the fingers' pinch held in the twin and
        slipped off in the world (full 0/8 in the default table, gt_twin 10/10)."""
        from pwtf.tasks.more_common import bind_frame_heights

        names = [pair[side] for pair in goal["pairs"] for side in ("left", "right")]
        return bind_frame_heights(goal, start, names)

    @staticmethod
    def paired(state: SceneState, pair: dict) -> bool:
        # Paired means put down: a shoe still in the hand (the suite's twins "paired" a shoe held
        # 5-6 cm over the table, which the ground-truth world then set down outside the tolerances).
        if state.touching(pair["left"], "robot") or state.touching(pair["right"], "robot"):
            return False
        return _in_place(state, pair)

    def success(self, state: SceneState, goal: dict) -> bool:
        return all(self.paired(state, pair) for pair in goal["pairs"])

    def progress(self, state: SceneState, goal: dict) -> float:
        """Dense and staged, pair by pair in the goal's order: each finished pair counts 1; for the
        first unfinished one, :func:`_plan` picks the mover (the shoe whose grasp and turn cost the
        fewest steps, the wrist staying inside its range); the open gripper comes down onto it
        turned to the planned grasp yaw (a funnel over the whole table), holds it and carries it to
        its spot beside its partner (parallel, :data:`SPACING` to the correct side), turning it on
        the way; let go of in its place (inside the tolerances by :data:`SET_DOWN_MARGIN`, both
        shoes resting) it counts :data:`SET_DOWN_W` until the hand comes clear. Mean over pairs,
        below 1 until success. See :func:`pwtf.tasks.more_common.staged`."""
        if self.success(state, goal):
            return 1.0
        pairs = goal["pairs"]
        done = [self.paired(state, pair) for pair in pairs]
        k = done.index(False)
        _, current = self._current(state, goal, k)
        score = (sum(done) + current) / len(pairs)
        # Below 1 until success (a pair let go of in its place scores more than one held there).
        return float(np.clip(score, 0.0, 0.99))

    @staticmethod
    def _current(state: SceneState, goal: dict, k: int) -> tuple[bool, float]:
        """(the put-down subtask is current: the mover is held or let go of in its place, the
        staged progress of pair ``k``); see :meth:`progress`."""
        from pwtf.tasks.more_common import staged

        plan = _plan(state, goal, k)
        m = state.objects[plan.mover]
        _, tilt, _ = _hand(state)
        pair = goal["pairs"][k]
        if not plan.held and _resting(state, pair) and _in_place(state, pair, SET_DOWN_MARGIN):
            return True, SET_DOWN_W  # let go of in its place: only the hand is left to come clear
        if not plan.held:
            cost = _approach_cost(state, _grasp_point(state, goal, plan.mover), plan.grasp_turn, tilt)
            return False, staged(False, 1.0 - cost / APPROACH_NORM, 0.0)
        cost = _carry_cost(m.position, plan.target, plan.turn, tilt)
        return True, staged(True, 0.0, 1.0 - cost / CARRY_NORM)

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
        """2 k for the first unpaired pair k while its mover is not held, 2 k + 1 once it is (and
        once it is let go of in its place)."""
        done = [self.paired(state, pair) for pair in goal["pairs"]]
        if all(done):
            return 2 * len(done) - 1
        k = done.index(False)
        return 2 * k + int(self._current(state, goal, k)[0])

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

        base = np.asarray(world.robot.base_pose.position[:2], float)

        def free(centre, yaw, name, skip) -> bool:
            x, y = centre[0], centre[1]
            if not (0.3 < x < 0.85 and -0.33 < y < 0.35):
                return False
            if float(np.hypot(*(np.asarray(centre[:2], float) - base))) < MIN_REACH:
                return False  # too near the base: the arm cannot fold to put the shoe down there
            rect = (np.asarray(centre[:2]), yaw, sizes[name])
            return all(
                not _overlap(rect, (pz[n][0][:2], pz[n][1], sizes[n]), 0.015) for n in sizes if n not in skip
            )

        def carry(mover, target, yaw_goal):
            (mx, my, mz), myaw = pz[mover]
            g0, g1 = carry_yaws(myaw, yaw_goal, world)
            gz = mz + GRIP_HEIGHT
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
