"""CEM and the MPC loop with the oracle and random critics (small budgets)."""

from __future__ import annotations

import json

import numpy as np
import pybullet as p
import pytest

from pwtf import schemas
from pwtf.plan.cem import CemConfig, cem, paper_code_preset, small_preset
from pwtf.plan.mpc import MpcConfig, oracle_score_fn, plan, role_name_map
from pwtf.schemas import Episode, Twin, World
from pwtf.sim.pool import SerialRunner, save_state_file
from pwtf.sim.render import blank_render
from pwtf.tasks import get_task
from pwtf.vlm import OracleCritic, RandomCritic


def test_presets():
    assert (CemConfig().samples, CemConfig().group, CemConfig().iterations) == (90, 5, 3)
    pc = paper_code_preset()
    assert (pc.samples, pc.scored, pc.group, pc.full_covariance) == (81, 36, 6, True)
    with pytest.raises(ValueError):
        CemConfig(scored=100)


@pytest.fixture(scope="module")
def spacebar_setup(spacebar_twin, tmp_path_factory):
    world_json, twin_json = spacebar_twin
    world = schemas.load(world_json, World)
    task = get_task(world.task)
    names = role_name_map(world, schemas.load(twin_json, Twin))
    # The oracle ignores images: a blank renderer keeps these tests fast (TinyRenderer is
    # exercised by the episode test and tests/sim/test_pool.py).
    runner = SerialRunner(twin_json, render_fn=blank_render)
    tw = runner.runner.tw
    p.restoreState(stateId=tw.state_id, physicsClientId=tw.client)
    # Start low above the keyboard so a single step can reach the spacebar.
    from pwtf.sim.actions import execute

    execute(tw, None, [0.0, 0.0, -0.1, 0, 0, 0, 1])
    execute(tw, None, [0.0, 0.0, -0.1, 0, 0, 0, 1])
    state = save_state_file(tw, tmp_path_factory.mktemp("s") / "start.bullet")
    yield world, task, names, runner, state
    runner.close()


def _cem(setup, critic, seed, cfg):
    world, task, names, runner, state = setup
    score = oracle_score_fn(task, world.goal, names)
    view = runner.runner.tw.view("front")
    return cem(
        runner,
        state,
        critic,
        world.instruction,
        world.instruction,
        view,
        cfg,
        np.random.default_rng(seed),
        evaluate=score,
    )


def test_oracle_cem_improves_over_iterations(spacebar_setup):
    world, task, names, *_ = spacebar_setup
    critic = OracleCritic(oracle_score_fn(task, world.goal, names))
    res = _cem(spacebar_setup, critic, 0, small_preset(samples=20, group=4, iterations=3, render_size=8))
    sample_means = [s["all"] for s in res.scores]
    assert sample_means[-1] > sample_means[0] + 0.02, res.scores
    assert len(res.iterations) == 3 and all(len(it.picks) == 5 for it in res.iterations)
    assert len(res.requests) == 15
    # The oracle's elites beat the average sample.
    assert all(s["elites"] >= s["all"] for s in res.scores)


def test_full_covariance_preset_runs(spacebar_setup):
    world, task, names, *_ = spacebar_setup
    critic = OracleCritic(oracle_score_fn(task, world.goal, names))
    cfg = paper_code_preset(samples=12, scored=12, group=6, iterations=2, render_size=8)
    res = _cem(spacebar_setup, critic, 1, cfg)
    assert all(len(it.picks) == 2 for it in res.iterations)
    assert res.rollouts == 24


def test_oracle_beats_random(spacebar_setup):
    world, task, names, *_ = spacebar_setup
    cfg = small_preset(samples=20, iterations=2, render_size=8)
    oracle_critic = OracleCritic(oracle_score_fn(task, world.goal, names))
    oracle = _cem(spacebar_setup, oracle_critic, 5, cfg).scores[-1]["elites"]
    rand = _cem(spacebar_setup, RandomCritic(seed=5), 5, cfg).scores[-1]["elites"]
    assert oracle > rand + 0.03, (oracle, rand)


def test_mpc_episode_outputs(spacebar_twin, tmp_path):
    world_json, twin_json = spacebar_twin
    cfg = MpcConfig(max_steps=2, cem=small_preset(samples=5, iterations=1, render_size=16), context_size=16)
    ep = plan(twin_json, world_json, tmp_path / "ep", {"backend": "oracle"}, cfg)
    again = schemas.load(tmp_path / "ep" / "episode.json", Episode)
    assert again == ep
    assert ep.critic == "oracle" and len(ep.steps) == 2
    assert ep.steps[0].view != ep.steps[1].view
    assert {"cem_simulate", "cem_render", "cem_step", "cem_ik", "execute"} <= set(ep.steps[0].timings_s)
    assert ep.steps[0].requests and len(ep.steps[0].cem) == 1
    acts = json.loads((tmp_path / "ep" / "actions.json").read_text())["actions"]
    assert [a["action"] for a in acts] == [s.action for s in ep.steps]
    traj = json.loads((tmp_path / "ep" / "trajectory.json").read_text())
    assert len(traj["targets"]) == len(traj["plan_step"]) and all(len(q) == 9 for q in traj["targets"])
    # Progress towards the spacebar after two oracle steps.
    assert float(acts[-1]["progress_in_twin"]) > 0.0


def test_mpc_config_from_dict():
    cfg = MpcConfig.from_dict(
        {"max_steps": 3, "cem": {"preset": "paper_code", "iterations": 2}, "action": {"hold_steps": 20}}
    )
    assert cfg.cem.samples == 81 and cfg.cem.iterations == 2 and cfg.cem.full_covariance
    assert cfg.action.hold_steps == 20 and cfg.max_steps == 3
    with pytest.raises(ValueError, match="unknown"):
        MpcConfig.from_dict({"cem": {"sample": 3}})


@pytest.mark.slow
def test_oracle_solves_press_spacebar(spacebar_twin, tmp_path):
    """End to end: the oracle presses the spacebar within 10 steps (30 samples x 3 iterations)."""
    from pwtf.sim.render import blank_render

    world_json, twin_json = spacebar_twin
    cfg = MpcConfig(max_steps=10, cem=CemConfig(samples=30, iterations=3, render_size=8))
    ep = plan(twin_json, world_json, tmp_path / "ep", {"backend": "oracle"}, cfg, render_fn=blank_render)
    assert ep.success_in_twin, [s.note for s in ep.steps]
