"""The image-visibility probe against a seeing and a blind fake server."""

from __future__ import annotations

from fake_vlm import FakeVLM, Reply

from pwtf.vlm.probe import main, probe


def test_probe_passes_for_a_server_that_sees(make_critic_for, capsys):
    with FakeVLM(image_shape=(60, 80, 3)) as server:
        report = probe(make_critic_for(server), trials=4, shape=(60, 80))
        assert server.problems == []
        assert report.sees_images and report.correct == 4 and report.usage["images"] == 16
        server.image_shape = None  # the CLI sends 320x240 images
        assert main(["--base-url", server.base_url, "--model", server.model, "--trials", "2"]) == 0
    assert '"sees_images": true' in capsys.readouterr().out


def test_probe_fails_for_a_blind_server(make_critic_for):
    with FakeVLM(lambda req: Reply("Best Result: 1")) as server:
        report = probe(make_critic_for(server), trials=6, shape=(60, 80), seed=1)
    assert not report.sees_images and report.correct < 6
