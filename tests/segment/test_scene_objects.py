"""Every synthetic scene names its task's objects and gives a click on each (conf/objects)."""

import yaml

from pwtf.config import CONF_DIR, compose, stage_params
from pwtf.segment.scene_objects import TASK_OBJECTS


def _scene(path):
    data = yaml.safe_load(path.read_text())
    return data.get("scene", data)  # a capture's file is a _global_ package


def test_every_synthetic_scene_names_its_objects_with_a_click_each():
    scenes = [p for p in sorted((CONF_DIR / "scene").glob("*.yaml")) if _scene(p).get("kind") == "synthetic"]
    assert len(scenes) >= 40
    for path in scenes:
        task = _scene(path)["task"]
        objects = CONF_DIR / "objects" / path.name
        assert objects.is_file(), f"{path.stem}: no conf/objects/{path.name}"
        seg = yaml.safe_load(objects.read_text())["segment"]
        movable, targets, _ = TASK_OBJECTS[task]
        assert (seg["movable"], seg["targets"]) == (movable, targets), path.stem
        assert set(seg["points"]) == set(movable + targets), path.stem
        assert all(len(v) == 3 and 0.0 <= v[2] < 0.2 for v in seg["points"].values()), path.stem


def test_the_names_reach_the_segment_stage_and_static_targets_the_twin():
    cfg = compose("play_drum_s2", "ci")
    seg = stage_params(cfg, "segment")["segment"]
    assert seg["movable"] == ["drum_stick"] and seg["targets"] == ["drum"] and "drum" in seg["points"]
    assert stage_params(cfg, "twin")["twin"]["build"]["static"] == ["drum"]
    assert compose("kermit_capture", "ci").segment.movable == []  # a capture names its own


def test_materials_reach_both_twins_and_the_spacebar_joint_the_reconstruction():
    cfg = compose("play_drum_s2", "ci")
    assert stage_params(cfg, "twin")["twin"]["build"]["materials"] == {"drum_stick": "wood"}
    assert stage_params(cfg, "twin_gt")["twin"]["gt"]["materials"] == {"drum_stick": "wood"}
    joints = stage_params(compose("press_spacebar_s1", "ci"), "twin")["twin"]["build"]["joints"]
    key = joints["spacebar_joint"]
    assert key["object"] == "keyboard" and key["link"] == "spacebar" and key["type"] == "prismatic"
    assert len(key["point"]) == 3 and 0.02 < key["point"][2] < 0.05  # on the key's top
