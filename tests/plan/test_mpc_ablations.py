"""The paper's ablations as config flags, grasp trials and releases, the episode's media."""

from __future__ import annotations

import json

import numpy as np
import pybullet as p
import pytest
from PIL import Image

from pwtf import schemas
from pwtf.io import StageError
from pwtf.plan.cem import cem, sample, small_preset
from pwtf.plan.mpc import MpcConfig, grasp_trial, oracle_score_fn, plan, release_check, role_name_map
from pwtf.schemas import Episode, Twin, World
from pwtf.sim.actions import execute
from pwtf.sim.pool import SerialRunner
from pwtf.sim.render import blank_render
from pwtf.sim.robot import down_quat
from pwtf.tasks import get_task
from pwtf.tasks.state import base_pose
from pwtf.twin.load import load
from pwtf.vlm import OracleCritic
from pwtf.vlm.simple import Defaults


def _tiny(**kw) -> MpcConfig:
    base = dict(max_steps=2, cem=small_preset(samples=5, iterations=1, render_size=16), context_size=16)
    base.update(kw)
    return MpcConfig(**base)


def test_refit_false_executes_the_first_selections_mean(spacebar_twin):
    world_json, twin_json = spacebar_twin
    world = schemas.load(world_json, World)
    task = get_task(world.task)
    score = oracle_score_fn(task, world.goal, role_name_map(world, schemas.load(twin_json, Twin)))
    with SerialRunner(twin_json, render_fn=blank_render) as runner:
        view = runner.runner.tw.view("front")

        def run(refit):
            cfg = small_preset(samples=10, group=5, iterations=3, render_size=8, refit=refit)
            return cem(runner, None, OracleCritic(score), "i", "s", view, cfg, np.random.default_rng(3))

        with_cem, without = run(True), run(False)
        # The same first iteration (same seed): without refit CEM stops there and executes the mean
        # of those two picks; with refit it samples twice more around the refitted Gaussian.
        assert with_cem.iterations[0].picks == without.iterations[0].picks
        assert with_cem.iterations[0].mean == without.iterations[0].mean
        assert without.iterations[0].std == small_preset().init_std  # not refitted
        assert len(with_cem.iterations) == 3 and with_cem.rollouts == 30
        assert len(without.iterations) == 1 and without.rollouts == 10
        picks = without.iterations[0].picks
        actions = sample(
            np.random.default_rng(3), np.zeros(7), np.asarray(small_preset().init_std), 10, False
        )
        np.testing.assert_allclose(without.action, actions[picks].mean(0), atol=1e-12)
        assert not np.allclose(without.action, with_cem.action)


CRITIC = {"backend": "oracle", "defaults": {"subtasks": ["reach the spacebar", "press the spacebar"]}}


@pytest.fixture(scope="module")
def free_episode(spacebar_twin, tmp_path_factory):
    """Two steps with every choice left to the critic (no ablation)."""
    world_json, twin_json = spacebar_twin
    return plan(twin_json, world_json, tmp_path_factory.mktemp("free") / "ep", CRITIC, _tiny())


def test_fixed_view_renders_every_step_from_that_view(spacebar_twin, free_episode, tmp_path):
    world_json, twin_json = spacebar_twin
    free = free_episode
    fixed = plan(twin_json, world_json, tmp_path / "fixed", CRITIC, _tiny(fixed_view="top"))
    # The critic chooses views, never the same twice in a row; w/o views: always 'top', and the
    # critic is never asked for a view (one request fewer per step).
    assert free.steps[0].view != free.steps[1].view
    assert [s.view for s in fixed.steps] == ["top", "top"]
    assert [len(s.requests) for s in fixed.steps] == [len(s.requests) - 1 for s in free.steps]
    again = schemas.load(tmp_path / "fixed" / "episode.json", Episode)
    assert again.config["fixed_view"] == "top" and free.config["fixed_view"] == ""
    with pytest.raises(StageError, match="fixed_view"):
        plan(twin_json, world_json, tmp_path / "bad", CRITIC, _tiny(fixed_view="ceiling"))


def test_without_subtasks_the_instruction_is_the_only_goal(spacebar_twin, free_episode, tmp_path):
    world_json, twin_json = spacebar_twin
    free = free_episode
    alone = plan(twin_json, world_json, tmp_path / "alone", CRITIC, _tiny(use_subtasks=False))
    # With subtasks: the critic's decomposition, and each step works on one of them.
    assert free.subtasks == ["reach the spacebar", "press the spacebar"]
    assert {s.subtask for s in free.steps} <= set(free.subtasks)
    # w/o subtasks: no decompose / current-subtask requests; every step's goal is the instruction.
    assert alone.subtasks == [alone.instruction]
    assert {s.subtask for s in alone.steps} == {alone.instruction}
    assert sum(len(s.requests) for s in alone.steps) == sum(len(s.requests) for s in free.steps) - 3
    again = schemas.load(tmp_path / "alone" / "episode.json", Episode)
    assert again.config["use_subtasks"] is False and again.config["cem"]["refit"] is True


