"""Issue 8: the ground-truth replay grips as the twin's rollouts do, and records break-away joints."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from pwtf import schemas
from pwtf.schemas import Episode, World
from pwtf.score.execute import Replayer, ScoreConfig, execute_in_world, planner_gripper
from pwtf.sim.robot import ARM, FINGER_OPEN, down_quat
from pwtf.synth import world as W
from pwtf.tasks.state import capture
from pwtf.twin.fixtures import cached_gt_twin


def _grasp_sponge(world_json, force_stop: bool, cfg: ScoreConfig):
    """Open gripper around the clean_up sponge, close for 120 rows: (width, finger forces, grasps)."""
    cid = W.new_client()
    try:
        lw = W.build_world(world_json, cid, robot=True)
        W.settle(lw)
        s = capture(lw).objects["sponge"]
        quat = down_quat(p.getEulerFromQuaternion(s.quaternion)[2])
        q = lw.robot.ik((s.position[0], s.position[1], max(s.position[2], 0.018)), quat)
        for j in ARM:  # test setup only: put the open gripper around the sponge
            p.resetJointState(lw.robot.body, j, q[j], physicsClientId=cid)
        rep = Replayer(lw, cfg, force_stop=force_stop)
        for _ in range(20):
            rep.step(np.r_[q, FINGER_OPEN, FINGER_OPEN], 0)
        for _ in range(120):
            rep.step(np.r_[q, 0.0, 0.0], 1)
        return lw.robot.gripper_width(), rep._finger_contact_force(), rep.grasps
    finally:
        p.disconnect(cid)


def test_a_latched_grasp_keeps_squeezing_while_waiting(tmp_path_factory):
    """Issue 8: the sponge (clean_up) grasp latched at the contact width went slack within a few
    rows (about 1 N left of 15 N) and the sponge was lost; the real Franka grasp keeps its force."""
    world_json, _ = cached_gt_twin("clean_up", 0, tmp_path_factory)
    cfg = ScoreConfig(grasp_force=15.0)
    _, forces, grasps = _grasp_sponge(world_json, True, cfg)  # close, then wait with 'closed'
    assert len(grasps) == 1
    assert min(forces) > 0.8 * cfg.grasp_force, forces  # still squeezing with the grasp force
    assert max(forces) < 1.5 * cfg.grasp_force, forces  # with the grasp force, not the motor's


def test_replayed_grasp_squeezes_like_the_twins_rollout(tmp_path_factory):
    """clean_up_s0 (issue 8): the twin's rollouts squeeze with the planner's 40 N, the replay closed
    at 40 N and then held at 20 N: the sponge sat 5 mm looser in the fingers (width 0.052 vs 0.045 m)
    and was not pressed onto the spill. With the planner's force read from the episode, one law."""
    world_json, _ = cached_gt_twin("clean_up", 0, tmp_path_factory)
    cfg = planner_gripper(
        Episode("s", "m", "c", "", 0, [], config={"action": {"finger_force": 40.0}}), ScoreConfig()
    )
    assert cfg.grasp_force == cfg.finger_force == 40.0
    w_real, f_real, grasps = _grasp_sponge(world_json, True, cfg)
    w_twin, f_twin, _ = _grasp_sponge(world_json, False, cfg)
    assert len(grasps) == 1 and grasps[0]["force"] >= cfg.grasp_detect * cfg.grasp_force
    assert w_real == pytest.approx(w_twin, abs=5e-4)
    assert min(f_real) > 0.8 * cfg.grasp_force and max(f_real) < 1.2 * cfg.grasp_force
    assert np.allclose(f_real, f_twin, rtol=0.1)


def test_gripper_settings_come_from_the_planner():
    ep = Episode("s", "m", "c", "", 0, [], config={"action": {"finger_force": 30.0, "position_gain": 0.2}})
    cfg = planner_gripper(ep, ScoreConfig())
    assert (cfg.grasp_force, cfg.finger_force, cfg.position_gain) == (30.0, 30.0, 0.2)
    # Set explicitly, the score config wins; an episode without a config gets the planner's defaults.
    assert planner_gripper(ep, ScoreConfig(grasp_force=15.0)).grasp_force == 15.0
    bare = planner_gripper(Episode("s", "m", "c", "", 0, []), ScoreConfig())
    assert (bare.grasp_force, bare.finger_force, bare.position_gain) == (40.0, 40.0, 0.3)


def test_unplugging_records_when_the_plug_broke_out(tmp_path_factory, tmp_path):
    """unplug_charger: the step at which the plug's break-away joint gave way, in both worlds."""
    from pwtf.score.scripted import scripted_episode, unplug_charger_policy
    from pwtf.tasks import get_task

    world_json, twin_json = cached_gt_twin("unplug_charger", 0, tmp_path_factory)
    world = schemas.load(world_json, World)
    task = get_task(world.task)
    ep = scripted_episode(
        twin_json,
        tmp_path / "ep",
        unplug_charger_policy(world),
        instruction=world.instruction,
        max_steps=20,
        success=lambda s: task.success(s, world.goal),
    )
    assert ep.success_in_twin
    cfg = ScoreConfig(
        twin_json=str(twin_json), fidelity=False, video=False, preview_size=0, twin_source="replay"
    )
    r = execute_in_world(world_json, tmp_path / "ep", cfg)
    assert r.success and r.twin_success, r.reason
    last = r.steps[-1].step
    assert r.broken["charger/socket"]["step"] == last == r.twin_broken["charger/socket"]["step"]
    # Pulled out during the last step (the pull up), after the grasp closed.
    assert (
        r.grasps
        and r.grasps[0]["row"]
        < r.broken["charger/socket"]["sim_step"]
        <= r.rows_executed + r.joint_speed["rows_inserted"]
    )
    assert r.broken["charger/socket"]["time_s"] == pytest.approx(
        r.broken["charger/socket"]["sim_step"] / 240, abs=1e-3
    )
    assert [s.broken for s in r.steps[:-1]] == [[]] * (len(r.steps) - 1)
    assert r.steps[-1].broken == ["charger/socket"] == r.steps[-1].twin_broken
    m = r.metrics()
    assert m["broken"]["charger/socket"]["step"] == last and m["gripper"]["grasp_force"] == 40.0
