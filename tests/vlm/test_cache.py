"""Response cache: hits, replay, versioned keys, pixel-hash keys, concurrency, no secrets."""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from fake_vlm import FakeVLM, Reply, scene, script
from PIL import Image

from pwtf.vlm import CachedCritic, CacheMissError, CriticConfig, RandomCritic, ResponseCache, make_critic
from pwtf.vlm import request as vlm_request
from pwtf.vlm.request import Query, build_messages, canonical_messages, request_key

INSTR, SUB = "Put the red block on the plate", "move the red block over the plate"


def cached(critic, folder, mode="read_write"):
    return CachedCritic(critic, ResponseCache(folder, mode))


def group(marked: int, n: int = 5):
    return [scene(i, marker=(i == marked)) for i in range(n)]


def test_second_identical_call_is_a_hit(make_critic_for, tmp_path):
    with FakeVLM() as server:
        c = cached(make_critic_for(server), tmp_path)
        first = c.pick_best(INSTR, SUB, group(3))
        second = c.pick_best(INSTR, SUB, group(3))
    assert len(server.received) == 1
    assert first == second and first.index == 3
    entries = c.transcript()
    assert [e["cached"] for e in entries] == [False, True]
    assert entries[0]["request_hash"] == entries[1]["request_hash"] == first.request_hash
    assert c.usage()["cache_hits"] == 1 and c.usage()["cache_misses"] == 1 and c.usage()["requests"] == 1
    path = ResponseCache(tmp_path).path_for(first.request_hash)
    assert path.parent.name == first.request_hash[:2]
    stored = json.loads(path.read_text())
    assert stored["result"]["index"] == 3 and stored["request"]["template"] == {
        "name": "pick_best",
        "version": 1,
    }
    image_part = stored["request"]["messages"][0]["content"][2]
    assert set(image_part) == {"type", "sha256", "shape"}  # pixels hashed, not stored


def test_replay_after_server_stopped_gives_identical_answers(make_critic_for, tmp_path):
    views = {"front": scene(1), "left": scene(2), "top": scene(3)}

    def respond(req):
        if "Best View" in req.prompt:
            return Reply("Best View: top")
        if "Sub Goals" in req.prompt:
            return Reply("Sub Goals: 1. reach 2. place")
        return Reply(f"Best Result: {1 + next(i for i, im in enumerate(req.images) if im[10, 12, 0] == 255)}")

    def episode(critic):
        return [
            critic.decompose(INSTR, list(views.values())),
            critic.choose_view(INSTR, SUB, views, forbidden="front"),
            *critic.pick_best_many(INSTR, SUB, [group(k) for k in (0, 4, 2)]),
        ]

    with FakeVLM(respond) as server:
        live = episode(cached(make_critic_for(server), tmp_path))
        url = server.base_url
    with FakeVLM(model="fake-vlm") as dead:
        pass  # a stopped server: nothing listens there now
    critic = make_critic_for(dead)
    assert critic.config.base_url != url
    critic.config.base_url = "http://127.0.0.1:9/v1"
    replayed = episode(cached(critic, tmp_path, "replay"))
    assert replayed == live
    assert [r.index for r in live[2:]] == [0, 4, 2]
    assert critic.usage().get("requests", 0) == 0


def test_changed_template_version_is_a_replay_miss(make_critic_for, tmp_path, monkeypatch):
    with FakeVLM() as server:
        cached(make_critic_for(server), tmp_path).pick_best(INSTR, SUB, group(1))
        real = vlm_request.load_template

        def bumped(name):
            t = real(name)
            return dataclasses.replace(t, version=t.version + 1) if name == "pick_best" else t

        monkeypatch.setattr(vlm_request, "load_template", bumped)
        replay = cached(make_critic_for(server), tmp_path, "replay")
        with pytest.raises(CacheMissError) as err:
            replay.pick_best(INSTR, SUB, group(1))
    text = str(err.value)
    assert "pick_best" in text and "version 2" in text and "replay mode" in text and "fix:" in text
    assert len(server.received) == 1


def test_changed_sampling_settings_change_the_key(make_critic_for, tmp_path):
    with FakeVLM() as server:
        cached(make_critic_for(server), tmp_path).pick_best(INSTR, SUB, group(1))
        for change in ({"temperature": 0.7}, {"max_tokens": 64}, {"seed": 1}, {"model": "other"}):
            c = cached(make_critic_for(server, **change), tmp_path, "replay")
            with pytest.raises(CacheMissError):
                c.pick_best(INSTR, SUB, group(1))


def _data_url(image: np.ndarray, fmt: str, **opts) -> str:
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format=fmt, **opts)
    return f"data:image/{fmt.lower()};base64," + base64.b64encode(buf.getvalue()).decode()


def _key(parts) -> str:
    return request_key({"messages": canonical_messages([{"role": "user", "content": parts}])})


def test_key_hashes_decoded_pixels_not_encoding():
    img = scene(5)
    png_fast = _data_url(img, "PNG", compress_level=0)
    png_small = _data_url(img, "PNG", compress_level=9, optimize=True)
    assert png_fast != png_small
    as_array = _key([{"type": "image", "image": img}])
    assert _key([{"type": "image_url", "image_url": {"url": png_fast}}]) == as_array
    assert _key([{"type": "image_url", "image_url": {"url": png_small}}]) == as_array
    # a JPEG is keyed by what it decodes to: the same as those decoded pixels sent as PNG
    jpeg = _data_url(img, "JPEG", quality=90)
    decoded = np.asarray(Image.open(io.BytesIO(base64.b64decode(jpeg.split(",", 1)[1]))).convert("RGB"))
    jpeg_key = _key([{"type": "image_url", "image_url": {"url": jpeg}}])
    assert jpeg_key == _key([{"type": "image_url", "image_url": {"url": _data_url(decoded, "PNG")}}])
    other = img.copy()
    other[0, 0, 0] ^= 1
    assert _key([{"type": "image", "image": other}]) != as_array


