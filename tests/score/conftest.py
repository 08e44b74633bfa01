import shutil

import pytest

from pwtf import schemas
from pwtf.schemas import World
from pwtf.score.scripted import noop_policy, press_spacebar_policy, scripted_episode
from pwtf.tasks import get_task
from pwtf.twin.fixtures import cached_gt_twin


@pytest.fixture(scope="session")
def spacebar_twin(tmp_path_factory):
    """(world.json, twin.json) of press_spacebar seed 0 (shared by the twin/sim/plan tests)."""
    return cached_gt_twin("press_spacebar", 0, tmp_path_factory)


def _episode(spacebar_twin, root, policy_name):
    world_json, twin_json = spacebar_twin
    world = schemas.load(world_json, World)
    task = get_task(world.task)
    policy = {
        "good": press_spacebar_policy(world.goal),
        "noop": noop_policy(2),
        "empty": noop_policy(0),
    }[policy_name]
    out = root / policy_name
    scripted_episode(
        twin_json,
        out,
        policy,
        instruction=world.instruction,
        success=lambda s: task.success(s, world.goal),
    )
    # The plan stage's layout: the twin beside the episode.
    shutil.copy(twin_json, out / "twin.json")
    shutil.copytree(twin_json.parent / "objects", out / "objects")
    return out


@pytest.fixture(scope="session")
def episodes(spacebar_twin, tmp_path_factory):
    """Scripted press_spacebar episodes in the plan format: 'good' presses, 'noop' does not move
    for two steps, 'empty' has no step."""
    root = tmp_path_factory.mktemp("episodes")
    return {k: _episode(spacebar_twin, root, k) for k in ("good", "noop", "empty")}


@pytest.fixture(scope="session")
def good_out(spacebar_twin, episodes, tmp_path_factory):
    """(out_dir, metrics) of the score stage's main() on the good episode."""
    from pwtf.score.stage import main

    out = tmp_path_factory.mktemp("score") / "good"
    metrics = main(spacebar_twin[0], episodes["good"], out, {"scene": "press_spacebar_0"})
    return out, metrics
