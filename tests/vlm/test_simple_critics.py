"""random (negative control) vs oracle (upper bound), the factory and the protocol."""

from __future__ import annotations

import numpy as np
import pytest
from fake_vlm import scene

from pwtf.vlm import (
    BestPick,
    Critic,
    CriticConfig,
    Defaults,
    OpenAICritic,
    OracleCritic,
    RandomCritic,
    make_critic,
)
from pwtf.vlm.cache import CachedCritic

INSTR, SUB = "push the cube to the goal", "push the cube to the goal"
GOAL = 0.3


def score(outcome: dict) -> float:
    """Toy progress: negative distance of the cube to the goal."""
    return -abs(outcome["cube_x"] - GOAL)


def toy_groups(n_groups: int = 200, size: int = 5, seed: int = 0):
    rng = np.random.default_rng(seed)
    outcomes = [[{"cube_x": float(x)} for x in rng.uniform(-1, 1, size)] for _ in range(n_groups)]
    images = [[scene(0)] * size for _ in range(n_groups)]
    return images, outcomes


def test_oracle_picks_the_best_and_random_is_measurably_worse():
    images, outcomes = toy_groups()
    oracle = OracleCritic(score).pick_best_many(INSTR, SUB, images, outcomes)
    random = RandomCritic(seed=1).pick_best_many(INSTR, SUB, images, outcomes)
    best = [max(range(5), key=lambda i: score(g[i])) for g in outcomes]
    assert [p.index for p in oracle] == best
    regret = np.array([score(g[b]) - score(g[p.index]) for g, b, p in zip(outcomes, best, random)])
    assert (regret > 0).mean() > 0.6  # random misses the best in ~4/5 of the groups
    assert regret.mean() > 0.2  # and loses a lot of progress on average
    counts = np.bincount([p.index for p in random], minlength=5)
    assert counts.min() > 20  # uniform over 5 (expected 40 each)
    assert all(p.reasoning.startswith("critic: random") for p in random)
    assert all("critic: oracle" in p.reasoning for p in oracle)


def test_random_is_seeded():
    images, outcomes = toy_groups(20)
    a = [p.index for p in RandomCritic(seed=7).pick_best_many(INSTR, SUB, images)]
    b = [p.index for p in RandomCritic(seed=7).pick_best_many(INSTR, SUB, images)]
    c = [p.index for p in RandomCritic(seed=8).pick_best_many(INSTR, SUB, images)]
    assert a == b and a != c


def test_random_other_calls():
    r = RandomCritic(seed=0, defaults=Defaults(subtasks=["a", "b"]))
    views = {"front": scene(0), "left": scene(1), "top": scene(2)}
    names = {r.choose_view(INSTR, SUB, views, forbidden="front").name for _ in range(30)}
    assert names == {"left", "top"}
    assert r.decompose(INSTR, [scene(0)]).items == ["a", "b"]
    assert 0 <= r.current_subtask(INSTR, ["a", "b"], [scene(0)]).index < 2
    assert r.pick_candidate("cup", [scene(0), scene(1)]).index in (0, 1, None)
    assert r.critic_name == "random"


def test_oracle_other_calls_from_defaults():
    d = Defaults(movable=["cube"], targets=["goal"], lock_rotation=True, success=True)
    o = OracleCritic(score, d)
    assert o.critic_name == "oracle"
    assert o.decompose(INSTR, [scene(0)]).items == [INSTR]
    objs = o.list_movable_objects(INSTR, scene(0))
    assert objs.movable == ["cube"] and objs.targets == ["goal"]
    assert o.action_subspace(INSTR, [scene(0)]).lock_rotation
    assert o.judge_success(INSTR, [scene(0)]).success and o.confirm_grasp(INSTR, SUB, [scene(0)]).yes
    views = {"front": scene(0), "left": scene(1), "right": scene(2), "top": scene(3)}
    prev, seen = None, []
    for _ in range(8):
        prev = o.choose_view(INSTR, SUB, views, forbidden=prev).name
        seen.append(prev)
    assert all(a != b for a, b in zip(seen, seen[1:])) and set(seen) == set(views)
    with pytest.raises(ValueError, match="outcomes"):
        o.pick_best(INSTR, SUB, [scene(0)])


def test_results_are_typed_and_frozen():
    pick = RandomCritic().pick_best(INSTR, SUB, [scene(0), scene(1)])
    assert isinstance(pick, BestPick) and pick.request_hash and not pick.fallback
    with pytest.raises(AttributeError):
        pick.index = 1


def test_bad_inputs_are_clear_errors():
    r = RandomCritic()
    with pytest.raises(ValueError, match="uint8"):
        r.pick_best(INSTR, SUB, [np.zeros((4, 4, 3), np.float32)])
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        r.pick_best(INSTR, SUB, [np.zeros((4, 4), np.uint8)])
    with pytest.raises(ValueError, match="no images"):
        r.pick_best(INSTR, SUB, [])
    with pytest.raises(ValueError, match="no view left"):
        r.choose_view(INSTR, SUB, {"front": scene(0)}, forbidden="front")
    with pytest.raises(ValueError, match="outcomes"):
        r.pick_best(INSTR, SUB, [scene(0)], outcomes=[1, 2])


def test_factory(tmp_path):
    assert isinstance(make_critic({"backend": "random", "seed": 3}), RandomCritic)
    o = make_critic(CriticConfig(backend="oracle"), score_fn=score)
    assert isinstance(o, OracleCritic)
    cfg = {
        "backend": "openai",
        "openai": {"model": "m", "base_url": "http://127.0.0.1:9/v1"},
        "cache_dir": str(tmp_path),
    }
    c = make_critic(cfg)
    assert isinstance(c, CachedCritic) and isinstance(c.inner, OpenAICritic) and c.inner.config.model == "m"
    with pytest.raises(ValueError, match="score_fn"):
        make_critic({"backend": "oracle"})
    with pytest.raises(ValueError, match="backend"):
        make_critic({"backend": "gpt"})
    with pytest.raises(ValueError, match="unknown"):
        make_critic({"backend": "random", "sead": 1})
    with pytest.raises(ValueError, match="cache_mode"):
        CriticConfig(cache_mode="sometimes")
    for critic in (o, c, RandomCritic()):
        assert isinstance(critic, Critic)


def test_factory_accepts_omegaconf_and_skips_caching_the_oracle(tmp_path):
    from omegaconf import OmegaConf

    node = OmegaConf.create({"backend": "random", "seed": 5, "defaults": {"movable": ["cup"]}})
    r = make_critic(node)
    assert isinstance(r, RandomCritic) and r.seed == 5 and r.defaults.movable == ["cup"]
    assert type(r.defaults.movable) is list
    o = make_critic({"backend": "oracle", "cache_dir": str(tmp_path)}, score_fn=score)
    assert isinstance(o, OracleCritic)
    structured = OmegaConf.to_object(
        OmegaConf.merge(OmegaConf.structured(CriticConfig), {"backend": "random"})
    )
    assert isinstance(make_critic(structured), RandomCritic)