def test_key_depends_on_image_order_and_text():
    a, b = scene(1), scene(2)
    k = request_key({"m": canonical_messages(build_messages(Query("pick_best", INSTR, SUB, (a, b))))})
    assert k != request_key({"m": canonical_messages(build_messages(Query("pick_best", INSTR, SUB, (b, a))))})
    assert k != request_key(
        {"m": canonical_messages(build_messages(Query("pick_best", INSTR, "other", (a, b))))}
    )


def test_fallbacks_are_stored_for_replay_but_asked_again(make_critic_for, tmp_path):
    with FakeVLM(script("no idea", "no idea", "no idea", "Best Result: 2")) as server:
        c = cached(make_critic_for(server, max_reasks=2), tmp_path)
        first = c.pick_best(INSTR, SUB, group(0))
        assert first.fallback
        assert cached(make_critic_for(server), tmp_path, "replay").pick_best(INSTR, SUB, group(0)) == first
        second = c.pick_best(INSTR, SUB, group(0))  # read_write asks again and stores the real answer
    assert not second.fallback and second.index == 1 and len(server.received) == 4
    assert cached(make_critic_for(server), tmp_path, "replay").pick_best(INSTR, SUB, group(0)) == second


def test_api_key_not_in_cache_or_transcript(make_critic_for, tmp_path, monkeypatch):
    secret = "sk-cache-SECRET-91bd77"
    monkeypatch.setenv("PWTF_CACHE_KEY", secret)
    with FakeVLM(script(Reply("x", status=503), "hmm", "Best Result: 1")) as server:
        c = cached(make_critic_for(server, api_key_env="PWTF_CACHE_KEY"), tmp_path / "cache")
        c.pick_best(INSTR, SUB, group(0))
        c.pick_best(INSTR, SUB, group(0))
        c.write_transcript(tmp_path / "episode" / "vlm.json")
    headers = {k.lower(): v for k, v in server.received[0].headers.items()}
    assert headers["authorization"] == f"Bearer {secret}"
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert len(files) == 2
    for p in files:
        assert secret not in p.read_text()


def test_off_mode_and_no_cache_dir_write_nothing(tmp_path):
    c = make_critic(CriticConfig(backend="random", cache_dir=str(tmp_path), cache_mode="off"))
    c.pick_best(INSTR, SUB, group(0))
    assert not any(tmp_path.iterdir())
    c = cached(RandomCritic(1), tmp_path, "off")
    c.pick_best(INSTR, SUB, group(0))
    assert not any(tmp_path.iterdir())


def test_cache_wraps_any_backend_and_keeps_its_name(tmp_path):
    c = cached(RandomCritic(seed=3), tmp_path)
    picks = [c.pick_best(INSTR, SUB, group(k)) for k in range(5)]
    assert c.critic_name == "random" and all("critic: random" in p.reasoning for p in picks)
    replay = cached(RandomCritic(seed=99), tmp_path, "replay")
    with pytest.raises(CacheMissError):  # another seed is another request
        replay.pick_best(INSTR, SUB, group(0))
    again = cached(RandomCritic(seed=3), tmp_path, "replay")
    assert [again.pick_best(INSTR, SUB, group(k)) for k in range(5)] == picks


def test_concurrent_writers_threads_and_processes(tmp_path):
    c = cached(RandomCritic(seed=0), tmp_path)
    with ThreadPoolExecutor(8) as pool:
        list(pool.map(lambda k: c.pick_best(INSTR, SUB, group(k % 5)), range(40)))
    code = (
        "import sys; sys.path.insert(0, sys.argv[2])\n"
        "from fake_vlm import scene\n"
        "from pwtf.vlm import CachedCritic, ResponseCache, RandomCritic\n"
        "c = CachedCritic(RandomCritic(0), ResponseCache(sys.argv[1]))\n"
        "for r in range(30):\n"
        f"    c.pick_best({INSTR!r}, {SUB!r}, [scene(i, marker=(i == r % 5)) for i in range(5)])\n"
    )
    tests_dir = str(__import__("pathlib").Path(__file__).parent)
    procs = [subprocess.Popen([sys.executable, "-c", code, str(tmp_path), tests_dir]) for _ in range(3)]
    assert all(p.wait(timeout=60) == 0 for p in procs)
    files = list(tmp_path.rglob("*"))
    jsons = [p for p in files if p.suffix == ".json"]
    assert all(p.suffix == ".json" or p.is_dir() for p in files), "temporary files left behind"
    assert len(jsons) == 5
    for p in jsons:
        assert json.loads(p.read_text())["key"] == p.stem


def test_oracle_outcome_digest_is_stable_and_distinct():
    from dataclasses import dataclass

    from pwtf.vlm.simple import outcome_digest

    @dataclass
    class State:
        position: list[float]
        arr: np.ndarray

    a = [State([0.1, 0.2], np.arange(3.0))]
    assert outcome_digest(a) == outcome_digest([State([0.1, 0.2], np.arange(3.0))])
    assert outcome_digest(a) != outcome_digest([State([0.1, 0.2000001], np.arange(3.0))])
    assert outcome_digest([object()]) != outcome_digest([object()])  # never a false hit


def test_png_compression_setting_does_not_change_the_key(make_critic_for, tmp_path):
    with FakeVLM() as server:
        a = cached(make_critic_for(server, png_compress_level=0), tmp_path).pick_best(INSTR, SUB, group(2))
        b = cached(make_critic_for(server, png_compress_level=9), tmp_path).pick_best(INSTR, SUB, group(2))
    assert a == b and len(server.received) == 1
