"""The oracle's subtasks: the task's progress stages, the current one read off the twin's state."""

from __future__ import annotations

import numpy as np
import pybullet as p

from pwtf import schemas
from pwtf.plan.cem import small_preset
from pwtf.plan.mpc import MpcConfig, oracle_score_fn, oracle_stage_fn, plan, role_name_map
from pwtf.schemas import Twin, World
from pwtf.sim.actions import execute
from pwtf.sim.robot import down_quat
from pwtf.tasks import get_task
from pwtf.tasks.state import base_pose, capture
from pwtf.twin.load import load
from pwtf.vlm import OracleCritic
from pwtf.vlm.simple import Defaults

IMG = np.zeros((8, 8, 3), np.uint8)


def test_oracle_current_subtask_follows_the_grasp(cucumber_twin):
    world_json, twin_json = cucumber_twin
    world = schemas.load(world_json, World)
    task = get_task(world.task)
    names = role_name_map(world, schemas.load(twin_json, Twin))
    subtasks = task.subtasks(world.goal)
    critic = OracleCritic(
        oracle_score_fn(task, world.goal, names), None, subtasks, oracle_stage_fn(task, world.goal, names)
    )
    assert (
        critic.decompose(world.instruction, [IMG]).items
        == subtasks
        == [
            "grasp the green cucumber",
            "put it into the basket",
        ]
    )
    tw = load(twin_json)
    try:
        now = capture(tw.lw).to_dict()
        assert critic.current_subtask(world.instruction, subtasks, [IMG], outcome=now).index == 0
        # Without the state the oracle cannot tell: the default, 0.
        body = tw.bodies["cucumber"]
        pos, quat = base_pose(tw.client, body)
        yaw = p.getEulerFromQuaternion(quat.tolist())[2]
        tw.robot.move_to(pos + [0, 0, 0.08], down_quat(yaw))
        tw.robot.move_to(pos, down_quat(yaw))
        assert execute(tw, None, [0, 0, 0, 0, 0, 0, 1]).grasped == "cucumber"
        execute(tw, None, [0, 0, 0.03, 0, 0, 0, 1])
        held = capture(tw.lw).to_dict()
        assert critic.current_subtask(world.instruction, subtasks, [IMG], outcome=held).index == 1
        assert critic.current_subtask(world.instruction, subtasks, [IMG]).index == 0
    finally:
        tw.close()
    # Subtasks given in the config's defaults win over the task's stages.
    mine = OracleCritic(lambda o: 0.0, Defaults(subtasks=["a", "b"]), subtasks, lambda o: 1)
    assert mine.decompose("i", [IMG]).items == ["a", "b"]
    assert mine.current_subtask("i", ["a", "b"], [IMG], outcome=held).index == 0


def test_oracle_episode_records_the_stage_subtasks(cucumber_twin, tmp_path):
    world_json, twin_json = cucumber_twin
    cfg = MpcConfig(
        max_steps=2,
        cem=small_preset(samples=5, iterations=1, render_size=16),
        context_size=16,
        renderer="blank",
    )
    plan(twin_json, world_json, tmp_path / "ep", {"backend": "oracle"}, cfg)
    again = schemas.load(tmp_path / "ep" / "episode.json", schemas.Episode)
    assert again.subtasks == ["grasp the green cucumber", "put it into the basket"]
    # Two steps from the start cannot hold the cucumber: both work on the grasp, and each asked
    # the oracle which subtask is current (the request is recorded with the step).
    assert [s.subtask for s in again.steps] == ["grasp the green cucumber"] * 2
    assert all(s.requests for s in again.steps)
    assert again.critic == "oracle"


def test_a_cut_release_keeps_holding(cucumber_twin, tmp_path):
    from pwtf.plan.mpc import keep_hold_if_cut
    from pwtf.sim.pool import save_state_file

    tw = load(cucumber_twin[1])
    try:
        body = tw.bodies["cucumber"]
        pos, quat = base_pose(tw.client, body)
        yaw = p.getEulerFromQuaternion(quat.tolist())[2]
        tw.robot.move_to(pos + [0, 0, 0.08], down_quat(yaw))
        tw.robot.move_to(pos, down_quat(yaw))
        assert execute(tw, None, [0, 0, 0, 0, 0, 0, 1]).grasped == "cucumber"
        execute(tw, None, [0, 0, 0.03, 0, 0, 0, 1])
        free = save_state_file(tw, tmp_path / "free.bullet")
        opening = [0, 0, 0.02, 0, 0, 0, 0]
        # Nothing cuts the motion: the release goes ahead.
        assert keep_hold_if_cut(tw, free, opening, True, "cucumber", MpcConfig()) == (opening, False)
        # Opening while driving the hand 10 cm into the table: the motion is cut, the fingers
        # stay closed.
        down = [0, 0, -0.1, 0, 0, 0, 0]
        assert execute(tw, None, down).truncated
        p.restoreState(fileName=str(free), physicsClientId=tw.client)
        action, kept = keep_hold_if_cut(tw, free, down, True, "cucumber", MpcConfig())
        assert kept and action == down[:6] + [1.0]
        assert tw.robot.grasped() == body  # left in the saved state, still holding
        # Not holding, or already open: nothing to keep.
        assert keep_hold_if_cut(tw, free, down, True, None, MpcConfig()) == (down, False)
        assert keep_hold_if_cut(tw, free, down, False, "cucumber", MpcConfig()) == (down, False)
    finally:
        tw.close()
