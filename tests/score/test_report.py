"""HTML reports: self-contained, open in headless Chromium without errors, verdict = metrics.json."""

from __future__ import annotations

import json
import os
from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image
from score_browser import chromium, probe_report

from pwtf.score.report import ReportConfig, scene_report, write_index
from pwtf.score.suite import collect, write_results

NO_CHROMIUM = "headless Chromium not found: install it with `apt-get install -y chromium`"


@pytest.fixture(scope="module")
def browser():
    if chromium() is None:
        pytest.skip(NO_CHROMIUM)


def test_report_is_self_contained(good_out):
    out, m = good_out
    text = (out / "report.html").read_text()
    assert 'id="verdict"' in text and 'data-success="true"' in text
    assert "http://" not in text and "https://" not in text and "<script" not in text
    assert (out / "report.html").stat().st_size < 20_000_000
    assert 'type="video/mp4"' in text


def test_report_opens_in_chromium(browser, good_out):
    out, m = good_out
    res = probe_report(out / "report.html")
    assert res["errors"] == [] and res["console_errors"] == [], res
    assert res["images"] >= 2 * m["steps_executed"] and res["broken"] == [], res
    assert res["verdict"] == {"success": "true", "twin": "true", "critic": "true"}
    expected = {"true" if m["success"] else "false", "true" if m["twin_success"] else "false"}
    assert {res["verdict"]["success"], res["verdict"]["twin"]} == expected
    assert res["video"] is not None and res["video"]["error"] is None


def test_probe_detects_broken_images(browser, tmp_path):
    page = tmp_path / "bad.html"
    page.write_text(
        '<!DOCTYPE html><html><head><link rel="icon" href="data:,"></head><body>'
        '<div id="verdict" data-success="false"></div>'
        '<img alt="broken" src="data:image/png;base64,AAAA"></body></html>'
    )
    res = probe_report(page)
    assert res["broken"] == ["broken"] and res["verdict"]["success"] == "false"


def _fake_result(size=32):
    img = np.zeros((size, size, 3), np.uint8)
    img[8:20, 8:20] = 200
    return SimpleNamespace(
        previews={"twin": img, "world": img},
        images=[{"step": 0, "twin": img, "world": img}],
        frames=[img] * 4,
        video_view="front",
    )


def _metrics(success=False):
    return {
        "success": success,
        "twin_success": True,
        "critic_verdict": None,
        "final_progress": 0.3,
        "reason": "criterion_not_met: test",
        "scene": "press_spacebar_s0",
        "task": "press_spacebar",
        "fidelity": {
            "psnr_mean": 30.0,
            "iou_mean": 0.8,
            "per_step": [
                {
                    "step": 0,
                    "subtask": "press",
                    "view": "front",
                    "success": False,
                    "twin_success": True,
                    "progress": 0.3,
                    "twin_progress": 1.0,
                    "psnr": 30.0,
                    "iou": {"keyboard": 0.8},
                }
            ],
        },
    }


def test_report_embeds_present_stage_outputs_and_notes_missing_ones(tmp_path):
    root = tmp_path / "data"
    scene = "press_spacebar_s0"
    (root / "scenes" / scene).mkdir(parents=True)
    Image.fromarray(np.full((20, 30, 3), 90, np.uint8)).save(root / "scenes" / scene / "contact_sheet.png")
    (root / "poses" / scene).mkdir(parents=True)
    (root / "poses" / scene / "metrics.json").write_text(
        json.dumps({"registered": 30, "total": 30, "nested": {"a": 1.5}})
    )
    (root / "splat" / scene).mkdir(parents=True)
    Image.fromarray(np.full((16, 16, 3), 40, np.uint8)).save(root / "splat" / scene / "render_front.png")
    ep = tmp_path / "ep" / "images"
    ep.mkdir(parents=True)
    Image.fromarray(np.full((16, 16, 3), 10, np.uint8)).save(ep / "step_000_grid.png")
    text = scene_report(_fake_result(), _metrics(), data_root=root, episode_dir=tmp_path / "ep")
    assert "scan contact sheet" in text and "render_front.png" in text and "step_000_grid.png" in text
    assert "<th>nested.a</th><td>1.5</td>" in text
    assert "no mesh metrics.json" in text and "no segment metrics.json" in text
    assert 'data-success="false"' in text and 'data-critic-verdict="none"' in text
    # Without a data folder every stage is a note, and nothing breaks.
    assert "no poses metrics.json" in scene_report(_fake_result(), _metrics(True))
    # Over the media budget: media are left out with a note.
    small = scene_report(_fake_result(), _metrics(), cfg=ReportConfig(max_bytes=200))
    assert "left out" in small and "report size limit" in small


def test_index_page_opens_in_chromium(browser, tmp_path, good_out):
    out, _ = good_out
    (tmp_path / "failed").mkdir()
    (tmp_path / "failed" / "metrics.json").write_text(
        json.dumps(
            {
                "success": False,
                "scene": "press_spacebar_s1",
                "task": "press_spacebar",
                "method": "scripted",
                "reason": "criterion_not_met: x",
            }
        )
    )
    trials = collect([out / "metrics.json", tmp_path / "failed" / "metrics.json"])
    res = write_results(trials, tmp_path / "results")
    page = res["html"]
    text = page.read_text()
    assert 'data-successes="1" data-trials="2"' in text
    # The good trial's report is linked relative to the results folder; the failed one has none.
    assert f'href="{os.path.relpath(out / "report.html", tmp_path / "results")}"' in text
    probe = probe_report(page)
    assert probe["errors"] == [] and probe["broken"] == [] and probe["images"] == 1, probe
    # write_index with an explicit scene -> link map works too.
    other = write_index(trials, tmp_path / "index2.html", {"press_spacebar_s1": "x.html"}, res["png"])
    assert 'href="x.html"' in other.read_text()
