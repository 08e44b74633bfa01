"""Every synthetic scene names its task's objects and gives a click on each (conf/objects), and
the clicks a composed config hands the segment and twin stages lie on the objects of the world
the scan stage builds for that profile (the chessboard's squares move a synthetic layout)."""

import dataclasses
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
import trimesh
import yaml

from pwtf import schemas
from pwtf.config import CONF_DIR, available, compose, stage_params
from pwtf.io import StageError
from pwtf.segment.scene_objects import TASK_JOINTS, TASK_OBJECTS, TASK_PARTS


def _scene(path):
    data = yaml.safe_load(path.read_text())
    return data.get("scene", data)  # a capture's file is a _global_ package


def _synthetic_scenes():
    return [p for p in sorted((CONF_DIR / "scene").glob("*.yaml")) if _scene(p).get("kind") == "synthetic"]


def test_every_synthetic_scene_names_its_objects_with_a_click_each_per_layout():
    scenes = _synthetic_scenes()
    assert len(scenes) >= 40
    for path in scenes:
        task = _scene(path)["task"]
        objects = CONF_DIR / "objects" / path.name
        assert objects.is_file(), f"{path.stem}: no conf/objects/{path.name}"
        seg = yaml.safe_load(objects.read_text())["segment"]
        movable, targets, _ = TASK_OBJECTS[task]
        assert (seg["movable"], seg["targets"]) == (movable, targets), path.stem
        assert len(seg["layouts"]) >= 2, path.stem  # the default 4 cm board and ci's 5 cm board
        for key, layout in seg["layouts"].items():
            assert set(layout["points"]) == set(movable + targets), (path.stem, key)
            assert all(len(v) == 3 and 0.0 <= v[2] < 0.2 for v in layout["points"].values()), (path.stem, key)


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


def test_a_board_no_layout_was_written_for_fails_at_composition_naming_the_key():
    with pytest.raises(StageError, match="layouts"):
        compose("water_plant_s1", "ci", ["scan.board_square_m=0.06"])


def _scan_world(cfg, root: Path) -> schemas.World:
    """The world the scan stage builds for a composed config (pwtf.synth.scan.main's way)."""
    from pwtf.synth.scan import ScanConfig, coerce
    from pwtf.synth.scene import SceneConfig, generate_world

    scene = coerce(SceneConfig, cfg.scene, "scene")
    scan = coerce(ScanConfig, cfg.scan, "scan")
    if scan.board_square_m > 0:
        scene = dataclasses.replace(scene, board_square_m=float(scan.board_square_m))
    world, _ = generate_world(scene, root)
    return world


def _boxes(world: schemas.World, root: Path) -> dict[str, np.ndarray]:
    """name -> (2, 3) world-frame bounds of each object's true mesh."""
    out = {}
    for o in world.objects:
        if not o.mesh:
            continue
        v = trimesh.load(root / o.mesh, force="mesh").vertices
        R = np.array(p.getMatrixFromQuaternion(o.pose.quaternion)).reshape(3, 3)
        w = v @ R.T + np.asarray(o.pose.position)
        out[o.name] = np.stack([w.min(0), w.max(0)])
    return out


def _check_clicks(scene: str, profiles, tmp: Path) -> list[str]:
    misses, worlds = [], {}
    for profile in profiles:
        cfg = compose(scene, profile)
        board = (float(cfg.scene.board.square_m), float(cfg.scan.board_square_m))
        if board not in worlds:
            td = tmp / f"{scene}_{len(worlds)}"
            worlds[board] = (_scan_world(cfg, td), td)
        world, root = worlds[board]
        boxes = _boxes(world, root)
        seg = stage_params(cfg, "segment")["segment"]
        clicks = {n: seg["points"][n] for n in seg["movable"] + seg["targets"]}
        build = stage_params(cfg, "twin")["twin"]["build"]
        for joint in build.get("joints", {}).values():
            clicks[f"{joint['object']}/{joint['link']}"] = joint["point"]
        for name, part in build.get("parts", {}).items():  # a part's own body (a xylophone's bar)
            clicks[name] = part["point"]
        for name, point in clicks.items():
            box = boxes[name.split("/")[0]]
            if not np.all((box[0] - 0.005 <= point) & (point <= box[1] + 0.005)):
                misses.append(
                    f"{scene} {profile}: {name} click {point} outside its object {box.round(3).tolist()}"
                )
    return misses


