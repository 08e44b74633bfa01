"""The real DVC pipeline in a temporary repository: caching and invalidation, asserted from what ran."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
SCENES = ["cucumber_basket_s0", "press_spacebar_s1"]
WORK_STAGES = ("scan", "poses")


def _have_stage(name):
    needs = {"scan": REPO / "pwtf" / "synth" / "scan.py", "poses": REPO / "pwtf" / "poses" / "export.py"}
    return (REPO / "stages" / f"{name}.py").is_file() and needs[name].is_file()


def _dvc(cwd, *args):
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env['PATH']}"
    env.pop("PWTF_ROOT", None)
    # import pwtf from the copied project, so the code DVC hashes is the code that runs
    env["PYTHONPATH"] = str(cwd)
    out = subprocess.run([sys.executable, "-m", "dvc", *args], cwd=cwd, env=env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, f"dvc {' '.join(args)} failed:\n{out.stdout}\n{out.stderr}"
    return out.stdout + out.stderr


def _ran(output):
    return sorted(set(re.findall(r"Running stage '([^']+)'", output)))


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    root = tmp_path_factory.mktemp("dvcproj")
    for item in ("dvc.yaml", "conf", "stages", "pwtf", "data/captures"):
        src = REPO / item
        if src.is_dir():
            shutil.copytree(src, root / item, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(src, root / item)
    pipeline = {"profile": "ci", "scenes": SCENES, "twin": "twin_gt",  # plan in the ground-truth twin
                # smaller than ci to keep this test quick; the chain is what is under test
                "overrides": ["scan.frames=12", "scan.arc_deg=100", "poses.keyframes.num=12"]}
    (root / "pipeline.yaml").write_text(yaml.safe_dump(pipeline))
    subprocess.run(["git", "init", "-q"], cwd=root, check=True)
    _dvc(root, "init", "-q")
    _dvc(root, "config", "core.analytics", "false")
    return root


def _targets():
    return [s for s in WORK_STAGES if _have_stage(s)]


def test_caching_and_invalidation(project):
    targets = _targets()
    if "scan" not in targets:
        pytest.skip("scan stage not present")
    # 1. first run: every stage for both scenes
    first = _ran(_dvc(project, "repro", *targets))
    expected = {f"{st}@{sc}" for st in ["config", *targets] for sc in SCENES}
    assert expected <= set(first), first

    # 2. nothing changed: nothing runs
    assert _ran(_dvc(project, "repro", *targets)) == []

    # 3. scene A's seed: only scene A's chain re-runs (config@* is the cheap resolver)
    scene_file = project / "conf" / "scene" / f"{SCENES[0]}.yaml"
    scene_file.write_text(scene_file.read_text().replace("seed: 0", "seed: 4"))
    ran = _ran(_dvc(project, "repro", *targets))
    work = [r for r in ran if not r.startswith("config@")]
    assert work == sorted(f"{st}@{SCENES[0]}" for st in targets), ran

    # 4. a key only the last stage reads, reached through interpolation in pipeline.yaml overrides
    last = targets[-1]
    pipeline = yaml.safe_load((project / "pipeline.yaml").read_text())
    key = {"scan": "scan.fps=24", "poses": "poses.sfm.seed=7"}[last]
    pipeline["overrides"].append(key)
    (project / "pipeline.yaml").write_text(yaml.safe_dump(pipeline))
    ran = _ran(_dvc(project, "repro", *targets))
    work = [r for r in ran if not r.startswith("config@")]
    assert work == sorted(f"{last}@{sc}" for sc in SCENES), ran


def test_interpolated_key_reaches_the_stage_file(tmp_path, monkeypatch):
    """resolution.width is read by scan only through `scan.width: ${resolution.width}`."""
    from pwtf.config import compose, stage_params

    a = stage_params(compose("cucumber_basket_s0", "ci"), "scan")
    b = stage_params(compose("cucumber_basket_s0", "ci", ["resolution.width=400"]), "scan")
    assert a["scan"]["width"] == 320 and b["scan"]["width"] == 400
    assert stage_params(compose("cucumber_basket_s0", "ci", ["resolution.width=400"]), "poses") == \
        stage_params(compose("cucumber_basket_s0", "ci"), "poses")


def test_end_to_end_plan_on_ground_truth_twin(project):
    """The chain through planning on one scene, in the ci profile: twin from ground truth, oracle."""
    if not (_have_stage("scan") and (REPO / "stages" / "plan.py").is_file()):
        pytest.skip("plan stage not present")
    scene = SCENES[1]  # press_spacebar
    out = _dvc(project, "repro", f"plan@{scene}")
    assert f"plan@{scene}" in _ran(out) or "didn't change" in out
    from pwtf import schemas

    episode = schemas.load(project / "data" / "episodes" / scene / "full" / "episode.json", schemas.Episode)
    assert episode.critic == "oracle" and episode.scene == scene
    assert 1 <= len(episode.steps) <= 8
    assert episode.success_in_twin, f"oracle did not press the spacebar in {len(episode.steps)} steps"
    assert (project / "data" / "episodes" / scene / "full" / "actions.json").is_file()


def test_end_to_end_score_and_results(project):
    """The plan executed in the ground-truth world; the suite's table counts the trial."""
    if not (REPO / "stages" / "score.py").is_file():
        pytest.skip("score stage not present")
    scene = SCENES[1]
    _dvc(project, "repro", f"score@{scene}", "results")
    import json

    metrics = json.loads((project / "data" / "score" / scene / "full" / "metrics.json").read_text())
    episode = json.loads((project / "data" / "episodes" / scene / "full" / "episode.json").read_text())
    assert metrics["twin_success"] == episode["success_in_twin"]
    assert isinstance(metrics["success"], bool) and 0.0 <= metrics["final_progress"] <= 1.0
    html = (project / "data" / "score" / scene / "full" / "report.html").read_text()
    assert f'data-success="{str(metrics["success"]).lower()}"' in html
    table = json.loads((project / "data" / "results" / "success_table.json").read_text())
    assert "press_spacebar" in json.dumps(table)
