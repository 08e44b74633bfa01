"""Scripted episodes in the plan stage's format, for tests and benchmarks of scoring.

:func:`scripted_episode` runs a policy's 7-D actions in the twin through the planner's own
:func:`pwtf.sim.actions.execute` and writes what :func:`pwtf.plan.mpc.run_episode` writes:
``episode.json``, ``actions.json``, ``trajectory.json`` and ``states/``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pybullet as p

from pwtf import schemas
from pwtf.io import write_json
from pwtf.schemas import Episode, PlanStep
from pwtf.sim.actions import ACTION_SCALE, ActionConfig, execute
from pwtf.sim.pool import save_state_file
from pwtf.synth.world import TIME_STEP
from pwtf.tasks.state import SceneState, capture

Policy = Callable[[object, SceneState, int], "list[float] | None"]
"""(twin world, its state, step index) -> 7-D action, or None to stop."""


def scripted_episode(
    twin_json,
    out_dir,
    policy: Policy,
    *,
    scene: str = "",
    instruction: str = "",
    method: str = "scripted",
    max_steps: int = 12,
    success: Callable[[SceneState], bool] | None = None,
    views: list[str] | None = None,
    action_cfg: ActionConfig | None = None,
) -> Episode:
    """Run ``policy`` in the twin until it returns None, ``success`` holds or ``max_steps``."""
    from pwtf.twin.load import load

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tw = load(twin_json)
    t0 = time.perf_counter()
    steps: list[PlanStep] = []
    executed, traj, traj_step = [], [], []
    ok = False
    try:
        p.restoreState(stateId=tw.state_id, physicsClientId=tw.client)
        save_state_file(tw, out_dir / "states" / "state_000.json")
        names = views or [v.name for v in tw.twin.views] or ["front"]
        for k in range(max_steps):
            action = policy(tw, capture(tw.lw), k)
            if action is None:
                break
            done = execute(tw, None, action, action_cfg)
            save_state_file(tw, out_dir / "states" / f"state_{k + 1:03d}.json")
            traj += done.trajectory
            traj_step += [k] * len(done.trajectory)
            state = capture(tw.lw)
            ok = bool(success(state)) if success is not None else False
            executed.append(
                dict(
                    step=k,
                    action=done.action,
                    finger_closed=bool(done.action[6] >= 0.5),
                    truncated=done.truncated,
                    reason=done.reason,
                    grasped=done.grasped,
                )
            )
            steps.append(
                PlanStep(
                    index=k,
                    subtask=instruction or "scripted",
                    view=names[k % len(names)],
                    action=done.action,
                    success_in_twin=ok,
                    note="scripted",
                )
            )
            if ok:
                break
    finally:
        tw.close()
    ep = Episode(
        scene=scene or tw.twin.scene,
        method=method,
        critic="scripted",
        instruction=instruction,
        seed=0,
        steps=steps,
        subtasks=[instruction] if instruction else [],
        success_in_twin=ok,
        critic_verdict=ok,
        wall_time_s=time.perf_counter() - t0,
        # As the planner records it: the score stage replays with the same gripper force and gain.
        config={"action": dataclasses.asdict(action_cfg or ActionConfig())},
    )
    schemas.save(out_dir / "episode.json", ep, stage="plan")
    write_json(
        out_dir / "actions.json",
        {"format": "7-D (see pwtf.sim.actions)", "scale": ACTION_SCALE.tolist(), "actions": executed},
        stage="plan",
    )
    write_json(
        out_dir / "trajectory.json",
        {
            "dt": TIME_STEP,
            "columns": [f"panda_joint{i}" for i in range(1, 8)] + ["finger_joint1", "finger_joint2"],
            "gripper": "finger targets in metres: 0.0 closed, 0.04 open",
            "targets": traj,
            "plan_step": traj_step,
        },
        stage="plan",
    )
    return ep


def press_spacebar_policy(goal: dict) -> Policy:
    """Greedy: closed fingers over the spacebar (<= 10 cm per step), then straight down onto it."""
    from pwtf.sim.robot import TIP_DEPTH
    from pwtf.tasks.press_spacebar import _point

    def policy(tw, state: SceneState, k: int):
        kb = state.objects[goal["object"]]
        top = _point(kb.position, kb.quaternion, goal["spacebar_offset"])
        ee = np.asarray(state.robot.ee_position)
        if np.linalg.norm(ee[:2] - top[:2]) > 0.01:
            target = np.array([top[0], top[1], max(top[2] + 0.04, ee[2] - 0.1)])
        else:
            target = np.array([top[0], top[1], top[2] - 0.9 * goal["travel"] + TIP_DEPTH])
        a = np.zeros(7)
        a[:3] = np.clip(target - ee, -ACTION_SCALE[:3], ACTION_SCALE[:3])
        a[6] = 1.0
        return a.tolist()

    return policy


def noop_policy(steps: int = 2) -> Policy:
    """Zero motion with open fingers for ``steps`` steps."""

    def policy(tw, state, k):
        return [0.0] * 7 if k < steps else None

    return policy


def cucumber_basket_policy(world) -> Policy:
    """Scripted pick and place in 7-D actions: over the cucumber with the fingers across it, down,
    close, up, over the basket (turned along it), down, open, up; None when done."""

    from pwtf.tasks.cucumber_basket import _grasp_yaw, _yaw

    goal = world.goal
    st = {"phase": 0, "waited": False, "at": None}

    def policy(tw, s: SceneState, k: int):
        c, b = s.objects[goal["object"]], s.objects[goal["container"]]
        ee = np.asarray(s.robot.ee_position)
        ee_yaw = p.getEulerFromQuaternion(s.robot.ee_quaternion)[2]
        if st["at"] is None:
            st["at"] = (
                c.position[0],
                c.position[1],
                max(c.position[2], 0.018),
                _grasp_yaw(_yaw(c.quaternion), world),
            )
        cx, cy, gz, grasp_yaw = st["at"]
        place_yaw = _grasp_yaw(_yaw(b.quaternion), world)
        bx, by = b.position[0], b.position[1]
        rim = b.position[2] + goal["rim_z"]
        phases = [
            ((cx, cy, gz + 0.12), grasp_yaw, 0.0),
            ((cx, cy, gz), grasp_yaw, 0.0),
            (None, None, 1.0),
            ((cx, cy, rim + 0.10), grasp_yaw, 1.0),
            ((bx, by, rim + 0.10), place_yaw, 1.0),
            ((bx, by, rim + 0.035), place_yaw, 1.0),
            (None, None, 0.0),
            ((bx, by, rim + 0.15), place_yaw, 0.0),
        ]
        return _next_phase_action(st, phases, ee, ee_yaw, tol_m=0.008)

    return policy


def unplug_charger_policy(world) -> Policy:
    """Scripted unplugging in 7-D actions: over the charger with the fingers across its narrow side,
    down to its grip height, close, pull straight up 8 cm; None when done."""

    from pwtf.tasks.more_common import carry_yaws, yaw_of

    goal = world.goal
    st = {"phase": 0, "waited": False, "at": None}

    def policy(tw, s: SceneState, k: int):
        c = s.objects[goal["object"]]
        ee = np.asarray(s.robot.ee_position)
        ee_yaw = p.getEulerFromQuaternion(s.robot.ee_quaternion)[2]
        if st["at"] is None:
            yaw, _ = carry_yaws(yaw_of(c.quaternion), yaw_of(c.quaternion), world)
            st["at"] = (c.position[0], c.position[1], c.position[2] + goal["grip_height"], yaw)
        x, y, gz, yaw = st["at"]
        phases = [
            ((x, y, gz + 0.10), yaw, 0.0),
            ((x, y, gz), yaw, 0.0),
            (None, None, 1.0),
            ((x, y, gz + 0.08), yaw, 1.0),
        ]
        return _next_phase_action(st, phases, ee, ee_yaw, tol_m=0.006)

    return policy


def _next_phase_action(st: dict, phases: list, ee, ee_yaw: float, tol_m: float) -> list[float] | None:
    """The action towards the current phase of a scripted policy: phases are (target, yaw, finger),
    a None target is one action in place that closes or opens the fingers; a phase is done within
    ``tol_m`` and 0.03 rad. ``st`` ("phase", "waited") carries the progress between calls; None when
    every phase is done."""
    import math

    while st["phase"] < len(phases):
        target, yaw, finger = phases[st["phase"]]
        if target is None:
            if not st["waited"]:
                st["waited"] = True
                return [0.0] * 6 + [finger]
            st["waited"] = False
            st["phase"] += 1
            continue
        d = np.asarray(target) - ee
        dyaw = math.remainder(yaw - ee_yaw, 2 * math.pi)
        if np.linalg.norm(d) < tol_m and abs(dyaw) < 0.03:
            st["phase"] += 1
            continue
        a = np.zeros(7)
        a[:3] = np.clip(d, -ACTION_SCALE[:3], ACTION_SCALE[:3])
        a[5] = float(np.clip(dyaw, -ACTION_SCALE[5], ACTION_SCALE[5]))
        a[6] = finger
        return a.tolist()
    return None
