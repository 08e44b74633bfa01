"""The critic's action subspace (the appendix: at the start the critic chooses rotation and finger
locks): locked dimensions are held in every CEM sample and mean, and episode.json records it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pwtf import schemas
from pwtf.plan.cem import cem, small_preset
from pwtf.plan.mpc import MpcConfig, plan, subspace_locks
from pwtf.schemas import Episode
from pwtf.sim.pool import SerialRunner
from pwtf.sim.render import blank_render
from pwtf.vlm import ActionSubspace, RandomCritic


def _tiny(**kw) -> MpcConfig:
    base = dict(max_steps=2, cem=small_preset(samples=5, iterations=2, render_size=16), context_size=16)
    base.update(kw)
    return MpcConfig(**base)


class _Spy:
    """A runner that remembers every batch of candidate actions it simulates."""

    def __init__(self, runner):
        self.runner, self.seen = runner, []

    def run(self, state_file, actions, **kw):
        self.seen.append(np.array(actions))
        return self.runner.run(state_file, actions, **kw)


@pytest.mark.parametrize("full", [False, True])
def test_cem_holds_locked_dimensions_in_every_sample(spacebar_twin, full):
    _, twin_json = spacebar_twin
    locks = subspace_locks(ActionSubspace(True, True, True))
    assert locks == {3: 0.0, 4: 0.0, 5: 0.0, 6: 1.0}
    cfg = small_preset(samples=10, group=5, iterations=2, render_size=8, full_covariance=full)
    with SerialRunner(twin_json, render_fn=blank_render) as runner:
        view = runner.runner.tw.view("front")
        spy = _Spy(runner)
        res = cem(spy, None, RandomCritic(0), "i", "s", view, cfg, np.random.default_rng(1), fixed=locks)
        free = cem(runner, None, RandomCritic(0), "i", "s", view, cfg, np.random.default_rng(1))
    seen = np.concatenate(spy.seen)
    assert len(seen) == 20
    assert np.all(seen[:, 3:6] == 0.0) and np.all(seen[:, 6] == 1.0)
    assert seen[:, :3].std(0).min() > 1e-3  # the free dimensions are still searched
    assert res.action[3:] == [0.0, 0.0, 0.0, 1.0]
    for it in res.iterations:
        assert it.mean[3:] == [0.0, 0.0, 0.0, 1.0] and it.std[3:] == [0.0] * 4
    assert min(free.iterations[0].std[3:]) > 0 and free.action[3:] != [0.0, 0.0, 0.0, 1.0]


def test_oracle_locks_what_the_task_does_not_need_and_the_episode_records_it(spacebar_twin, tmp_path):
    """press_spacebar is pressed with closed fingertips: the oracle locks the fingers closed and
    leaves the rotation free; every executed action and CEM iteration holds the finger at 1 and no
    grasp trial runs. Without the call (plan.mpc.action_subspace=false) the fingers are searched."""
    world_json, twin_json = spacebar_twin
    ep = plan(twin_json, world_json, tmp_path / "ep", {"backend": "oracle"}, _tiny(max_steps=1))
    sub = ep.action_subspace
    assert (sub["lock_rotation"], sub["lock_fingers"], sub["fingers_closed"]) == (False, True, True)
    assert sub["locked"] == {"6": 1.0} and sub["request"] in ep.steps[0].requests
    again = schemas.load(tmp_path / "ep" / "episode.json", Episode)
    assert again.action_subspace == sub
    acts = json.loads((tmp_path / "ep" / "actions.json").read_text())["actions"]
    assert [a["action"][6] for a in acts] == [1.0] * len(ep.steps)
    assert all(e["kind"] != "grasp_trial" for a in acts for e in a["events"])
    assert all(it.std[6] == 0.0 and it.mean[6] == 1.0 for s in ep.steps for it in s.cem)
    assert any(it.std[3] > 0 for s in ep.steps for it in s.cem)  # rotation stays free
    off = plan(
        twin_json,
        world_json,
        tmp_path / "off",
        {"backend": "oracle"},
        _tiny(max_steps=1, action_subspace=False),
    )
    assert off.action_subspace == {} and off.steps[0].cem[0].std[6] > 0


def test_random_critic_draws_random_locks(spacebar_twin, tmp_path):
    answers = [RandomCritic(seed=s).action_subspace("i", []) for s in range(12)]
    rot = [a.lock_rotation for a in answers]
    fingers = [a.lock_fingers for a in answers]
    assert any(rot) and not all(rot) and any(fingers) and not all(fingers)
    assert all(a.lock_fingers or not a.fingers_closed for a in answers)
    seed = rot.index(True)
    world_json, twin_json = spacebar_twin
    ep = plan(twin_json, world_json, tmp_path / "ep", {"backend": "random", "seed": seed}, _tiny(max_steps=1))
    assert ep.action_subspace["lock_rotation"] is True
    assert ep.steps[0].action[3:6] == [0.0, 0.0, 0.0]
