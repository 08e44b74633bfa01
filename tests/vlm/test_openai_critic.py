"""The OpenAI-compatible critic against a real local HTTP server."""

from __future__ import annotations

import logging
import subprocess
import sys
import time

import pytest
from fake_vlm import FakeVLM, H, Received, Reply, W, scene, script

from pwtf.vlm import BestPick, VLMError

INSTR, SUB = "Put the red block on the plate", "move the red block over the plate"


@pytest.mark.parametrize("planted", [0, 2, 4])
def test_picks_the_marked_future(make_critic_for, planted):
    images = [scene(i, marker=(i == planted)) for i in range(5)]
    with FakeVLM(model="vlm-test", n_images=5, image_shape=(H, W, 3)) as server:
        critic = make_critic_for(server)
        pick = critic.pick_best(INSTR, SUB, images)
    assert server.problems == []
    assert isinstance(pick, BestPick) and pick.index == planted and not pick.fallback
    assert pick.request_hash and len(pick.request_hash) == 64
    assert "Best Result" in pick.reasoning
    (req,) = server.received
    assert req.labels == [f"future result {i}" for i in range(1, 6)]
    for sent, original in zip(req.images, images):  # order and pixels survive the PNG round trip
        assert (sent == original).all()
    assert INSTR in req.prompt and SUB in req.prompt and "Best Result: k" in req.prompt
    body = req.body
    assert body["temperature"] == 0.0 and body["max_tokens"] == 1024 and body["seed"] == 0
    u = critic.usage()
    assert u["requests"] == 1 and u["images"] == 5 and u["prompt_tokens"] == 100 and u["total_tokens"] == 120


def test_every_call_parses_its_tag(make_critic_for):
    def respond(req: Received) -> Reply:
        p = req.prompt
        if "Sub Goals:" in p:
            return Reply("Plan.\nSub Goals: 1. reach the block 2. grasp it 3. place it on the plate")
        if "Current Stage: i" in p:
            return Reply("Reached.\nCurrent Stage: 2")
        if "Best View: name" in p:
            return Reply("Left shows the gap.\n**Best View:** left")
        if "Rotation Needed" in p:
            return Reply(
                "No tilt.\nRotation Needed: No\nFinger Movement Needed: No\nKeep Gripper Closed: Yes"
            )
        if "Objects: name" in p:
            return Reply("Objects: red block\nTargets: plate")
        if "Candidate: none" in p:
            return Reply("Candidate: 2")
        return Reply("Looks fine.\nSatisfied: Yes")

    views = {"front": scene(1), "left": scene(2), "top": scene(3)}
    with FakeVLM(respond) as server:
        c = make_critic_for(server)
        assert c.decompose(INSTR, [scene(1)]).items == [
            "reach the block",
            "grasp it",
            "place it on the plate",
        ]
        assert c.current_subtask(INSTR, ["a", "b", "c"], [scene(1)]).index == 1
        assert c.choose_view(INSTR, SUB, views, forbidden="front").name == "left"
        sub = c.action_subspace(INSTR, [scene(1)])
        assert (sub.lock_rotation, sub.lock_fingers, sub.fingers_closed) == (True, True, True)
        objs = c.list_movable_objects(INSTR, scene(1))
        assert objs.movable == ["red block"] and objs.targets == ["plate"]
        assert c.pick_candidate("red block", [scene(1), scene(2)]).index == 1
        assert c.confirm_grasp(INSTR, SUB, [scene(1)]).yes
        assert c.confirm_release(INSTR, SUB, [scene(1)]).yes
        assert c.judge_success(INSTR, [scene(1)]).success
    view_req = next(r for r in server.received if "Best View" in r.prompt)
    assert view_req.labels == ["front view", "left view", "top view"]
    assert "front view was used in the previous step" in view_req.prompt
    assert len(c.transcript()) == 9 and c.usage()["fallbacks"] == 0


def test_forbidden_view_is_reasked(make_critic_for):
    with FakeVLM(script("Best View: front", "Best View: top")) as server:
        c = make_critic_for(server)
        choice = c.choose_view(INSTR, SUB, {"front": scene(1), "top": scene(2)}, forbidden="front")
    assert choice.name == "top" and not choice.fallback
    assert "may not be chosen again" in server.received[1].last_text


def test_malformed_reply_is_reasked_then_accepted(make_critic_for):
    with FakeVLM(script("I like the third one best.", "Best Result: 3")) as server:
        c = make_critic_for(server)
        pick = c.pick_best(INSTR, SUB, [scene(i) for i in range(4)])
    assert pick.index == 2 and not pick.fallback
    assert len(server.received) == 2
    second = server.received[1].body["messages"]
    assert second[1] == {"role": "assistant", "content": "I like the third one best."}
    assert "Best Result:" in second[2]["content"]
    (entry,) = c.transcript()
    assert [e.get("parse_error") is not None for e in entry["exchanges"]] == [True, False]
    assert c.usage()["reasks"] == 1


