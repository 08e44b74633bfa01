"""A Hydra sweep over the cached twin (README, "Planning, critics and sweeps"; issue 7 item 8):

    python stages/plan.py --multirun scene=<S> profile=ci plan.mpc.cem.samples=8,12 ...

Each job plans in the twin DVC built and cached, writes its episode, resolved config.yaml and
result.json under sweeps/<time>/<job>/ (outside DVC's outputs) and the sweep's summary.md; the twin
is read, never rebuilt, and a later `dvc repro` neither reruns anything nor deletes the sweep.
"""

from __future__ import annotations

import json
import sys

import yaml
from twin_pipeline import SCENE, dvc, handmade_project, ran, sh


def test_a_sweep_plans_in_the_cached_twin_and_writes_outside_dvc(tmp_path_factory):
    root, _ = handmade_project(tmp_path_factory)
    twin_dir = root / "data" / "twin" / SCENE
    mtimes = {p: p.stat().st_mtime_ns for p in twin_dir.rglob("*") if p.is_file()}

    out = sh(
        root,
        sys.executable,
        "stages/plan.py",
        "--multirun",
        f"scene={SCENE}",
        "profile=ci",
        "plan.mpc.max_steps=1",
        "plan.mpc.cem.iterations=1",
        "plan.mpc.cem.samples=8,12",
        "hydra.sweep.dir=sweeps/test_sweep",
    )
    sweep = root / "sweeps" / "test_sweep"
    jobs = sorted(p for p in sweep.iterdir() if p.is_dir() and (p / "result.json").is_file())
    assert [j.name for j in jobs] == ["0", "1"], out

    samples, picks = [], []
    for job in jobs:
        cfg = yaml.safe_load((job / "config.yaml").read_text())
        assert cfg["scene"]["name"] == SCENE
        samples.append(cfg["plan"]["mpc"]["cem"]["samples"])
        result = json.loads((job / "result.json").read_text())
        assert result["overrides"]["plan.mpc.cem.samples"] == str(cfg["plan"]["mpc"]["cem"]["samples"])
        assert result["steps"] == 1 and result["critic"] == "oracle"
        episode = json.loads((job / "episode" / "episode.json").read_text())
        assert episode["scene"] == SCENE
        assert episode["config"]["cem"]["samples"] == cfg["plan"]["mpc"]["cem"]["samples"]
        picks.append(len(episode["steps"][0]["cem"][0]["picks"]))  # one pick per group of samples
    assert samples == [8, 12]
    assert 0 < picks[0] < picks[1], picks  # the jobs really planned with their own settings

    summary = (sweep / "summary.md").read_text().splitlines()
    assert "plan.mpc.cem.samples" in summary[0] and len(summary) == 4, summary  # head, rule, 2 jobs

    # The cached twin was only read: same files, same DVC status, nothing reruns.
    assert {p: p.stat().st_mtime_ns for p in twin_dir.rglob("*") if p.is_file()} == mtimes
    status = dvc(root, "status", "--with-deps", f"twin@{SCENE}")
    assert "up to date" in status, status  # rendering futures wrote numba caches only (.dvcignore)
    assert ran(dvc(root, "repro", f"twin@{SCENE}")) == []
    assert (sweep / "summary.md").is_file() and len(list(sweep.glob("*/result.json"))) == 2
