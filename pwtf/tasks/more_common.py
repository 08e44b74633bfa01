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


def bind_frame_heights(goal: dict, start: SceneState, names) -> dict:
    """``goal`` with ``frame_heights``: how far each of ``names``' frames sits above the table at
    the start (for :meth:`pwtf.tasks.base.Task.bind`). The assets' frames are at their bottoms
    (about 1 mm up once settled); a reconstructed twin's at its solid's centre of mass (a cup's
    4 cm up), so an offset the goal gives from the bottom (a cup's mouth, a pot's rim, a basket's
    floor) is taken from the frame's own start height instead."""
    return {**goal, "frame_heights": {n: float(start.objects[n].position[2]) for n in names}}


def frame_height(goal: dict, name: str) -> float:
    """``name``'s frame height above the table at the start (:func:`bind_frame_heights`); 0 for
    an unbound goal (the assets' frames, at their bottoms)."""
    return float(goal.get("frame_heights", {}).get(name, 0.0))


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


REST_GAP = 0.001
"""How far above the table a resting convex mesh's surface settles (pybullet's 1 mm collision
margin on a convex hull), metres."""


def bind_stick(goal: dict, start: SceneState) -> dict:
    """``goal`` with the drum stick's ``head_offset`` and ``grasp_offset`` set to the heights the
    stick shows at the start (for :meth:`pwtf.tasks.base.Task.bind`). Each task's build rests the
    stick on the table by its head and its handle's end (:func:`pwtf.synth.objects_more.rest_stick`),
    so its axis rises from the handle's half height at the end to a head radius at the head's
    centre. The asset's frame runs along that tilted axis; a reconstructed stick's frame is level,
    at its centre of mass, so the asset's offsets put the head 5.7 mm and the grasp point 1.4 mm
    too low there (play_drum_s0's default twin); in the asset itself the correction is a fraction
    of a millimetre."""
    s = start.objects[goal["stick"]]
    R = rot(s.quaternion)
    a, r_b, half = goal["handle_half_height"], goal["head_radius"], goal["length"] / 2
    x_head = goal["head_offset"][0]
    out = dict(goal)
    for key in ("head_offset", "grasp_offset"):
        x = goal[key][0]
        height = REST_GAP + a + (r_b - a) * (x + half) / (x_head + half)
        dz = height - float(point(s.position, s.quaternion, goal[key])[2])
        out[key] = [float(v) for v in np.asarray(goal[key], float) + R.T @ [0.0, 0.0, dz]]
    return out


def head_point(state: SceneState, goal: dict) -> np.ndarray:
    """Centre of the drum stick's head, table frame."""
    s = state.objects[goal["stick"]]
    return point(s.position, s.quaternion, goal["head_offset"])


def strike(
    world: World, state: SceneState | None, head_target, axis_goal: float, clear_z: float, pitch: float = 0.15
) -> list:
    """Pick the stick up by its handle and bring its head down onto ``head_target`` (ends pressing).

    The stick's axis (tail to head) ends pointing along ``axis_goal``, tipped head-down by
    ``pitch`` radians so the head, not the handle, meets the target first; it travels at
    ``clear_z`` (head's bottom clear of everything below).
    """
    import pybullet as p

    from pwtf.sim.robot import Waypoint, down_quat

    goal = world.goal
    pos, quat = poses(world, state)[goal["stick"]]
    R = rot(quat)
    axis_pt = point(pos, quat, goal["grasp_offset"])
    gz = max(float(axis_pt[2]) + 0.001, 0.012)
    grip = np.array([axis_pt[0], axis_pt[1], gz])
    rel = point(pos, quat, goal["head_offset"]) - grip  # grasp point -> head centre
    axis_now = math.atan2(R[1, 0], R[0, 0])
    g0, g1 = carry_yaws(axis_now, axis_goal, world)
    turn = g1 - g0
    c, s = math.cos(turn), math.sin(turn)
    rel_goal = np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1], rel[2]])
    w = [-math.sin(axis_goal), math.cos(axis_goal), 0.0]
    tip = p.getQuaternionFromAxisAngle(w, pitch)
    rel_goal = rot(tip) @ rel_goal
    hand = np.asarray(head_target, float) - rel_goal
    lift = clear_z + goal["head_radius"] - rel_goal[2]
    o1 = p.multiplyTransforms([0, 0, 0], tip, [0, 0, 0], down_quat(g1))[1]
    return [
        Waypoint("open"),
        Waypoint("move", (grip[0], grip[1], gz + 0.10), down_quat(g0)),
        Waypoint("move", tuple(grip), down_quat(g0), speed=0.06),
        Waypoint("close", force=40.0, steps=90),
        Waypoint("move", (grip[0], grip[1], lift), down_quat(g0), speed=0.1),
        Waypoint("move", (hand[0], hand[1], lift), o1, speed=0.15),
        Waypoint("move", (hand[0], hand[1], hand[2] + 0.02), o1, speed=0.08),
        Waypoint("move", tuple(hand), o1, speed=0.03),
        Waypoint("wait", steps=30),
    ]


# ----------------------------------------------------------------------------- staged progress
# Dense, staged progress shared by the grasping tasks: approach (never flat: a distance over the
# whole workspace, not a 30 cm window) -> hold -> the task's own carry/place/press/tilt stage.
# Stages are ordered: any held state scores above every approach state, and every value stays
# below 1 until the task's success criterion holds (the tasks add 1.0 on success).

