"""The planner refuses a twin that lacks what the task's goal names (an object, a part such as one
bar of a xylophone, a joint) with a clear StageError (stage, the twin's file, the fix) before it
plans, instead of a KeyError in the task's progress at its first step."""

import json
import shutil

import pytest

from pwtf import schemas
from pwtf.io import StageError
from pwtf.plan.cem import small_preset
from pwtf.plan.mpc import MpcConfig, check_goal_names, goal_names, plan, role_name_map
from pwtf.sim.render import blank_render
from pwtf.twin.fixtures import cached_gt_twin

CFG = MpcConfig(max_steps=1, cem=small_preset(samples=5, iterations=1, render_size=8), context_size=8)


@pytest.fixture(scope="module")
def lowest_tune(tmp_path_factory):
    return cached_gt_twin("lowest_tune", 1, tmp_path_factory)


def _without(twin_json, out_dir, drop=(), drop_joints=()):
    """A copy of a twin folder whose twin.json lacks the objects ``drop`` and the joints
    ``drop_joints`` (what a reconstruction that never cut them out would give)."""
    shutil.copytree(twin_json.parent, out_dir)
    data = json.loads(twin_json.read_text())
    data["objects"] = [o for o in data["objects"] if o["name"] not in drop]
    for o in data["objects"]:
        o["joints"] = [j for j in o["joints"] if j["name"] not in drop_joints]
    (out_dir / "twin.json").write_text(json.dumps(data))
    return out_dir / "twin.json"


def test_the_goal_names_the_bars_and_the_joint(lowest_tune, spacebar_twin):
    world = schemas.load(lowest_tune[0], schemas.World)
    objects, joints = goal_names(world.goal, world)
    assert set(objects) == {"drum_stick", "xylophone", *(b["name"] for b in world.goal["bars"])}
    assert joints == [] and "table" not in objects
    kb = schemas.load(spacebar_twin[0], schemas.World)
    assert goal_names(kb.goal, kb) == (["keyboard"], ["keyboard/spacebar_joint"])


def test_a_twin_without_the_bars_is_a_stage_error_naming_them(lowest_tune, tmp_path):
    world_json, twin_json = lowest_tune
    world = schemas.load(world_json, schemas.World)
    bars = [b["name"] for b in world.goal["bars"]]
    full = schemas.load(twin_json, schemas.Twin)
    check_goal_names(world, full, role_name_map(world, full), twin_json)  # the full twin passes
    lacking = _without(twin_json, tmp_path / "twin", drop=bars)
    with pytest.raises(StageError) as err:
        plan(lacking, world_json, tmp_path / "ep", {"backend": "oracle"}, CFG, render_fn=blank_render)
    e = err.value
    assert e.stage == "plan" and e.path == str(lacking)
    assert world.goal["target"] in str(e) and all(b in str(e) for b in bars)
    assert "twin.build.parts" in e.fix
    assert not (tmp_path / "ep").exists()


def test_a_twin_without_the_spacebar_joint_is_a_stage_error(spacebar_twin, tmp_path):
    world_json, twin_json = spacebar_twin
    lacking = _without(twin_json, tmp_path / "twin", drop_joints=("spacebar_joint",))
    with pytest.raises(StageError, match="keyboard/spacebar_joint"):
        plan(lacking, world_json, tmp_path / "ep", {"backend": "oracle"}, CFG, render_fn=blank_render)
