"""Issue 8: where the reconstructed twin loses more than ten points against the ground-truth
twin, the results name the stage to blame, from the stages' own metrics."""

import json

from pwtf.score.blame import reconstruction_gaps
from pwtf.score.suite import Trial, write_results

GOOD_POSES = {"center_error_mm_median": 2.0, "rotation_error_deg_median": 0.1}
GOOD_MESH = {"chamfer_mm": 2.4}
GOOD_OBJECTS = {"cucumber": {"fscore_5mm": 0.92, "centroid_error_mm": 3.7}}


def _stage_metrics(root, scene, poses=GOOD_POSES, mesh=GOOD_MESH, objects=GOOD_OBJECTS):
    for stage, data in (("poses", poses), ("mesh", mesh), ("twin_metrics", {"objects": objects})):
        (root / stage / scene).mkdir(parents=True)
        (root / stage / scene / "metrics.json").write_text(json.dumps(data))


def _pair(scene, full_ok, gt_ok, twin_ok=None, seed=0):
    task = scene.rsplit("_s", 1)[0]
    return [
        Trial(scene, task, "full", full_ok, "" if full_ok else "criterion_not_met", twin_ok, seed=seed),
        Trial(scene, task, "gt_twin", gt_ok, "", True, seed=seed),
    ]


def test_each_lost_trial_is_blamed_on_the_first_stage_that_missed(tmp_path):
    root = tmp_path / "data"
    _stage_metrics(root, "cucumber_basket_s0", mesh={"chamfer_mm": 7.9})
    _stage_metrics(
        root,
        "cucumber_basket_s1",
        poses={"center_error_mm_median": 9.0, "rotation_error_deg_median": 0.1},
        mesh={"chamfer_mm": 8.0},
    )
    _stage_metrics(
        root, "cucumber_basket_s2", objects={"cucumber": {"fscore_5mm": 0.38, "centroid_error_mm": 14.0}}
    )
    _stage_metrics(root, "cucumber_basket_s3")
    _stage_metrics(root, "cucumber_basket_s4")
    trials = (
        _pair("cucumber_basket_s0", False, True)
        + _pair("cucumber_basket_s1", False, True)
        + _pair("cucumber_basket_s2", False, True)
        + _pair("cucumber_basket_s3", False, True, twin_ok=True)
        + _pair("cucumber_basket_s4", False, True, twin_ok=False)
        + _pair("press_spacebar_s0", True, True)
    )
    gaps = {g.task: g for g in reconstruction_gaps(trials, root)}
    cuc = gaps["cucumber_basket"]
    assert (cuc.full, cuc.gt_twin, cuc.gap) == ("0/5", "5/5", 1.0)
    stages = {b.scene: b.stage for b in cuc.trials}
    assert stages == {
        "cucumber_basket_s0": "mesh",
        "cucumber_basket_s1": "poses",  # poses missed too: the first stage in the chain is blamed
        "cucumber_basket_s2": "segmentation",
        "cucumber_basket_s3": "physics",  # every stage fine, won in the twin, lost in the real world
        "cucumber_basket_s4": "planning",
    }
    assert cuc.blamed == {"mesh": 1, "poses": 1, "segmentation": 1, "physics": 1, "planning": 1}
    s1 = next(b for b in cuc.trials if b.scene == "cucumber_basket_s1")
    assert any("mesh.chamfer_mm 8" in m for m in s1.misses)  # every miss is listed
    assert gaps["press_spacebar"].gap == 0.0 and not gaps["press_spacebar"].trials


def test_missing_stage_metrics_are_misses_and_the_table_shows_the_blame(tmp_path):
    root = tmp_path / "data"  # no metrics written at all
    trials = _pair("clean_up_s0", False, True) + _pair("clean_up_s1", True, True)
    (gap,) = reconstruction_gaps(trials, root)
    assert gap.gap == 0.5 and gap.trials[0].stage == "poses"
    out = write_results(trials, tmp_path / "results", data_root=root)
    md = out["md"].read_text()
    assert "Where reconstruction costs" in md and "| clean_up | 1/2 | 2/2 | +0.50 | poses 1 |" in md
    saved = json.loads(out["json"].read_text())
    assert saved["reconstruction_gaps"][0]["blamed"] == {"poses": 1}
    # Without data_root (the old call) nothing is blamed and the table is unchanged.
    plain = write_results(trials, tmp_path / "plain")
    assert "Where reconstruction costs" not in plain["md"].read_text()


def test_a_flat_object_is_judged_by_its_segmented_surface(tmp_path):
    """clean_up's spill is flat: twin_metrics has no closed-solid F-score for it, which counted as
    a missing metric and blamed segmentation for every lost clean_up trial."""
    root = tmp_path / "data"
    spill = {"flat": True, "fscore_5mm_segmented_surface": 0.99, "centroid_error_mm": 0.5}
    sponge = {"fscore_5mm": 0.99, "centroid_error_mm": 0.9}
    _stage_metrics(root, "clean_up_s0", objects={"spill": spill, "sponge": sponge})
    _stage_metrics(
        root,
        "clean_up_s1",
        objects={"spill": {**spill, "fscore_5mm_segmented_surface": 0.4}, "sponge": sponge},
    )
    trials = _pair("clean_up_s0", False, True, twin_ok=True) + _pair("clean_up_s1", False, True, twin_ok=True)
    (gap,) = reconstruction_gaps(trials, root)
    stages = {b.scene: b.stage for b in gap.trials}
    assert stages == {"clean_up_s0": "physics", "clean_up_s1": "segmentation"}