APPROACH_SCALE = 1.2
"""Metres of funnel cost that map to zero approach score (the table is 1.2 m long)."""
OPEN_WIDTH = 0.07
"""Finger gap (m) above which the gripper counts as open while approaching."""
HOLD_RADIUS = 0.05
"""The grasp point (between the fingertips) within this of the object's grasp point counts as holding."""
APPROACH_W, HOLD_W = 0.25, 0.3
"""Progress of a perfect approach (not yet holding) and of holding with nothing else done."""


def funnel_cost(pos, target, clear: float, radius: float, slope: float = 2.0) -> float:
    """Cost of ``pos`` on the way to ``target`` coming down from above: horizontal distance plus
    the vertical distance to a height that is ``clear`` above the target while far and drops to
    it within ``radius`` (so descending beside the target, or sweeping low into it, costs)."""
    pos, target = np.asarray(pos, float), np.asarray(target, float)
    dxy = float(np.hypot(*(pos[:2] - target[:2])))
    hover = min(clear, slope * max(dxy - radius, 0.0))
    return dxy + abs(float(pos[2]) - (float(target[2]) + hover)) + hover


def hand_axes(state: SceneState) -> tuple[float, float]:
    """(hand yaw as :func:`pwtf.sim.robot.down_quat` defines it, tilt from pointing down, rad)."""
    R = rot(state.robot.ee_quaternion)
    return math.atan2(R[1, 0], R[0, 0]), math.acos(float(np.clip(-R[2, 2], -1.0, 1.0)))


def approach(state: SceneState, grasp_point, axis_yaw: float | None = None, clear: float = 0.1) -> float:
    """Dense score in [0, 1) of the open gripper coming down onto ``grasp_point`` (table frame)
    from above, the fingers closing across ``axis_yaw`` (None: any yaw, e.g. a round cup)."""
    if state.robot is None:
        return 0.0
    yaw, tilt = hand_axes(state)
    yaw_err = 0.0 if axis_yaw is None else abs(math.remainder(yaw - axis_yaw, math.pi))
    ee, g = np.asarray(state.robot.ee_position, float), np.asarray(grasp_point, float)
    dxy = float(np.hypot(*(ee[:2] - g[:2])))
    # Come down only once above the object and turned across it (6 cm per radian of yaw error).
    hover = min(clear, 2.0 * max(dxy + 0.06 * yaw_err - 0.015, 0.0))
    cost = dxy + abs(float(ee[2]) - (float(g[2]) + hover)) + hover + 0.3 * yaw_err + 0.1 * tilt
    if state.robot.gripper_width < OPEN_WIDTH:
        cost += 0.03
    return float(np.clip(1.0 - cost / APPROACH_SCALE, 0.0, 0.999))


def holding(state: SceneState, name: str, grasp_point, max_above: float | None = None) -> bool:
    """``name`` is pinched between both fingers (from opposite sides, :attr:`Contact.pinched`)
    with the fingers partly closed around ``grasp_point``. Contact alone is not enough: a hand, a
    single fingertip, or both fingertips on one flank of the object would count as a grasp and
    move the task to its next stage early. ``max_above``: the grasp point between the fingertips
    at most this far (m) above ``grasp_point`` (a pinch of a low object's top edge is not a hold).
    A state without a robot reading (a hand-made test state) counts the contact alone."""
    r = state.robot
    if not state.touching(name, "robot"):
        return False
    if r is None:
        return True
    x, y = sorted((name, "robot"))
    if not any(c.a == x and c.b == y and c.pinched for c in state.contacts):
        return False
    near = float(np.linalg.norm(np.asarray(r.ee_position) - np.asarray(grasp_point))) < HOLD_RADIUS
    if max_above is not None and float(r.ee_position[2]) - float(grasp_point[2]) > max_above:
        return False
    return bool(near and 0.002 < r.gripper_width < OPEN_WIDTH + 0.006)


def staged(held_now: bool, approach_score: float, task_score: float) -> float:
    """Approach in [0, APPROACH_W); held: HOLD_W + the task's own stage in [0, 1) over the rest."""
    if not held_now:
        return float(APPROACH_W * np.clip(approach_score, 0.0, 0.999))
    return float(np.clip(HOLD_W + (0.95 - HOLD_W) * np.clip(task_score, 0.0, 1.0), 0.0, 0.95))


def stick_grasp(state: SceneState, goal: dict) -> tuple[np.ndarray, float]:
    """(grasp point on the drum stick's handle, its axis yaw) as the scripted strike grasps it."""
    s = state.objects[goal["stick"]]
    g = point(s.position, s.quaternion, goal["grasp_offset"])
    g[2] = max(float(g[2]) + 0.001, 0.012)
    R = rot(s.quaternion)
    return g, math.atan2(R[1, 0], R[0, 0])


HEAD_DOWN_AXIS_Z = -0.1
"""The held stick's axis (tail to head) should point at least this far down (sin of its pitch):
the scripted strike tips it head-down by 0.15 rad, so the hand stays above what the head hits."""


def head_up_cost(state: SceneState, goal: dict) -> float:
    """How far the held stick points less head-down than :data:`HEAD_DOWN_AXIS_Z` (sin of the
    pitch, 0 when head-down enough). A level or head-up stick brings its head down only with the
    hand (and the stick's tail) at the height of what the head should hit, where the fingers
    press the instrument or the table and every move is cut; tipping it head-down keeps them clear."""
    s = state.objects[goal["stick"]]
    return max(0.0, float(rot(s.quaternion)[2, 0]) - HEAD_DOWN_AXIS_Z)
