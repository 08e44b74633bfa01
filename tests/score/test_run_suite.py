"""The suite runner on a tiny protocol: 1 scene x 1 seed x 2 methods, a resume that reruns nothing,
a broken trial recorded as a failure with its reason, and methods that are not run or not applicable."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pwtf.score.run_suite import Group, Protocol, run, trial_specs

TINY = Protocol("tiny", (Group(("gt_twin", "random"), (0,), (0,)),), "ci")
FAST = [
    "plan.mpc.max_steps=1",
    "plan.mpc.cem.samples=5",
    "plan.mpc.cem.iterations=1",
    "plan.mpc.cem.render_size=32",
    "plan.mpc.context_size=32",
    "plan.mpc.video_view=",
    "plan.mpc.grasp_trials=false",
    "+score.fidelity=false",
    "+score.video=false",
    "+score.preview_size=0",
]
SCENE = "press_spacebar_s0"


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    root = tmp_path_factory.mktemp("suite")
    data = root / "data"  # no scan here: the world is generated from the task registry
    data.mkdir()
    kw = dict(scenes=[SCENE], overrides=FAST, data_root=data, suite_dir=root / "suite", progress=False)
    first, paths = run(TINY, out_dir=root / "results", **kw)
    return root, kw, first, paths


def test_tiny_protocol_runs_every_trial_and_writes_results(suite):
    root, _, first, paths = suite
    assert [(o.spec.method, o.status, o.cached) for o in first] == [
        ("gt_twin", "scored", False),
        ("random", "scored", False),
    ]
    for o in first:
        trial = json.loads(
            (root / "suite" / "trials" / SCENE / o.spec.method)
            .glob("seed0-*/trial.json")
            .__next__()
            .read_text()
        )
        assert trial["key"] == o.key and trial["status"] == "scored"
        assert trial["world_source"].startswith("generated")
        assert trial["config"]["plan"]["critic"]["backend"] == (
            "random" if o.spec.method == "random" else "oracle"
        )
        metrics = json.loads(
            (
                root
                / "suite"
                / "trials"
                / SCENE
                / o.spec.method
                / f"seed0-{o.key}"
                / "score"
                / "metrics.json"
            ).read_text()
        )
        assert metrics["success"] == o.success and metrics["method"] == o.spec.method
        assert trial["timings_s"]["plan"] > 0 and trial["timings_s"]["score"] > 0
    data = json.loads(paths["json"].read_text())
    assert data["protocol"] == "tiny" and data["profile"] == "ci" and data["overrides"] == FAST
    assert data["plan_settings"]["cem_samples"] == 5 and data["plan_settings"]["max_steps"] == 1
    rows = {(r["task"], r["method"]): r for r in data["rows"]}
    assert rows[("press_spacebar", "gt_twin")]["trials"] == 1
    assert set(data["stage_times_s"]) == {"gt_twin", "random"}
    assert "| press_spacebar |" in paths["md"].read_text() and paths["png"].is_file()


def test_resume_does_not_rerun(suite):
    root, kw, first, _ = suite
    stamps = {p: p.stat().st_mtime_ns for p in (root / "suite" / "trials").rglob("trial.json")}
    again, _ = run(TINY, out_dir=root / "results2", **kw)
    assert all(o.cached for o in again)
    assert [(o.key, o.success, o.reason) for o in again] == [(o.key, o.success, o.reason) for o in first]
    assert {p: p.stat().st_mtime_ns for p in (root / "suite" / "trials").rglob("trial.json")} == stamps
    # --cached-only: what is cached is reported, the rest listed as not run (nothing runs).
    listed, _ = run(TINY, seeds=[0, 1], cached_only=True, out_dir=root / "results2", **kw)
    assert [(o.spec.seed, o.status) for o in listed if o.spec.method == "gt_twin"] == [
        (0, "scored"),
        (1, "not_run"),
    ]
    assert "not run yet" in listed[-1].reason
    # --from-records: the table from the records as they ran, even after the config changed.
    rec, _ = run(TINY, records=True, out_dir=root / "results2", **dict(kw, overrides=FAST))
    assert [(o.status, o.key) for o in rec] == [("scored", o.key) for o in first]
    assert {p: p.stat().st_mtime_ns for p in (root / "suite" / "trials").rglob("trial.json")} == stamps


def test_broken_trial_is_recorded_as_failure_with_reason(suite):
    root, kw, _, _ = suite
    kw = dict(kw, overrides=FAST + ["plan.mpc.cem.samples=0"])  # CEM refuses 0 samples
    out, paths = run(TINY, methods=["gt_twin"], out_dir=root / "results3", **kw)
    (o,) = out
    assert o.status == "error" and not o.success and not o.cached
    assert o.reason.startswith("plan failed:") and "CEM" in o.reason
    data = json.loads(paths["json"].read_text())
    row = next(r for r in data["rows"] if r["method"] == "gt_twin" and r["task"] == "press_spacebar")
    assert (row["successes"], row["trials"]) == (0, 1) and "plan failed" in row["failures"][0]["reason"]
    assert "plan failed" in paths["md"].read_text()
    # A changed config is another trial; the cached ones stay as they were.
    assert len(list((root / "suite" / "trials" / SCENE / "gt_twin").glob("seed0-*"))) == 2


def test_not_run_and_not_applicable_are_listed_not_counted(suite, monkeypatch):
    root, kw, _, _ = suite
    monkeypatch.delenv("PWTF_VLM_BASE_URL", raising=False)
    out, paths = run(TINY, methods=["full", "wo_views", "openai"], out_dir=root / "results4", **kw)
    status = {o.spec.method: (o.status, o.reason) for o in out}
    assert status["full"] == ("not_run", f"no reconstructed twin, run `dvc repro twin@{SCENE}`")
    assert status["wo_views"][0] == "not_applicable" and "oracle" in status["wo_views"][1]
    assert status["openai"][0] == "not_run" and "PWTF_VLM_BASE_URL" in status["openai"][1]
    data = json.loads(paths["json"].read_text())
    assert all(r["trials"] == 0 for r in data["rows"])
    md = paths["md"].read_text()
    assert "n/a" in md and "not run" in md and "dvc repro twin@" in md


def test_protocol_sizes():
    from pwtf.score.run_suite import PROTOCOLS

    ci = trial_specs(PROTOCOLS["ci"])
    assert len(ci) == 8 * 2 and {t.scene.rsplit("_", 1)[1] for t in ci} == {"s0"}
    d = trial_specs(PROTOCOLS["default"])
    per = {m: sum(t.method == m for t in d) for m in {t.method for t in d}}
    assert per["gt_twin"] == per["full"] == 80 and per["random"] == per["wo_cem"] == 32


def test_changed_planner_code_does_not_reuse_old_trials(suite, monkeypatch):
    """A trial's key covers the code that decides its outcome, so a fix to the planner or a task
    reruns the trials instead of reporting results of the old code."""
    from pwtf.score import run_suite

    _, kw, first, _ = suite
    assert "plan" in run_suite._OUTCOME_CODE and "tasks" in run_suite._OUTCOME_CODE
    monkeypatch.setattr(run_suite, "code_digest", lambda: "0" * 64)
    again = run(TINY, out_dir=kw["suite_dir"].parent / "results-again", cached_only=True, **kw)[0]
    assert [o.status for o in again] == ["not_run", "not_run"]
    assert {o.key for o in again}.isdisjoint({o.key for o in first})


def test_rescore_rejudges_kept_episodes_without_replanning(suite, tmp_path):
    """--rescore re-executes each record's episode with the current scoring code: same code, same
    verdict; the plan is not rerun; the record says what it replaced."""
    import shutil

    root, kw, first, _ = suite
    suite_dir = tmp_path / "suite"
    shutil.copytree(kw["suite_dir"], suite_dir)
    actions = sorted(suite_dir.rglob("actions.json"))
    before = {a: a.stat().st_mtime_ns for a in actions}
    out, _ = run(TINY, **{**kw, "suite_dir": suite_dir}, out_dir=tmp_path / "results", rescore=True)
    assert [(o.spec.method, o.status, o.success) for o in out] == [
        (o.spec.method, o.status, o.success) for o in first
    ]
    assert before and {a: a.stat().st_mtime_ns for a in actions} == before
    for o in out:
        rec = json.loads((Path(o.folder) / "trial.json").read_text())
        assert rec["rescored"]["previous"]["success"] == rec["success"]
        assert len(rec["rescored"]["code_sha256"]) == 64


def test_stale_ground_truth_twin_is_exported_again(tmp_path_factory, tmp_path):
    """Issue 8 (cucumber_basket_s0): data/twin_gt/<S> exported before the scene's world.json was
    regenerated held the cucumber 3 cm and 72 degrees off; the suite planned in it. A ground-truth
    twin that does not match world.json is replaced by one the suite exports from it."""
    import shutil

    from omegaconf import OmegaConf

    from pwtf.score.run_suite import ground_truth
    from pwtf.twin.fixtures import cached_gt_twin

    world_json, twin_json = cached_gt_twin("press_spacebar", 0, tmp_path_factory)
    data = tmp_path / "data"
    shutil.copytree(world_json.parent, data / "scenes" / SCENE / "gt")
    shutil.copytree(twin_json.parent, data / "twin_gt" / SCENE)
    cfg = OmegaConf.create({"scene": {"name": SCENE}, "twin": {"gt": {}}})
    world, twin, source = ground_truth(cfg, data, tmp_path / "suite")
    assert (world, twin, source) == (
        data / "scenes" / SCENE / "gt" / "world.json",
        data / "twin_gt" / SCENE / "twin.json",
        "scan",
    )
    stale = json.loads(twin.read_text())
    kb = next(o for o in stale["objects"] if o["name"] == "keyboard")
    kb["pose"]["position"][1] += 0.03
    twin.write_text(json.dumps(stale))
    world, fresh, source = ground_truth(cfg, data, tmp_path / "suite")
    assert (
        source == "scan (twin exported by the suite)"
        and fresh.parent.parent.parent == tmp_path / "suite" / "worlds"
    )
    kb_fresh = next(o for o in json.loads(fresh.read_text())["objects"] if o["name"] == "keyboard")
    kb_world = next(o for o in json.loads(world.read_text())["objects"] if o["name"] == "keyboard")
    assert kb_fresh["pose"]["position"] == pytest.approx(kb_world["pose"]["position"], abs=1e-6)
