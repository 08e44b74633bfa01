"""A whole (short) episode recorded with the openai backend against a local server, replayed from
the cache with the server stopped: identical actions; a changed prompt template is a cache miss."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from fake_vlm import FakeVLM, Reply

from pwtf.plan.cem import small_preset
from pwtf.plan.mpc import MpcConfig, plan
from pwtf.sim.render import tiny_render
from pwtf.twin.fixtures import cached_gt_twin
from pwtf.vlm import CacheMissError
from pwtf.vlm import request as vlm_request


def respond(req) -> Reply:
    """Answers that depend only on the request's content (the calls of one CEM iteration arrive
    concurrently, in any order): the greenest future, the brightest allowed view."""
    text = req.prompt
    if "Sub Goals" in text:
        return Reply("Sub Goals: 1. move the gripper over the spacebar 2. press the spacebar")
    if "Current Stage" in text:
        return Reply("Current Stage: 1")
    if "Best View" in text:
        m = re.search(r"The (\w+) view was used in the previous step", text)
        names = [lab.split()[0] for lab in req.labels]
        means = [float(im.mean()) if n != (m and m.group(1)) else -1.0 for n, im in zip(names, req.images)]
        return Reply(f"Best View: {names[int(np.argmax(means))]}")
    if "Best Result" in text:
        green = [float(im[..., 1].astype(int).sum() - im[..., 0].astype(int).sum()) for im in req.images]
        return Reply(f"The greenest one.\nBest Result: {1 + int(np.argmax(green))}")
    if "Rotation Needed" in text:
        return Reply("Press it.\nRotation Needed: Yes\nFinger Movement Needed: No\nKeep Gripper Closed: Yes")
    if "Satisfied" in text:
        return Reply("Satisfied: yes")
    return Reply("no idea")


@pytest.fixture(scope="module")
def twin(tmp_path_factory):
    return cached_gt_twin("press_spacebar", 0, tmp_path_factory)


def _critic(base_url, cache, mode):
    return {
        "backend": "openai",
        "cache_dir": str(cache),
        "cache_mode": mode,
        "openai": {
            "model": "fake-vlm",
            "base_url": base_url,
            "timeout_s": 5.0,
            "max_retries": 1,
            "backoff_s": 0.01,
            "backoff_max_s": 0.05,
            "max_reasks": 1,
            "concurrency": 4,
        },
    }


def test_episode_replays_from_the_cache(twin, tmp_path, monkeypatch):
    world_json, twin_json = twin
    cfg = MpcConfig(
        max_steps=2,
        cem=small_preset(samples=10, group=5, iterations=2, render_size=32),
        context_size=32,
        video_view="",
    )
    cache = tmp_path / "cache"
    with FakeVLM(respond, image_shape=None) as server:
        live = plan(
            twin_json,
            world_json,
            tmp_path / "live",
            _critic(server.base_url, cache, "read_write"),
            cfg,
            render_fn=tiny_render,
        )
        asked = len(server.received)
    assert not server.problems
    # decompose, the action subspace, then per step the current subtask, the view and 2 iterations
    # x 2 groups; identical groups (futures that look alike at 32 px) are answered from the cache
    # within the episode.
    assert live.usage["calls"] == 2 + 2 * (2 + 4) and live.usage["cache_misses"] == asked
    assert live.action_subspace["locked"] == {"6": 1.0} and not live.action_subspace["fallback"]
    assert all(s.action[6] == 1.0 for s in live.steps)
    assert live.subtasks == ["move the gripper over the spacebar", "press the spacebar"]
    dead = "http://127.0.0.1:9/v1"  # the server is stopped: nothing answers there
    replay = plan(
        twin_json, world_json, tmp_path / "replay", _critic(dead, cache, "replay"), cfg, render_fn=tiny_render
    )
    assert (tmp_path / "replay" / "actions.json").read_bytes() == (
        tmp_path / "live" / "actions.json"
    ).read_bytes()
    assert [s.requests for s in replay.steps] == [s.requests for s in live.steps]
    assert replay.action_subspace == live.action_subspace
    assert replay.usage["cache_hits"] == live.usage["calls"] and replay.usage.get("requests", 0) == 0

    real = vlm_request.load_template

    def bumped(name):
        t = real(name)
        return dataclasses.replace(t, version=t.version + 1) if name == "pick_best" else t

    monkeypatch.setattr(vlm_request, "load_template", bumped)
    with pytest.raises(CacheMissError) as err:
        plan(
            twin_json,
            world_json,
            tmp_path / "bumped",
            _critic(dead, cache, "replay"),
            cfg,
            render_fn=tiny_render,
        )
    text = str(err.value)
    assert "pick_best" in text and "version 2" in text and "fix:" in text
