"""A typed snapshot of a simulated scene: what success criteria and progress functions may read.

Criteria see only a :class:`SceneState` and the task's goal, never the simulator, so the same
functions judge the ground-truth world and a reconstructed twin.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import pybullet as p

from pwtf.sim.robot import FINGERS, pinched


@dataclass
class ObjectState:
    position: list[float]
    """URDF base frame origin, table frame, metres (not the centre of mass)."""
    quaternion: list[float]
    """x, y, z, w."""


@dataclass
class Contact:
    a: str
    b: str
    """Names of the two bodies, sorted; the Franka is 'robot'."""
    force: float
    """Summed normal force over the pair's contact points, newtons."""
    penetration: float
    """Deepest penetration among the pair's points, metres (0 when only touching)."""
    fingers: int = 0
    """For a pair with the robot: how many of its two finger links touch the other body (a push
    with the hand or one fingertip gives 0 or 1)."""
    pinched: bool = False
    """For a pair with the robot: both finger links press on the body from opposite sides
    (:func:`pwtf.sim.robot.pinched`), i.e. it is between the pads. Both fingertips on one flank
    touch it with two links but are not a grasp."""


@dataclass
class RobotState:
    ee_position: list[float]
    """panda_grasptarget origin (between the fingertips), table frame."""
    ee_quaternion: list[float]
    gripper_width: float
    """Distance between the fingers, metres."""
    joints: list[float] = field(default_factory=list)
    """The seven arm joint positions, radians."""


@dataclass
class SceneState:
    objects: dict[str, ObjectState]
    joints: dict[str, float] = field(default_factory=dict)
    """'object/joint' -> position (m or rad)."""
    contacts: list[Contact] = field(default_factory=list)
    robot: RobotState | None = None

    def touching(self, a: str, b: str, min_force: float = 0.0) -> bool:
        x, y = sorted((a, b))
        return any(c.a == x and c.b == y and c.force >= min_force for c in self.contacts)

    def to_dict(self) -> dict:
        return asdict(self)


def base_pose(client: int, body: int) -> tuple[np.ndarray, np.ndarray]:
    """URDF base frame pose: pybullet reports the centre-of-mass frame, so undo the inertial offset."""
    pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
    local = p.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
    inv_pos, inv_quat = p.invertTransform(local[0], local[1])
    pos, quat = p.multiplyTransforms(pos, quat, inv_pos, inv_quat)
    return np.asarray(pos), np.asarray(quat)


def capture(lw) -> SceneState:
    """Snapshot a :class:`pwtf.synth.world.LoadedWorld` (or anything with the same fields)."""
    cid = lw.client
    objects = {}
    for name, body in lw.bodies.items():
        pos, quat = base_pose(cid, body)
        objects[name] = ObjectState(pos.tolist(), quat.tolist())
    joints = {key: float(p.getJointState(b, j, physicsClientId=cid)[0]) for key, (b, j) in lw.joints.items()}
    names = lw.names()
    robot_body = lw.robot.body if lw.robot is not None else None
    pairs: dict[tuple[str, str], Contact] = {}
    finger_normals: dict[tuple[str, str], dict[int, np.ndarray]] = {}
    for c in p.getContactPoints(physicsClientId=cid):
        na, nb = names.get(c[1]), names.get(c[2])
        if na is None or nb is None or na == nb:
            continue
        a, b = sorted((na, nb))
        ct = pairs.setdefault((a, b), Contact(a, b, 0.0, 0.0))
        ct.force += float(c[9])
        ct.penetration = max(ct.penetration, float(-c[8]))
        robot_link = c[3] if c[1] == robot_body else c[4] if c[2] == robot_body else None
        if robot_link in FINGERS:
            # contactNormalOnB points from B towards A: make it point from the body to the finger.
            n = np.asarray(c[7]) if c[1] == robot_body else -np.asarray(c[7])
            acc = finger_normals.setdefault((a, b), {}).setdefault(robot_link, np.zeros(3))
            acc += max(float(c[9]), 1e-6) * n
    for key, normals in finger_normals.items():
        pairs[key].fingers = len(normals)
        pairs[key].pinched = pinched(normals)
    robot = lw.robot.state() if lw.robot is not None else None
    return SceneState(objects=objects, joints=joints, contacts=list(pairs.values()), robot=robot)
