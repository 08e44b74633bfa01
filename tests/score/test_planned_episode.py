"""End to end: an episode planned by pwtf.plan.mpc (oracle critic) executed in the ground truth."""

from __future__ import annotations

import json

import pytest

from pwtf.plan.cem import CemConfig
from pwtf.plan.mpc import MpcConfig, plan
from pwtf.score.stage import main
from pwtf.sim.render import blank_render


def _plan(spacebar_twin, out, max_steps, cem):
    world_json, twin_json = spacebar_twin
    return plan(
        twin_json,
        world_json,
        out,
        {"backend": "oracle"},
        MpcConfig(max_steps=max_steps, cem=cem),
        render_fn=blank_render,
    )


def test_short_planned_episode_is_scored(spacebar_twin, tmp_path):
    """Two tiny CEM steps: does not press yet; scored as a failure with the twin's verdict beside."""
    ep = _plan(spacebar_twin, tmp_path / "ep", 2, CemConfig(samples=5, iterations=1, render_size=8))
    m = main(
        spacebar_twin[0],
        tmp_path / "ep",
        tmp_path / "score",
        {"twin_json": str(spacebar_twin[1]), "video_every": 16, "fidelity_size": 64},
    )
    assert m["steps_executed"] == 2 and m["rows_executed"] == m["rows_total"] > 0
    assert m["twin_success"] == ep.success_in_twin == m["episode_success_in_twin"]
    assert m["success"] is False and m["reason"].startswith("criterion_not_met")
    assert m["method"] == "pwtf" and m["critic"] == "oracle"
    assert json.loads((tmp_path / "score" / "metrics.json").read_text())["success"] is False
    # The planner's states are compact (a 30-step episode must stay under 50 MB) ...
    states = tmp_path / "ep" / "states"
    assert sorted(f.name for f in states.iterdir()) == [f"state_00{k}.json" for k in range(3)]
    assert max(f.stat().st_size for f in states.iterdir()) < 8_000
    # ... and the twin side restores them: its progress is the planner's.
    assert m["twin_source"] == "states"
    planned = [
        a["progress_in_twin"] for a in json.loads((tmp_path / "ep" / "actions.json").read_text())["actions"]
    ]
    scored = [s["twin_progress"] for s in m["fidelity"]["per_step"]]
    assert scored == pytest.approx(planned, abs=1e-6)


@pytest.mark.slow
def test_oracle_episode_succeeds_in_world(spacebar_twin, tmp_path):
    """The oracle presses the spacebar in the twin (10 steps x 30 samples x 3 iterations); the same
    joint trajectory presses it in the ground-truth world."""
    ep = _plan(spacebar_twin, tmp_path / "ep", 10, CemConfig(samples=30, iterations=3, render_size=8))
    assert ep.success_in_twin
    m = main(spacebar_twin[0], tmp_path / "ep", tmp_path / "score", {"twin_json": str(spacebar_twin[1])})
    assert m["twin_success"] is True
    assert m["success"] is True, m["reason"]
    assert m["fidelity"]["psnr_mean"] > 30