@pytest.mark.parametrize("scene", ["water_plant_s1", "pair_shoes_s0"])
def test_clicks_lie_on_their_objects_in_every_profiles_world(tmp_path, scene):
    """The ci profile's 5 cm board moves water_plant_s1's cup 34 cm from the default layout
    (clicks of one layout for all profiles fail here; ~10 s: two layouts). pair_shoes' layouts
    changed (5aa996e) without its clicks, and its default scans failed to segment a shoe."""
    misses = _check_clicks(scene, available("profile"), tmp_path)
    assert not misses, "\n".join(misses)


@pytest.mark.slow
def test_clicks_lie_on_their_objects_in_every_scene_and_profile(tmp_path):
    """All synthetic scenes x all profiles, spacebar joint clicks too (~80 layouts, minutes)."""
    misses = []
    for path in _synthetic_scenes():
        misses += _check_clicks(path.stem, available("profile"), tmp_path)
    assert not misses, "\n".join(misses)


def test_every_joint_task_writes_its_joint_clicks():
    for path in _synthetic_scenes():
        task = _scene(path)["task"]
        layouts = yaml.safe_load((CONF_DIR / "objects" / path.name).read_text())["segment"]["layouts"]
        for layout in layouts.values():
            assert set(layout.get("joints", {})) == set(TASK_JOINTS.get(task, {})), path.stem


def test_every_parts_task_writes_a_click_per_part_per_layout():
    for path in _synthetic_scenes():
        task = _scene(path)["task"]
        data = yaml.safe_load((CONF_DIR / "objects" / path.name).read_text())
        parts = set(data.get("twin", {}).get("build", {}).get("parts", {}))
        assert bool(parts) == (task in TASK_PARTS), path.stem
        for layout in data["segment"]["layouts"].values():
            assert set(layout.get("parts", {})) == parts, path.stem


def test_lowest_tune_bars_are_parts_clicked_on_each_bar_in_every_profiles_world(tmp_path):
    """The twin gets one part per bar of the goal, named as the goal names it, clicked on that
    bar (within 5 mm of its top centre), along its length and with its measured size, in the
    world each profile's board makes (~10 s: two layouts)."""
    misses = _check_clicks("lowest_tune_s1", available("profile"), tmp_path)
    assert not misses, "\n".join(misses)
    for profile in ("ci", "default"):
        cfg = compose("lowest_tune_s1", profile)
        world = _scan_world(cfg, tmp_path / profile)
        parts = stage_params(cfg, "twin")["twin"]["build"]["parts"]
        goal, poses = world.goal, {o.name: o.pose for o in world.objects}
        assert list(parts) == [b["name"] for b in goal["bars"]] and goal["target"] in parts
        for bar in goal["bars"]:
            part = parts[bar["name"]]
            R = np.array(p.getMatrixFromQuaternion(poses[bar["name"]].quaternion)).reshape(3, 3)
            top = np.asarray(poses[bar["name"]].position) + R[:, 2] * goal["bar_half_thickness"]
            assert part["object"] == "xylophone"
            assert np.linalg.norm(np.asarray(part["point"]) - top) < 0.005, (profile, bar["name"])
            along = np.radians(part["yaw_deg"])
            assert abs(np.cos(along) * R[0, 1] + np.sin(along) * R[1, 1]) > 0.999, (profile, bar["name"])
            assert part["size"] == pytest.approx([bar["length"], 2 * goal["bar_half_width"]], abs=1e-4)
            assert part["thickness"] == pytest.approx(2 * goal["bar_half_thickness"], abs=1e-4)
