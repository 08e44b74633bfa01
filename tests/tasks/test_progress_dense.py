"""Progress is dense from the robot's home pose (the oracle planner needs a slope, not a plateau)
and staged: holding the object scores above any approach."""

from __future__ import annotations

import copy

import numpy as np
import pybullet as p
import pytest

from pwtf.synth import world as W
from pwtf.synth.scene import SceneConfig, generate_world
from pwtf.tasks import get_task, known_tasks
from pwtf.tasks.state import Contact, capture


def _main_object(goal: dict) -> str:
    if "pairs" in goal:
        return goal["pairs"][0]["right"]
    return goal.get("stick") or goal["object"]


@pytest.fixture(scope="module")
def starts(tmp_path_factory):
    """task -> (goal, state at the start with the robot at home), seed 0."""
    out = {}
    for task in known_tasks():
        root = tmp_path_factory.mktemp(task)
        generate_world(SceneConfig(task=task, seed=0, distractors=0), root)
        cid = W.new_client()
        try:
            lw = W.build_world(root / "world.json", cid, robot=True)
            out[task] = (lw.world.goal, capture(lw))
            lw.robot.close()
        finally:
            p.disconnect(cid)
    return out


@pytest.mark.parametrize("task", sorted(known_tasks()))
def test_progress_rises_as_the_gripper_approaches_from_home(starts, task):
    t = get_task(task)
    goal, start = starts[task]
    ee = np.asarray(start.robot.ee_position)
    obj = np.asarray(start.objects[_main_object(goal)].position) + [0.0, 0.0, 0.1]
    values = []
    for frac in (0.0, 0.5, 0.9):
        st = copy.deepcopy(start)
        st.robot.ee_position = (ee + frac * (obj - ee)).tolist()
        values.append(t.progress(st, goal))
    assert values[0] < values[1] < values[2] < 1.0, values


@pytest.mark.parametrize(
    "task", ["cucumber_basket", "water_plant", "play_drum", "lowest_tune", "clean_up", "unplug_charger"]
)
def test_holding_scores_above_any_approach(starts, task):
    t = get_task(task)
    goal, start = starts[task]
    name = _main_object(goal)
    near = copy.deepcopy(start)
    near.robot = None  # no robot reading: only the contact decides
    held = copy.deepcopy(near)
    held.contacts.append(Contact(*sorted((name, "robot")), 10.0, 0.0))
    assert t.progress(held, goal) > 0.25 >= t.progress(near, goal)
    assert not t.success(held, goal) and t.progress(held, goal) < 1.0


@pytest.mark.parametrize("task", sorted(known_tasks()))
def test_oracle_subtasks_follow_the_stages(starts, task):
    """The oracle's subtasks are the progress stages: the grasp at the start, the next stage
    once the object (for pair_shoes, a shoe of the first pair) is held."""
    t = get_task(task)
    goal, start = starts[task]
    subtasks = t.subtasks(goal)
    assert t.current_subtask(start, goal) == 0
    if task == "press_spacebar":  # one stage: the instruction alone
        assert subtasks == []
        return
    assert len(subtasks) == (4 if task == "pair_shoes" else 2) and len(set(subtasks)) == len(subtasks)
    assert subtasks[0].startswith("grasp")
    held = copy.deepcopy(start)
    held.robot = None  # no robot reading: only the contact decides
    names = [goal["pairs"][0]["left"], goal["pairs"][0]["right"]] if "pairs" in goal else [_main_object(goal)]
    held.contacts += [Contact(*sorted((n, "robot")), 10.0, 0.0) for n in names]
    assert t.current_subtask(held, goal) == 1
