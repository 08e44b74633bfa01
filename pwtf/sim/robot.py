"""A Franka Panda controller for pybullet: IK moves, gripper commands, grasp detection.

Every motion is simulated: Cartesian straight lines are cut into short segments, each segment's
IK solution (inside the joint limits) becomes a position-control target, and the simulation steps
until the arm gets there. Nothing is teleported, so contacts along the way act on the scene.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pybullet as p
import pybullet_data

from pwtf.schemas import RobotSpec

ARM = list(range(7))
FINGERS = (9, 10)
EE_LINK = 11
"""panda_grasptarget: between the fingertips."""
HOME = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
FINGER_OPEN = 0.04
TIP_DEPTH = 0.0081
"""How far the fingertips reach below panda_grasptarget, pointing down (measured on a plane)."""
DOWN = p.getQuaternionFromEuler([math.pi, 0.0, 0.0])
"""Gripper pointing straight down (the hand's z axis along -z)."""


def down_quat(yaw: float) -> list[float]:
    """Pointing down, the fingers closing along world (cos yaw, sin yaw) rotated by 90 degrees."""
    return list(p.getQuaternionFromEuler([math.pi, 0.0, yaw]))


PINCH_COS = -0.3
"""Both fingers' contact normals on a body must point this much against each other (cosine of the
angle between them): an object between the pads gives about -1, both fingertips on one flank of it
about +0.9 (measured on the reconstructed cucumber, where the planner closed that way and the lift
lost it)."""


def pinched(normals: dict[int, np.ndarray]) -> bool:
    """Whether finger link -> contact normal (from the body towards the finger) describes the body
    held between both fingers: both links touch it, from opposite sides."""
    if len(normals) < 2:
        return False
    a, b = (np.asarray(normals[f], float) for f in FINGERS)
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na < 1e-12 or nb < 1e-12:
        return False
    return float(np.dot(a, b)) / (na * nb) <= PINCH_COS


def _disconnect(cid: int) -> None:
    if p.isConnected(cid):
        p.disconnect(cid)


def _quat_angle(a, b) -> float:
    return 2 * math.acos(min(1.0, abs(float(np.dot(a, b)))))


@dataclass
class Waypoint:
    """One scripted command."""

    kind: Literal["move", "open", "close", "wait"]
    position: tuple[float, float, float] | None = None
    """Target of the grasp point (between the fingertips), table frame, for 'move'."""
    orientation: tuple[float, float, float, float] | None = None
    """Target quaternion (x, y, z, w); None keeps the current one."""
    force: float = 40.0
    """Finger force for 'close', newtons."""
    speed: float = 0.15
    """Cartesian speed for 'move', m/s."""
    steps: int = 60
    """Simulation steps for 'open', 'close' and 'wait'."""


class Franka:
    """The Panda from pybullet_data at a fixed base pose, position-controlled."""

    def __init__(self, client: int, spec: RobotSpec | None = None, step: Callable[[int], None] | None = None):
        spec = spec or RobotSpec()
        self.client = client
        urdf = spec.urdf if Path(spec.urdf).is_file() else str(Path(pybullet_data.getDataPath()) / spec.urdf)
        self.body = p.loadURDF(
            urdf,
            spec.base_pose.position,
            spec.base_pose.quaternion,
            useFixedBase=True,
            flags=p.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT,
            physicsClientId=client,
        )
        self._step = step or (lambda n: [p.stepSimulation(physicsClientId=client) for _ in range(n)])
        info = [p.getJointInfo(self.body, j, physicsClientId=client) for j in ARM]
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])
        self.max_force = np.array([i[10] for i in info])
        for f in FINGERS:
            # High-friction pads, as real Franka fingertips have (and the paper's twin uses).
            p.changeDynamics(self.body, f, lateralFriction=2.0, spinningFriction=0.01, physicsClientId=client)
        # A copy of the arm in its own client: IK iterates there (set joints, solve, check FK)
        # without disturbing the simulated scene.
        self._ik_client = p.connect(p.DIRECT)
        self._ik_body = p.loadURDF(
            urdf,
            spec.base_pose.position,
            spec.base_pose.quaternion,
            useFixedBase=True,
            physicsClientId=self._ik_client,
        )
        # Runs once: at close() or when garbage collected, never again after the id is reused.
        self._finalizer = weakref.finalize(self, _disconnect, self._ik_client)
        self.finger_target = FINGER_OPEN
        self.finger_force = 20.0
        self.reset_home()

    # ------------------------------------------------------------------ state

    def arm_q(self) -> np.ndarray:
        return np.array([s[0] for s in p.getJointStates(self.body, ARM, physicsClientId=self.client)])

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        s = p.getLinkState(self.body, EE_LINK, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(s[4]), np.array(s[5])

    def gripper_width(self) -> float:
        return float(sum(p.getJointState(self.body, f, physicsClientId=self.client)[0] for f in FINGERS))

    def state(self):
        from pwtf.tasks.state import RobotState

        pos, quat = self.ee_pose()
        return RobotState(pos.tolist(), quat.tolist(), self.gripper_width(), self.arm_q().tolist())

    def reset_home(self) -> None:
        """Only for setting up a world: puts the arm at home without simulating."""
        for j, q in zip(ARM, HOME):
            p.resetJointState(self.body, j, q, physicsClientId=self.client)
        for f in FINGERS:
            p.resetJointState(self.body, f, FINGER_OPEN, physicsClientId=self.client)
        self._hold(np.array(HOME))
        self._fingers(FINGER_OPEN, 20.0)

    # ------------------------------------------------------------------ low level

    def _hold(self, q: np.ndarray) -> None:
        p.setJointMotorControlArray(
            self.body,
            ARM,
            p.POSITION_CONTROL,
            targetPositions=q.tolist(),
            forces=self.max_force.tolist(),
            positionGains=[0.1] * 7,
            physicsClientId=self.client,
        )

    def _fingers(self, target: float, force: float) -> None:
        self.finger_target, self.finger_force = target, force
        for f in FINGERS:
            p.setJointMotorControl2(
                self.body,
                f,
                p.POSITION_CONTROL,
                targetPosition=target,
                force=force,
                physicsClientId=self.client,
            )

    def ik(self, position, orientation, q_start=None, tol: float = 5e-4, iterations: int = 30) -> np.ndarray:
        """Joint targets for a grasp-point pose, inside the joint limits.

        pybullet's IK takes one damped step per call from the body's joint state; iterating on a
        private copy of the arm converges to sub-millimetre error.
        """
        cid, body = self._ik_client, self._ik_body
        q = np.array(self.arm_q() if q_start is None else q_start, float)
        lower = list(self.lower) + [0.0, 0.0]
        upper = list(self.upper) + [FINGER_OPEN, FINGER_OPEN]
        ranges = [u - lo for u, lo in zip(upper, lower)]
        target = np.asarray(position, float)
        best, best_err = q, np.inf
        for _ in range(iterations):
            for j in ARM:
                p.resetJointState(body, j, q[j], physicsClientId=cid)
            sol = p.calculateInverseKinematics(
                body,
                EE_LINK,
                list(position),
                list(orientation),
                lowerLimits=lower,
                upperLimits=upper,
                jointRanges=ranges,
                restPoses=list(q) + [FINGER_OPEN] * 2,
                maxNumIterations=20,
                residualThreshold=1e-6,
                physicsClientId=cid,
            )
            q = np.clip(np.array(sol[:7]), self.lower + 1e-3, self.upper - 1e-3)
            for j in ARM:
                p.resetJointState(body, j, q[j], physicsClientId=cid)
            s = p.getLinkState(body, EE_LINK, computeForwardKinematics=True, physicsClientId=cid)
            err = np.linalg.norm(np.array(s[4]) - target) + 0.05 * _quat_angle(s[5], orientation)
            if err < best_err:
                best, best_err = q, err
            if err < tol:
                break
        return best

    def close(self) -> None:
        """Disconnect the private IK client (also done when the Franka is garbage collected)."""
        self._finalizer()

    # ------------------------------------------------------------------ commands

    def move_to(self, position, orientation=None, speed: float = 0.15, settle_steps: int = 60) -> float:
        """Straight-line move of the grasp point; returns the final position error in metres."""
        start_pos, start_quat = self.ee_pose()
        target = np.asarray(position, float)
        quat = np.asarray(orientation if orientation is not None else start_quat, float)
        dist = float(np.linalg.norm(target - start_pos))
        angle = 2 * math.acos(min(1.0, abs(float(np.dot(start_quat, quat)))))
        n = max(1, int(math.ceil(max(dist / 0.01, angle / 0.05))))
        # Steps per segment from the linear speed, or 1 rad/s for wrist turns, whichever is slower.
        seconds = max(dist / max(speed, 1e-3), angle / 1.0) / n
        steps = max(2, int(round(seconds * 240)))
        q_prev = self.arm_q()
        for k in range(1, n + 1):
            t = k / n
            pos = start_pos + t * (target - start_pos)
            q_goal = self.ik(pos, p.getQuaternionSlerp(start_quat, quat, t), q_start=q_prev)
            # Interpolate joint targets inside a segment: smooth, bounded joint speeds.
            for s in range(1, steps + 1):
                self._hold(q_prev + (q_goal - q_prev) * s / steps)
                self._step(1)
            q_prev = q_goal
        # Refine at the goal: IK is solved from the actual state, which lags slightly.
        for _ in range(3):
            self._hold(self.ik(target, quat))
            self._step(settle_steps // 3)
        return float(np.linalg.norm(self.ee_pose()[0] - target))

    def open_gripper(self, steps: int = 60) -> None:
        self._fingers(FINGER_OPEN, 20.0)
        self._step(steps)

    def close_gripper(self, force: float = 40.0, steps: int = 80) -> None:
        self._fingers(0.0, force)
        self._step(steps)

    def finger_contacts(self) -> dict[int, set[int]]:
        """Body id -> the finger links touching it."""
        return {b: set(normals) for b, normals in self.finger_normals().items()}

    def finger_normals(self) -> dict[int, dict[int, np.ndarray]]:
        """Body id -> {finger link: force-weighted contact normal, from the body towards the finger}."""
        out: dict[int, dict[int, np.ndarray]] = {}
        for f in FINGERS:
            for c in p.getContactPoints(bodyA=self.body, linkIndexA=f, physicsClientId=self.client):
                if c[2] != self.body:
                    # contactNormalOnB points from B (the body) towards A (this finger).
                    acc = out.setdefault(c[2], {}).setdefault(f, np.zeros(3))
                    acc += max(float(c[9]), 1e-6) * np.asarray(c[7])
        return out

    def grasped(self) -> int | None:
        """The body pinched between both fingers (:func:`pinched`), or None. Both fingertips
        resting on one flank of an object touch it with both links but hold nothing."""
        both = [b for b, ns in self.finger_normals().items() if pinched(ns)]
        return both[0] if both else None

    def execute(self, waypoints: list[Waypoint]) -> list[float]:
        """Run a scripted plan; returns the position error of each move."""
        errors = []
        for w in waypoints:
            if w.kind == "move":
                errors.append(self.move_to(w.position, w.orientation, w.speed))
            elif w.kind == "open":
                self.open_gripper(w.steps)
            elif w.kind == "close":
                self.close_gripper(w.force, w.steps)
            else:
                self._step(w.steps)
        return errors