def test_always_malformed_falls_back_and_records(make_critic_for):
    with FakeVLM(script("Best Result: 9")) as server:
        c = make_critic_for(server, max_reasks=2)
        pick = c.pick_best(INSTR, SUB, [scene(i) for i in range(3)])
    assert len(server.received) == 3  # first ask + 2 re-asks
    assert pick.fallback and pick.index == 0 and "out of range" in pick.reasoning
    (entry,) = c.transcript()
    assert entry["result"]["fallback"] and len(entry["exchanges"]) == 3
    assert c.usage()["fallbacks"] == 1


def test_slow_reply_times_out_and_is_retried(make_critic_for):
    with FakeVLM(script(Reply("Best Result: 1", delay_s=5.0), "Best Result: 2")) as server:
        c = make_critic_for(server, timeout_s=0.3)
        t0 = time.monotonic()
        pick = c.pick_best(INSTR, SUB, [scene(0), scene(1)])
        took = time.monotonic() - t0
    assert pick.index == 1 and len(server.received) == 2
    assert took < 3.0, f"the timeout did not cut the slow reply short ({took:.2f} s)"
    (entry,) = c.transcript()
    assert entry["exchanges"][0]["http_attempts"] == 2 and "timeout" in entry["exchanges"][0]["errors"][0]


@pytest.mark.parametrize("status", [429, 503])
def test_rate_limit_and_unavailable_are_retried_with_backoff(make_critic_for, status):
    fail = Reply("busy", status=status)
    with FakeVLM(script(fail, fail, fail, "Best Result: 1")) as server:
        c = make_critic_for(server, max_retries=3, backoff_s=0.05, backoff_max_s=1.0)
        pick = c.pick_best(INSTR, SUB, [scene(0), scene(1)])
    assert pick.index == 0 and not pick.fallback
    t = [r.t for r in server.received]
    gaps = [b - a for a, b in zip(t, t[1:])]
    assert len(gaps) == 3
    for gap, wait in zip(gaps, (0.05, 0.1, 0.2)):  # exponential: 0.05, 0.1, 0.2 s
        assert wait * 0.9 <= gap < wait + 1.0
    assert c.usage()["retries"] == 3 and c.usage()["requests"] == 4


def test_retry_after_header_is_honoured(make_critic_for):
    fail = Reply("slow down", status=429, headers={"retry-after": "0.3"})
    with FakeVLM(script(fail, "Best Result: 1")) as server:
        c = make_critic_for(server, backoff_s=0.01, backoff_max_s=1.0)
        c.pick_best(INSTR, SUB, [scene(0)])
    assert server.received[1].t - server.received[0].t >= 0.27


def test_server_that_always_fails_raises_a_clear_error(make_critic_for):
    with FakeVLM(script(Reply("boom", status=500))) as server:
        c = make_critic_for(server, max_retries=2)
        with pytest.raises(VLMError) as err:
            c.pick_best(INSTR, SUB, [scene(0), scene(1)])
    assert len(server.received) == 3
    text = str(err.value)
    assert "fake-vlm" in text and server.base_url in text and "3 attempt" in text and "500" in text
    assert "fix:" in text and c.usage()["errors"] == 1


def test_client_error_is_not_retried(make_critic_for):
    with FakeVLM(script(Reply("unknown model", status=404))) as server:
        c = make_critic_for(server)
        with pytest.raises(VLMError, match="not retryable"):
            c.pick_best(INSTR, SUB, [scene(0)])
    assert len(server.received) == 1


def test_always_failing_server_with_fallback_records_it(make_critic_for):
    with FakeVLM(script(Reply("boom", status=503))) as server:
        c = make_critic_for(server, max_retries=1, on_error="fallback")
        view = c.choose_view(INSTR, SUB, {"front": scene(0), "left": scene(1)}, forbidden="front")
    assert view.fallback and view.name == "left" and "server failed" in view.reasoning
    assert len(server.received) == 2
    (entry,) = c.transcript()
    assert "503" in entry["exchanges"][0]["error"]


def test_unreachable_server_is_a_clear_error(make_critic_for):
    with FakeVLM() as server:
        c = make_critic_for(server, max_retries=1)
    with pytest.raises(VLMError, match="connection error"):
        c.pick_best(INSTR, SUB, [scene(0)])