def test_episode_media_and_progress(spacebar_twin, tmp_path):
    from pwtf.sim.render import tiny_render

    world_json, twin_json = spacebar_twin
    cfg = _tiny(cem=small_preset(samples=10, iterations=2, render_size=24), video_size=64)
    ep = plan(twin_json, world_json, tmp_path / "ep", {"backend": "oracle"}, cfg, render_fn=tiny_render)
    out = tmp_path / "ep"
    acts = json.loads((out / "actions.json").read_text())["actions"]
    assert [s.progress for s in ep.steps] == [a["progress_in_twin"] for a in acts]
    assert ep.steps[-1].progress > 0.0
    final = Image.open(out / "prompts" / "step_001_iter_1.png")
    # 2 groups of 5 futures of 24 px with 2 px gaps; the green frame marks each row's pick.
    assert final.size == (5 * 26 + 2, 2 * 26 + 2)
    grid = np.asarray(final)
    green = (grid[..., 1] > 200) & (grid[..., 0] < 60) & (grid[..., 2] < 60)
    assert green[2:28].any() and green[28:54].any()
    assert Image.open(out / "prompts" / "step_001_iter_0.jpg").format == "JPEG"
    assert ep.media["prompts"] == "prompts" and (out / ep.media["video"]).stat().st_size > 1000
    total = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    assert total < 50e6


@pytest.fixture
def over_cucumber(cucumber_twin):
    """The cucumber twin with the open gripper around the cucumber, pointing down across it."""
    _, twin_json = cucumber_twin
    tw = load(twin_json)
    body = tw.bodies["cucumber"]
    pos, quat = base_pose(tw.client, body)
    yaw = p.getEulerFromQuaternion(quat.tolist())[2]
    tw.robot.move_to(pos + [0, 0, 0.08], down_quat(yaw))
    tw.robot.move_to(pos, down_quat(yaw))
    yield tw, body, pos
    tw.close()


@pytest.mark.parametrize("confirm", [True, False])
def test_grasp_trial_keeps_a_held_confirmed_grasp(over_cucumber, confirm):
    tw, body, pos = over_cucumber
    assert execute(tw, None, [0, 0, 0, 0, 0, 0, 1]).grasped == "cucumber"
    critic = OracleCritic(lambda o: 0.0, Defaults(grasp_ok=confirm))
    ev, motions = grasp_trial(
        tw, critic, "put the cucumber in the basket", "grasp it", MpcConfig(), blank_render
    )
    z = base_pose(tw.client, body)[0][2]
    assert ev["held"] and ev["object"] == "cucumber" and ev["object_rise_m"] > 0.02
    assert ev["confirmed"] is confirm and ev["kept"] is confirm and ev["request"]
    if confirm:  # kept: lifted between closed fingers
        assert len(motions) == 1 and tw.robot.grasped() == body and z > pos[2] + 0.02
        execute(tw, None, [0, 0, 0, 0, 0, 0, 0])
        rel = release_check(tw, critic, "i", "s", "cucumber", MpcConfig(), blank_render)
        assert rel["kind"] == "release" and rel["released"] and rel["confirmed"]
    else:  # released again: fingers open, the cucumber back on the table
        assert len(motions) == 2 and tw.robot.grasped() is None
        assert tw.robot.gripper_width() > 0.07 and abs(z - pos[2]) < 0.005


def test_closing_on_nothing_is_no_grasp_trial(cucumber_twin):
    tw = load(cucumber_twin[1])
    try:
        body = tw.bodies["cucumber"]
        pos = base_pose(tw.client, body)[0]
        tw.robot.move_to(pos + [0.15, 0, 0.05], down_quat(0.0))
        execute(tw, None, [0, 0, 0, 0, 0, 0, 1])
        ev, motions = grasp_trial(tw, OracleCritic(lambda o: 0.0), "i", "s", MpcConfig(), blank_render)
        assert not ev["held"] and not ev["kept"] and ev["confirmed"] is None and "nothing" in ev["why"]
        # No lift, no reopening: closed fingers press and push.
        assert motions == [] and ev["fingers_closed"] and tw.robot.gripper_width() < 0.01
        assert np.allclose(base_pose(tw.client, body)[0], pos, atol=1e-3)
    finally:
        tw.close()


@pytest.mark.slow
def test_layered_renderer_in_an_episode(spacebar_twin, tmp_path):
    world_json, twin_json = spacebar_twin
    cfg = _tiny(max_steps=1, renderer="layered", cem=small_preset(samples=5, iterations=1, render_size=32))
    ep = plan(twin_json, world_json, tmp_path / "ep", {"backend": "oracle"}, cfg)
    assert ep.config["renderer"] == "layered"
    grid = np.asarray(Image.open(tmp_path / "ep" / "prompts" / "step_000_iter_0.png"))
    # Futures drawn from Gaussians: the table's texture, not a blank picture.
    assert grid[4:30, 4:30].std() > 5
    with pytest.raises(StageError, match="renderer"):
        plan(twin_json, world_json, tmp_path / "bad", {"backend": "oracle"}, _tiny(renderer="ray"))
