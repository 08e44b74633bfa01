"""Sharing a twin through a real DVC remote (a local folder): push from the project that built it;
a fresh clone with an empty cache pulls the scene's twin and plans in it, and no other stage runs.

The documented commands (README, "Pull a shared twin and plan in it"):

    dvc pull data/twin/<S> data/config/<S>/plan.yaml data/scenes/<S>/gt/world.json data/scenes/<S>/scene.json
    dvc repro --single-item plan@<S>
"""

import json
import os
import subprocess
import sys

import pytest
from twin_pipeline import SCENE, dvc, handmade_project, ran, sh, twin_project

PULL = [
    f"data/twin/{SCENE}",
    f"data/config/{SCENE}/plan.yaml",
    f"data/scenes/{SCENE}/gt/world.json",
    f"data/scenes/{SCENE}/scene.json",
]


def _share(root, tmp_path):
    """Push the project to a local remote; clone it (git) with an empty DVC cache."""
    remote = tmp_path / "remote"
    dvc(root, "remote", "add", "-f", "-d", "shared", str(remote))
    sh(root, "git", "add", "-A")
    sh(root, "git", "commit", "-q", "-m", "pipeline run", "--allow-empty")
    dvc(root, "push")
    clone = tmp_path / "clone"
    sh(tmp_path, "git", "clone", "-q", str(root), str(clone))
    assert not (clone / ".dvc" / "cache").exists() or not any((clone / ".dvc" / "cache").rglob("*.*"))
    assert not (clone / "data" / "twin" / SCENE).exists()
    return clone


def _round_trip(root, tmp_path):
    clone = _share(root, tmp_path)
    dvc(clone, "pull", *PULL)
    twin_dir = clone / "data" / "twin" / SCENE
    assert (twin_dir / "twin.json").is_file()
    mtimes = {p: p.stat().st_mtime_ns for p in twin_dir.rglob("*") if p.is_file()}
    # The pulled twin loads as it is (URDF paths relative to twin.json).
    code = (
        f"from pwtf.twin.load import load; tw = load({str(twin_dir / 'twin.json')!r}); "
        "print(sorted(tw.bodies)); tw.close()"
    )
    env = dict(os.environ, PYTHONPATH=str(clone))
    bodies = subprocess.run([sys.executable, "-c", code], cwd=clone, env=env, capture_output=True, text=True)
    assert bodies.returncode == 0, bodies.stderr
    assert "cucumber" in bodies.stdout and "basket" in bodies.stdout
    # The documented planning command: only plan runs.
    out = dvc(clone, "repro", "--single-item", f"plan@{SCENE}")
    assert ran(out) == [f"plan@{SCENE}"], out
    assert {p: p.stat().st_mtime_ns for p in twin_dir.rglob("*") if p.is_file()} == mtimes
    # Nothing else was pulled or rebuilt: no scan, poses, splats, mesh or segmentation here.
    for folder in ("poses", "splat", "mesh", "segment", "twin_metrics"):
        assert not (clone / "data" / folder / SCENE).exists(), folder
    assert not (clone / "data" / "scenes" / SCENE / "scan.mp4").exists()
    episode = json.loads((clone / "data" / "episodes" / SCENE / "full" / "episode.json").read_text())
    assert episode["scene"] == SCENE and len(episode["steps"]) >= 1
    # Again: nothing runs; the lock now records plan's run in the clone.
    assert ran(dvc(clone, "repro", "--single-item", f"plan@{SCENE}")) == []
    return clone, episode


def test_pull_a_shared_twin_and_plan_in_it(tmp_path, tmp_path_factory):
    root, _ = handmade_project(tmp_path_factory)
    _round_trip(root, tmp_path)


@pytest.mark.slow
def test_pull_a_shared_twin_of_the_real_chain_and_plan_in_it(tmp_path, tmp_path_factory):
    root, _ = twin_project(tmp_path_factory)
    _round_trip(root, tmp_path)
