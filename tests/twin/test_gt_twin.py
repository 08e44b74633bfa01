"""Ground-truth twin export and loading."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pwtf import schemas
from pwtf.io import StageError
from pwtf.schemas import Twin, World
from pwtf.tasks.state import capture
from pwtf.twin.load import load


def test_export_is_self_contained_and_estimates_physics(cucumber_twin, tmp_path):
    world_json, twin_json = cucumber_twin
    world = schemas.load(world_json, World)
    twin = schemas.load(twin_json, Twin)
    assert twin.source == "ground_truth"
    assert [v.name for v in twin.views] == ["front", "left", "right", "top"]
    assert all(v.width == v.height == 256 for v in twin.views)
    truth = {o.name: o for o in world.objects}
    for o in twin.objects:
        assert not o.urdf.startswith("/")
        assert (twin_json.parent / o.urdf).is_file()
        assert o.pose.position == truth[o.name].pose.position
        if o.movable:
            # Estimated from geometry, not copied: near the truth but not equal to it.
            assert o.mass != truth[o.name].physics.mass
            assert 0.3 < o.mass / truth[o.name].physics.mass < 3.0
            assert o.lateral_friction == 0.9
    # Views look at the workspace: the optical axis points towards the objects.
    centre = np.mean([o.pose.position for o in twin.objects if o.role not in ("table", "board")], axis=0)
    for v in twin.views:
        c2w = np.array(v.c2w)
        to_centre = centre - c2w[:3, 3]
        assert np.dot(c2w[:3, 2], to_centre / np.linalg.norm(to_centre)) > 0.95


def test_copied_twin_loads_and_settles_in_place(spacebar_twin, tmp_path):
    _, twin_json = spacebar_twin
    copy = tmp_path / "moved"
    shutil.copytree(twin_json.parent, copy)
    tw = load(copy / "twin.json")
    try:
        state = capture(tw.lw)
        for o in tw.twin.objects:
            err = np.linalg.norm(np.array(state.objects[o.name].position) - o.pose.position)
            assert err < 0.002, (o.name, err)
        assert "keyboard/spacebar_joint" in state.joints
        assert tw.lw.springs, "the spacebar spring is applied"
        assert state.robot is not None and tw.robot is not None
        assert set(tw.bodies) == {o.name for o in tw.twin.objects}
    finally:
        tw.close()


def test_load_errors(tmp_path, spacebar_twin):
    with pytest.raises(StageError, match="missing"):
        load(tmp_path / "nope" / "twin.json")
    data = json.loads(spacebar_twin[1].read_text())
    data["version"] = 99
    bad = tmp_path / "twin.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(StageError, match="version"):
        load(bad)
