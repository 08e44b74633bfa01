"""The success table: Wilson intervals, failed and missing trials counted, outputs."""

from __future__ import annotations

import json

import pytest
from PIL import Image

from pwtf.score.suite import collect, markdown, success_table, wilson_interval, write_results


@pytest.mark.parametrize(
    "s, n, lo, hi",
    [
        (5, 10, 0.2366, 0.7634),
        (0, 10, 0.0, 0.2775),
        (10, 10, 0.7225, 1.0),
        (1, 2, 0.0945, 0.9055),
        (8, 10, 0.4902, 0.9433),
    ],
)
def test_wilson_known_values(s, n, lo, hi):
    a, b = wilson_interval(s, n)
    assert a == pytest.approx(lo, abs=1e-4) and b == pytest.approx(hi, abs=1e-4)


def test_wilson_edges():
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def _trial(root, scene, method, success, reason=""):
    d = root / method / scene
    d.mkdir(parents=True)
    m = {
        "success": success,
        "final_progress": 1.0 if success else 0.2,
        "twin_success": True,
        "scene": scene,
        "task": scene.rsplit("_", 1)[0],
        "method": method,
        "reason": reason,
    }
    (d / "metrics.json").write_text(json.dumps(m))
    return d / "metrics.json"


def test_table_counts_failed_and_missing_trials(tmp_path):
    paths = [
        _trial(tmp_path, "press_spacebar_s0", "pwtf", True),
        _trial(tmp_path, "press_spacebar_s1", "pwtf", False, "criterion_not_met: never pressed"),
        _trial(tmp_path, "cucumber_basket_s0", "pwtf", True),
        _trial(tmp_path, "press_spacebar_s0", "random", False, "irreversible: 'keyboard' fell"),
    ]
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "metrics.json").write_text("{not json")
    missing = tmp_path / "pwtf" / "press_spacebar_s2" / "metrics.json"
    trials = collect(paths + [tmp_path / "broken" / "metrics.json"], expected=[missing, paths[0]])
    assert len(trials) == 6  # paths[0] listed twice counts once
    rows = {(r.task, r.method): r for r in success_table(trials)}
    ps = rows[("press_spacebar", "pwtf")]
    assert (ps.successes, ps.trials) == (1, 3)
    assert {f["scene"] for f in ps.failures} == {"press_spacebar_s1", "press_spacebar_s2"}
    assert any("missing metrics.json" in f["reason"] for f in ps.failures)
    assert ps.ci_low == pytest.approx(wilson_interval(1, 3)[0])
    assert (rows[("press_spacebar", "random")].successes, rows[("press_spacebar", "random")].trials) == (0, 1)
    assert rows[("all", "pwtf")].trials == 5  # the unreadable file counts as a failed pwtf trial
    md = markdown(success_table(trials))
    assert "1/3 (33%, 6–79%)" in md and "criterion_not_met: never pressed" in md

    out = write_results(trials, tmp_path / "results")
    data = json.loads(out["json"].read_text())
    assert data["interval"] == "wilson" and len(data["trials"]) == 6
    assert out["md"].read_text().startswith("# Success rates")
    with Image.open(out["png"]) as im:
        assert im.size[0] > 100 and im.size[1] > 100


def test_index_links_only_reports_inside_its_checkout(tmp_path):
    """A committed index (data/results/ in a git checkout) must not link into scratch folders."""
    scratch = tmp_path / "scratch"
    inside = tmp_path / "repo" / "data" / "suite"
    paths = [
        _trial(scratch, "press_spacebar_s0", "pwtf", True),
        _trial(inside, "cucumber_basket_s0", "pwtf", True),
    ]
    for p in paths:
        (p.parent / "report.html").write_text("<html></html>")
    (tmp_path / "repo" / ".git").mkdir()
    html = write_results(collect(paths), tmp_path / "repo" / "data" / "results")["html"].read_text()
    assert 'href="../suite/pwtf/cucumber_basket_s0/report.html"' in html
    assert "scratch" not in html  # the scene is listed, its report outside the checkout is not linked
    assert "press_spacebar_s0" in html
    # Outside any checkout, both reports are linked relative to the index.
    html = write_results(collect(paths), tmp_path / "results")["html"].read_text()
    assert 'href="../scratch/pwtf/press_spacebar_s0/report.html"' in html