def test_pick_best_many_is_concurrent_and_ordered(make_critic_for):
    def respond(req: Received) -> Reply:
        k = next(i for i, img in enumerate(req.images) if img[0, 0, 0] == 7) + 1
        return Reply(f"Best Result: {k}", delay_s=0.3)

    groups, truth = [], []
    for g in range(8):
        imgs = [scene(10 * g + i) for i in range(5)]
        imgs[g % 5][0, 0, 0] = 7
        groups.append(imgs)
        truth.append(g % 5)
    with FakeVLM(respond) as server:
        c = make_critic_for(server, concurrency=4)
        t0 = time.monotonic()
        picks = c.pick_best_many(INSTR, SUB, groups)
        took = time.monotonic() - t0
    assert [p.index for p in picks] == truth
    assert server.max_in_flight == 4
    assert took < 8 * 0.3 * 0.75, f"groups did not overlap ({took:.2f} s)"
    assert c.usage()["images"] == 40 and c.usage()["requests"] == 8


def test_api_key_never_leaves_the_process(make_critic_for, monkeypatch, tmp_path, caplog, capsys):
    secret = "sk-test-DO-NOT-LEAK-4f9a0c"
    monkeypatch.setenv("PWTF_TEST_KEY", secret)
    caplog.set_level(logging.DEBUG)
    replies = script(Reply("busy", status=429), "no tag here", "Best Result: 1", Reply("bad key", status=401))
    with FakeVLM(replies) as server:
        c = make_critic_for(server, api_key_env="PWTF_TEST_KEY")
        pick = c.pick_best(INSTR, SUB, [scene(0), scene(1)])
        with pytest.raises(VLMError) as err:
            c.judge_success(INSTR, [scene(0)])
        c.write_transcript(tmp_path / "transcript.json")
    headers = {k.lower(): v for k, v in server.received[0].headers.items()}
    assert headers["authorization"] == f"Bearer {secret}"  # it is used ...
    out = capsys.readouterr()
    texts = [
        (tmp_path / "transcript.json").read_text(),
        str(c.transcript()),
        str(c.usage()),
        repr(c),
        repr(c.config),
        str(err.value),
        pick.reasoning,
        caplog.text,
        out.out + out.err,
    ]
    assert all(secret not in t for t in texts)  # ... and never written anywhere


def test_missing_key_for_the_openai_api_is_a_clear_error(monkeypatch):
    from pwtf.vlm import OpenAIConfig, OpenAICritic

    monkeypatch.delenv("PWTF_ABSENT_KEY", raising=False)
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    c = OpenAICritic(OpenAIConfig(api_key_env="PWTF_ABSENT_KEY"))
    with pytest.raises(VLMError, match="PWTF_ABSENT_KEY is not set"):
        c.pick_best(INSTR, SUB, [scene(0)])


def test_import_without_openai_package():
    code = (
        "import sys; sys.modules['openai'] = None\n"
        "import numpy as np, pwtf.vlm as v\n"
        "c = v.OpenAICritic(v.OpenAIConfig(base_url='http://127.0.0.1:9/v1'))\n"
        "try:\n    c.judge_success('x', [np.zeros((4, 4, 3), np.uint8)])\n"
        "except v.VLMError as e:\n    print('OK', 'pip install' in str(e))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "OK True"


def test_reply_that_is_not_json_is_a_clear_error(make_critic_for):
    with FakeVLM(script(Reply(raw=b"<html>proxy error</html>"))) as server:
        c = make_critic_for(server)
        with pytest.raises(VLMError, match="bad response"):
            c.pick_best(INSTR, SUB, [scene(0)])


def test_reply_without_content_is_reasked(make_critic_for):
    empty = Reply(raw=b'{"choices": [{"index": 0, "message": {"role": "assistant", "content": null}}]}')
    with FakeVLM(script(empty, "Best Result: 2")) as server:
        pick = make_critic_for(server).pick_best(INSTR, SUB, [scene(0), scene(1)])
    assert pick.index == 1 and len(server.received) == 2


def test_echoed_key_is_masked_in_errors(make_critic_for, monkeypatch):
    secret = "sk-echo-77aa0f1e"
    monkeypatch.setenv("PWTF_ECHO_KEY", secret)
    with FakeVLM(script(Reply(f"Incorrect API key provided: {secret}", status=401))) as server:
        c = make_critic_for(server, api_key_env="PWTF_ECHO_KEY")
        with pytest.raises(VLMError) as err:
            c.pick_best(INSTR, SUB, [scene(0)])
    assert secret not in str(err.value) and "***" in str(err.value)
    assert secret not in repr(vars(c))
