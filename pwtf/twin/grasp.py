"""Scripted top-down grasps in a loaded twin: can the robot pick an object up at all?

A check of the twin's collision geometry and physics, not of any planner: the hand hovers above
the object, turned so the fingers close across the object's long axis (from its collision
vertices), descends to the object's mid-height, closes, lifts ``lift_m`` and optionally carries
sideways. Used by ``bench/grasp_probe.py`` and the twin tests.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import pybullet as p

from pwtf.sim.actions import ActionConfig, execute
from pwtf.sim.robot import FINGERS, down_quat


@dataclass
class GraspTrial:
    dyaw: float
    """Hand yaw offset from across-the-long-axis, radians."""
    offset: tuple[float, float]
    """Grasp point offset (across, along) the long axis, metres."""
    held_after_lift: bool
    rise_mm: float
    """Object rise after the lift (mm)."""
    lift_cut: str = ""
    """Why the lift action was truncated ('' when it ran to the end)."""
    held_after_carry: bool | None = None
    carry_rise_mm: float | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def world_vertices(client: int, body: int) -> np.ndarray:
    """The body's base-link collision vertices in the world frame."""
    _, verts = p.getMeshData(body, -1, physicsClientId=client)
    v = np.asarray(verts, float).reshape(-1, 3)
    pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
    # Mesh vertices are in the link frame; the base pose is the inertial frame.
    local = p.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
    inv_pos, inv_quat = p.invertTransform(local[0], local[1])
    lpos, lquat = p.multiplyTransforms(pos, quat, inv_pos, inv_quat)
    R = np.array(p.getMatrixFromQuaternion(lquat)).reshape(3, 3)
    return v @ R.T + np.asarray(lpos)


def object_frame(client: int, body: int) -> tuple[np.ndarray, float, float]:
    """(xy centre, long-axis angle in the table plane, z of the middle of its height)."""
    v = world_vertices(client, body)
    xy = v[:, :2]
    c = xy - xy.mean(0)
    w, vec = np.linalg.eigh(c.T @ c)
    axis = vec[:, int(np.argmax(w))]
    ang = math.atan2(axis[1], axis[0])
    R = np.array([[math.cos(ang), math.sin(ang)], [-math.sin(ang), math.cos(ang)]])
    loc = c @ R.T
    centre = xy.mean(0) + R.T @ ((loc.min(0) + loc.max(0)) / 2)
    return centre, ang, float((v[:, 2].min() + v[:, 2].max()) / 2)


def closing_direction(tw) -> np.ndarray:
    """Unit xy vector between the two fingers now."""
    a = np.array(p.getLinkState(tw.robot.body, FINGERS[0], physicsClientId=tw.client)[4])
    b = np.array(p.getLinkState(tw.robot.body, FINGERS[1], physicsClientId=tw.client)[4])
    d = (b - a)[:2]
    return d / max(np.linalg.norm(d), 1e-9)


def hand_yaw_across(tw, axis_angle: float, at) -> float:
    """The ``down_quat`` yaw whose fingers close across ``axis_angle`` (``down_quat(yaw)`` closes
    them perpendicular to (cos yaw, sin yaw)): of ``axis_angle`` and half a turn more, the one
    whose IK solution at ``at`` keeps the arm farthest inside its joint limits (the other may need
    the wrist at its limit, and :func:`execute` then cuts the close or the lift)."""
    robot = tw.robot
    best, best_margin = axis_angle, -np.inf
    for yaw in (axis_angle, axis_angle + math.pi):
        q = robot.ik(at, down_quat(yaw))
        margin = float(np.min(np.minimum(q - robot.lower, robot.upper - q)))
        if margin > best_margin:
            best, best_margin = yaw, margin
    return math.remainder(best, 2 * math.pi)


def grasp_trial(
    tw,
    name: str,
    dyaw: float = 0.0,
    offset: tuple[float, float] = (0.0, 0.0),
    lift_m: float = 0.03,
    carry: bool = True,
    cfg: ActionConfig | None = None,
    grasp_z: float | None = None,
) -> GraspTrial:
    """One scripted grasp from the twin's settled state (restored first)."""
    cfg = cfg or ActionConfig()
    cid = tw.client
    p.restoreState(stateId=tw.state_id, physicsClientId=cid)
    # restoreState keeps the motor targets of the previous trial (closed fingers): open them.
    tw.robot.open_gripper(steps=0)
    body = tw.bodies[name]
    centre, ang, zmid = object_frame(cid, body)
    across = np.array([-math.sin(ang), math.cos(ang)])
    along = np.array([math.cos(ang), math.sin(ang)])
    xy = centre + offset[0] * across + offset[1] * along
    z = max(zmid, 0.018) if grasp_z is None else grasp_z
    yaw = hand_yaw_across(tw, ang, (xy[0], xy[1], z + 0.12)) + dyaw
    tw.robot.move_to((xy[0], xy[1], z + 0.12), down_quat(yaw))
    tw.robot.move_to((xy[0], xy[1], z), speed=0.06)
    z0 = p.getBasePositionAndOrientation(body, physicsClientId=cid)[0][2]
    execute(tw, None, [0, 0, 0, 0, 0, 0, 1], cfg)
    r = execute(tw, None, [0, 0, lift_m, 0, 0, 0, 1], cfg)
    z1 = p.getBasePositionAndOrientation(body, physicsClientId=cid)[0][2]
    held = r.grasped == name and (z1 - z0) > 0.5 * lift_m
    t = GraspTrial(
        float(dyaw), (float(offset[0]), float(offset[1])), bool(held), round((z1 - z0) * 1000, 1), r.reason
    )
    if carry:
        execute(tw, None, [0.06, 0.04, 0.03, 0, 0, 0.15, 1], cfg)
        r = execute(tw, None, [0, 0, 0, 0, 0, 0, 1], cfg)
        z2 = p.getBasePositionAndOrientation(body, physicsClientId=cid)[0][2]
        t.held_after_carry = bool(r.grasped == name and (z2 - z0) > lift_m + 0.5 * 0.03)
        t.carry_rise_mm = round((z2 - z0) * 1000, 1)
    return t


DEFAULT_YAWS = (0.0, 0.3, -0.3)
DEFAULT_OFFSETS = ((0.0, 0.0), (0.005, 0.0), (0.0, 0.02), (-0.005, -0.01))


def probe(tw, name: str, yaws=DEFAULT_YAWS, offsets=DEFAULT_OFFSETS, **kw) -> list[GraspTrial]:
    """:func:`grasp_trial` over every (yaw offset, xy offset)."""
    return [grasp_trial(tw, name, dy, off, **kw) for dy in yaws for off in offsets]
