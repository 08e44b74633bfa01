"""The planner's 7-D action and its simulated execution (one rollout).

An action is ``(dx, dy, dz, rx, ry, rz, finger)`` in physical units: a gripper-position delta in
metres and an axis-angle rotation delta in radians, both in the table frame, and a finger command
in [0, 1] (< 0.5 open, >= 0.5 closed). :data:`ACTION_SCALE` holds the paper code's bounds; CEM
samples inside them (:func:`clip_action`).

:func:`execute` restores a saved state, solves IK for the target grasp-point pose (inside the joint
limits), interpolates the joint targets over ``hold_steps`` simulation steps, then holds the goal for
``settle_steps``. It stops early (``truncated``) when an arm link touches the scene above
``contact_force`` newtons, when the hand presses static scenery (the table) above
``hand_static_force``, or when a joint comes within ``joint_margin`` of a limit. Execution is
deterministic: the same state and action give the same result in any process.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from pwtf.sim.robot import ARM, FINGER_OPEN, FINGERS
from pwtf.tasks.state import RobotState, SceneState, capture

ACTION_SCALE = np.array([0.1, 0.1, 0.1, 0.2, 0.2, 0.2])
"""Bounds of |dx|, |dy|, |dz| (m) and |rx|, |ry|, |rz| (rad) per step (the paper code's)."""
ACTION_DIM = 7
STRICT_RESIDUAL = 1e-7
"""pybullet's default solverResidualThreshold."""
DEFAULT_SOLVER_ITERATIONS = 50
"""pybullet's default numSolverIterations."""
ARM_LINKS = tuple(range(8))
"""panda_link1 .. panda_link8: the arm proper (hand = 8, fingers = 9, 10, grasp target = 11)."""
HAND_LINKS = (8, 9, 10)


@dataclass
class ActionConfig:
    """How one action is simulated."""

    hold_steps: int = 30
    """Simulation steps over which the joint targets are interpolated to the IK goal."""
    settle_steps: int = 20
    """Steps holding the goal afterwards."""
    contact_force: float = 0.1
    """An arm link (not hand or fingers) touching anything but the robot above this (N) truncates."""
    hand_static_force: float = 30.0
    """The hand or fingers pressing static scenery (the table) above this (N) truncates."""
    joint_margin: float = 0.05
    """Truncate when an arm joint is within this of a limit (rad)."""
    finger_force: float = 40.0
    """Finger motor force, N."""
    position_gain: float = 0.3
    """Arm position-control gain (pybullet positionGain)."""
    check_every: int = 2
    """Check contacts and limits every this many steps (1 = every step)."""
    solver_residual: float | None = None
    """Opt-in speed-up: pybullet's ``solverResidualThreshold`` during the action (the default,
    :data:`STRICT_RESIDUAL`, is restored after it); None keeps the default. The contact solver
    stops iterating once its squared impulse residual falls below it; pybullet's default runs
    nearly all 50 iterations every step on objects merely resting on the table. 1e-5 cut the
    physics CPU time per rollout by 12-48% in runs under load (13% of a rendered rollout in
    ``bench/rollout_speed.py``) with object poses agreeing about as well as under a 1 um action
    change, but it weakens grasps: of
    9 scripted grasp-and-lift trials on the ground-truth twin's cucumber, the one that held with
    the default dropped with 1e-5 and with 1e-6 (a 1 um action change kept it), so it is off by
    default. (Loosening only the steps where the robot touches nothing dropped all 3 grasps that
    held in 18 trials on the ground-truth and ci twins.)"""
    solver_iterations: int | None = None
    """pybullet's ``numSolverIterations`` during the action (:data:`DEFAULT_SOLVER_ITERATIONS`, 50,
    is restored after it); None keeps pybullet's 50. The default is 50 again: with 30, the
    ground-truth-twin suite (oracle, ci planner, seed 0) lost play_drum_s0 and _s1, which both
    succeed with 50 (s1 carried the stick to progress 0.90 above the drum and never struck; s0
    dropped it at step 22), so 30 is an opt-in speed lever only. 77 % of a rollout's physics is the contact
    solver, which runs all its iterations every step; 30 cut the physics CPU per rollout by 29 %
    (40 = -15 %, 20 = -37 %) on the reconstructed default cucumber_basket_s0 twin (60 candidates
    from ``bench/plan.py``'s start state, min of 5 interleaved runs, under load). Grasps kept: the
    scripted grasp-and-carry trials that held with 50 iterations held with 30 (ground-truth twin
    cucumber 2 of 12, sponge 1 of 12; 20 dropped one of the cucumber's), and ground-truth-twin
    suite trials (oracle, 30 x 2 CEM) succeeded as with 50: cucumber_basket_s0 in 14 steps (13),
    clean_up_s1 in 18 (18). Only the planner's rollouts and its executed actions use it; the
    ground-truth world keeps pybullet's default."""


@dataclass
class RolloutResult:
    """What one simulated action produced."""

    action: list[float]
    state: SceneState
    """Scene after the action (or at truncation): object poses by name, joints, contacts, robot."""
    truncated: bool = False
    reason: str = ""
    """Why it was truncated: 'arm_contact:<body>', 'hand_static:<body>', 'joint_limit:<j>', 'ik'."""
    grasped: str | None = None
    """Name of the body between both fingers at the end, if any."""
    steps: int = 0
    """Simulation steps run."""
    trajectory: list[list[float]] = field(default_factory=list)
    """Per simulation step: 7 arm joint targets + 2 finger targets."""
    ee_target: list[float] = field(default_factory=list)
    """Commanded grasp-point position, table frame."""
    timings_s: dict[str, float] = field(default_factory=dict)
    """'ik', 'step', 'capture' seconds."""
    image: np.ndarray | None = None
    """Rendered future (filled by the rollout runner when asked)."""

    @property
    def objects(self):
        return self.state.objects

    @property
    def robot(self) -> RobotState | None:
        return self.state.robot

    def outcome(self) -> dict:
        """JSON-ready summary handed to critics that read simulator outcomes (the oracle)."""
        d = self.state.to_dict()
        d.update(truncated=self.truncated, reason=self.reason, grasped=self.grasped)
        return d


def clip_action(a) -> np.ndarray:
    """Clip a 7-D action to the bounds: deltas to ±ACTION_SCALE, finger to [0, 1]."""
    a = np.asarray(a, float).reshape(ACTION_DIM)
    out = a.copy()
    out[:6] = np.clip(a[:6], -ACTION_SCALE, ACTION_SCALE)
    out[6] = np.clip(a[6], 0.0, 1.0)
    return out


def target_pose(ee_pos, ee_quat, action) -> tuple[np.ndarray, np.ndarray]:
    """Target grasp-point pose: position + delta; rotation delta applied in the table frame."""
    a = clip_action(action)
    pos = np.asarray(ee_pos) + a[:3]
    angle = float(np.linalg.norm(a[3:6]))
    if angle < 1e-9:
        return pos, np.asarray(ee_quat)
    dq = p.getQuaternionFromAxisAngle((a[3:6] / angle).tolist(), angle)
    _, quat = p.multiplyTransforms([0, 0, 0], dq, [0, 0, 0], list(ee_quat))
    return pos, np.asarray(quat)


def _finger_target(action) -> float:
    return 0.0 if action[6] >= 0.5 else FINGER_OPEN


def _check(tw, cfg: ActionConfig, static: set[int], lo_ok=None, hi_ok=None, q_start=None, press0=None) -> str:
    """'' or why the rollout stops: an arm link touching something, the hand pressing static
    scenery, a joint within ``joint_margin`` of a limit (``lo_ok``/``hi_ok``: the limits moved in
    by the margin, precomputed by the caller). Names are looked up only when something is found.
    ``press0``: the contact forces when the action started (:func:`start_press`); only
    touching ``contact_force`` (arm) or ``hand_static_force`` (hand) harder than that truncates."""
    robot = tw.robot
    cid = tw.client
    body = robot.body
    for c in p.getContactPoints(bodyA=body, physicsClientId=cid):
        other = c[2]
        if other == body:
            continue
        link, force = c[3], c[9]
        if link in ARM_LINKS and force > cfg.contact_force + (
            press0.get(("arm", other), 0.0) if press0 else 0.0
        ):
            return f"arm_contact:{tw.lw.names().get(other, other)}"
        if (
            link in HAND_LINKS
            and other in static
            and force > cfg.hand_static_force + (press0.get(("hand", other), 0.0) if press0 else 0.0)
        ):
            return f"hand_static:{tw.lw.names().get(other, other)}"
    if lo_ok is None:
        lo_ok = (robot.lower + cfg.joint_margin).tolist()
        hi_ok = (robot.upper - cfg.joint_margin).tolist()
    for j, s in enumerate(p.getJointStates(body, ARM, physicsClientId=cid)):
        q = s[0]
        if not lo_ok[j] <= q <= hi_ok[j]:
            # An action that starts inside the margin and moves the joint back out of it is not
            # cut (otherwise one step into the margin stops every later action: a dead end).
            if q_start is not None and (
                q < lo_ok[j] and q >= q_start[j] - 1e-3 or q > hi_ok[j] and q <= q_start[j] + 1e-3
            ):
                continue
            return f"joint_limit:{j}"
    return ""


def start_press(tw, static: set[int]) -> dict[tuple[str, int], float]:
    """('arm', body) / ('hand', static body) -> the largest force of one arm-link / hand contact
    on it now. A state that ends touching (e.g. a truncated step) would otherwise truncate every
    later action at its first check, even one that moves away: a dead end, as a joint in its
    limit margin would be."""
    out: dict[tuple[str, int], float] = {}
    for c in p.getContactPoints(bodyA=tw.robot.body, physicsClientId=tw.client):
        other = c[2]
        if other == tw.robot.body:
            continue
        if c[3] in ARM_LINKS:
            key = ("arm", other)
        elif c[3] in HAND_LINKS and other in static:
            key = ("hand", other)
        else:
            continue
        out[key] = max(out.get(key, 0.0), float(c[9]))
    return out


def static_bodies(tw) -> set[int]:
    return {tw.lw.bodies[o.name] for o in tw.lw.world.objects if o.kind == "static"}


def execute(tw, state_id: int | None, action, cfg: ActionConfig | None = None, on_step=None) -> RolloutResult:
    """Simulate ``action`` in twin world ``tw`` from pybullet state ``state_id``.

    ``state_id`` None continues from the current simulator state. The world is left in the state
    after the action, so an executed action can be saved with ``p.saveState``. ``on_step(k)`` is
    called after simulation step k (1-based), e.g. to record video frames.
    """
    cfg = cfg or ActionConfig()
    cid = tw.client
    robot = tw.robot
    a = clip_action(action)
    if state_id is not None:
        p.restoreState(stateId=state_id, physicsClientId=cid)
    t0 = time.perf_counter()
    ee_pos, ee_quat = robot.ee_pose()
    pos, quat = target_pose(ee_pos, ee_quat, a)
    q0 = robot.arm_q()
    q_start = q0.tolist()
    q_goal = robot.ik(pos, quat)
    t_ik = time.perf_counter() - t0
    finger = _finger_target(a)
    for f in FINGERS:
        p.setJointMotorControl2(
            robot.body,
            f,
            p.POSITION_CONTROL,
            targetPosition=finger,
            force=cfg.finger_force,
            physicsClientId=cid,
        )
    static = static_bodies(tw)
    press0 = start_press(tw, static)
    gains = [cfg.position_gain] * 7
    forces = robot.max_force.tolist()
    lo_ok = (robot.lower + cfg.joint_margin).tolist()
    hi_ok = (robot.upper - cfg.joint_margin).tolist()
    traj: list[list[float]] = []
    reason = ""
    steps = 0
    total = cfg.hold_steps + cfg.settle_steps
    # All joint targets at once (the same numbers the per-step formula gives).
    ks = np.arange(1, total + 1)
    frac = np.minimum(1.0, ks / max(cfg.hold_steps, 1))
    # Interpolate from the measured joints clipped to the limits: under contact a joint can sit a
    # few mrad past its limit, and a target there is one a real arm refuses (the score stage does).
    q_from = np.clip(q0, robot.lower, robot.upper)
    targets = (q_from[None, :] + (q_goal - q_from)[None, :] * frac[:, None]).tolist()
    if cfg.solver_residual is not None:
        p.setPhysicsEngineParameter(solverResidualThreshold=cfg.solver_residual, physicsClientId=cid)
    if cfg.solver_iterations is not None:
        p.setPhysicsEngineParameter(numSolverIterations=cfg.solver_iterations, physicsClientId=cid)
    t1 = time.perf_counter()
    for k in range(1, total + 1):
        q = targets[k - 1]
        p.setJointMotorControlArray(
            robot.body,
            ARM,
            p.POSITION_CONTROL,
            targetPositions=q,
            forces=forces,
            positionGains=gains,
            physicsClientId=cid,
        )
        tw.lw.step(1)
        steps += 1
        if on_step is not None:
            on_step(k)
        traj.append(q + [finger, finger])
        if k % cfg.check_every == 0 or k == total:
            reason = _check(tw, cfg, static, lo_ok, hi_ok, q_start, press0)
            if reason:
                break
    if cfg.solver_residual is not None:
        p.setPhysicsEngineParameter(solverResidualThreshold=STRICT_RESIDUAL, physicsClientId=cid)
    if cfg.solver_iterations is not None:
        p.setPhysicsEngineParameter(numSolverIterations=DEFAULT_SOLVER_ITERATIONS, physicsClientId=cid)
    t_step = time.perf_counter() - t1
    t2 = time.perf_counter()
    state = capture(tw.lw)
    body = robot.grasped()
    grasped = tw.lw.names().get(body) if body is not None else None
    t_cap = time.perf_counter() - t2
    return RolloutResult(
        action=a.tolist(),
        state=state,
        truncated=bool(reason),
        reason=reason,
        grasped=grasped,
        steps=steps,
        trajectory=traj,
        ee_target=pos.tolist(),
        timings_s={"ik": t_ik, "step": t_step, "capture": t_cap},
    )
