"""Compact states (pwtf.sim.state): a few KB whatever the twin's static meshes, restored exactly,
rollouts from them reproducible, and the planner's older .bullet(.gz) states still read (issue 7)."""

from __future__ import annotations

import gzip
import json
import shutil

import numpy as np
import pybullet as p
import pytest

from pwtf.io import StageError
from pwtf.sim.actions import execute
from pwtf.sim.pool import (
    SerialRunner,
    episode_state_file,
    restore_state_file,
    results_equal,
    save_state_file,
)
from pwtf.sim.state import capture_state
from pwtf.tasks.state import capture
from pwtf.twin.load import load
from pwtf.twin.reconstruct import object_urdf

PUSH = [0.03, 0.05, -0.1, 0.0, 0.0, 0.2, 0.0]


def _dynamic(tw) -> np.ndarray:
    """Every body's base pose and velocity and every joint's position and velocity, as read back."""
    out = []
    for body in range(p.getNumBodies(physicsClientId=tw.client)):
        b = p.getBodyUniqueId(body, physicsClientId=tw.client)
        n = p.getNumJoints(b, physicsClientId=tw.client)
        joints = p.getJointStatesMultiDof(b, list(range(n)), physicsClientId=tw.client) if n else []
        pos, quat = p.getBasePositionAndOrientation(b, physicsClientId=tw.client)
        lin, ang = p.getBaseVelocity(b, physicsClientId=tw.client)
        out += [*pos, *quat, *lin, *ang] + [v for s in joints for v in (*s[0], *s[1])]
    return np.asarray(out)


def _moved(tw) -> None:
    """The arm pushed into the scene and still moving: objects, joints and velocities off rest."""
    execute(tw, None, PUSH)
    tw.lw.step(3)


@pytest.fixture(scope="module")
def big_mesh_twin(cucumber_twin, tmp_path_factory):
    """The cucumber twin plus a static object whose concave collision mesh has ~50k faces (a
    reconstructed background's size), beside the scene."""
    from heightfield_mesh import heightfield_mesh

    root = tmp_path_factory.mktemp("bigmesh") / "twin"
    shutil.copytree(cucumber_twin[1].parent, root)
    mesh = heightfield_mesh([(0.05, 0.10, -0.05, 0.05, 0.02)], step=0.0015)
    folder = root / "objects" / "bumps"
    folder.mkdir()
    mesh.export(folder / "collision.obj")
    mesh.export(folder / "visual.obj")
    (folder / "bumps.urdf").write_text(
        object_urdf("bumps", 0.0, np.zeros(3), [0.6, 0.6, 0.6, 1.0], concave=True)
    )
    twin = json.loads((root / "twin.json").read_text())
    static = next(o for o in twin["objects"] if not o["movable"])
    bumps = dict(static, name="bumps", role="", urdf="objects/bumps/bumps.urdf")
    bumps["pose"] = {"position": [0.1, 0.45, 0.0], "quaternion": [0.0, 0.0, 0.0, 1.0]}
    twin["objects"].append(bumps)
    (root / "twin.json").write_text(json.dumps(twin))
    return root / "twin.json", len(mesh.faces)


def test_a_compact_state_of_a_big_mesh_twin_is_small_and_restores_exactly(big_mesh_twin, tmp_path):
    twin_json, faces = big_mesh_twin
    assert faces > 50_000
    tw = load(twin_json)
    try:
        _moved(tw)
        small = save_state_file(tw, tmp_path / "s.json")
        bullet = save_state_file(tw, tmp_path / "s.bullet")
        want = _dynamic(tw)
        want_scene = capture(tw.lw).to_dict()
    finally:
        tw.close()
    # The mesh is serialised into every .bullet state, never into a compact one.
    assert small.stat().st_size < 4_000, small.stat().st_size
    assert len(gzip.compress(bullet.read_bytes())) > 100 * small.stat().st_size
    other = load(twin_json)  # another client, as the score stage or a worker has
    try:
        execute(other, None, [-0.05, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0])  # a history first
        restore_state_file(other, small)
        # Poses, velocities, joints, fingers: as saved (pybullet renormalises a quaternion it is
        # given: 1e-16 off).
        got = _dynamic(other)
        assert got.shape == want.shape and np.abs(got - want).max() < 1e-12
        assert np.abs(want).max() > 0.1  # a test of something
        p.performCollisionDetection(physicsClientId=other.client)
        got = capture(other.lw).to_dict()
        assert got["objects"] == want_scene["objects"] and got["robot"] == want_scene["robot"]
    finally:
        other.close()


def test_rollouts_from_a_compact_state_are_reproducible_and_close_to_bullet_ones(cucumber_twin, tmp_path):
    """Two fresh runners restoring a compact state give identical rollouts; a .bullet restore of the
    same state (which also brings back pybullet's contact caches) ends within millimetres."""
    twin_json = cucumber_twin[1]
    tw = load(twin_json)
    try:
        _moved(tw)
        small = save_state_file(tw, tmp_path / "s.json")
        bullet = save_state_file(tw, tmp_path / "s.bullet")
    finally:
        tw.close()
    rng = np.random.default_rng(1)
    actions = np.c_[rng.uniform(-0.08, 0.08, (6, 3)), np.zeros((6, 3)), np.zeros(6)]
    runs = []
    for _ in range(2):
        with SerialRunner(twin_json) as runner:
            runs.append(runner.run(small, actions) + runner.run(small, actions[:2]))
        with SerialRunner(twin_json) as runner:
            runs.append(runner.run(bullet, actions))
    assert results_equal(runs[0], runs[2])
    assert results_equal(runs[0][6:], runs[0][:2])  # the runner's snapshot: same start every time
    for a, b in zip(runs[0], runs[1]):
        for name, o in a.state.objects.items():
            assert np.linalg.norm(np.subtract(o.position, b.state.objects[name].position)) < 5e-3


def test_break_away_joints_travel_in_the_compact_state(tmp_path_factory, tmp_path):
    from pwtf.twin.fixtures import cached_gt_twin

    twin_json = cached_gt_twin("unplug_charger", 0, tmp_path_factory)[1]
    tw = load(twin_json)
    try:
        ((key, b),) = tw.lw.breakables.items()
        assert b.connected
        plugged = save_state_file(tw, tmp_path / "plugged.json")
        b.disconnect(tw.client)
        b.broke_at = 7
        unplugged = save_state_file(tw, tmp_path / "unplugged.json")  # same poses, joint broken
    finally:
        tw.close()
    assert not (tmp_path / "plugged.json.joints.json").exists()  # inside the one file
    other = load(twin_json)
    try:
        ob = other.lw.breakables[key]
        restore_state_file(other, unplugged)
        assert not ob.connected and ob.broke_at == 7
        restore_state_file(other, plugged)
        assert ob.connected and ob.broke_at is None
    finally:
        other.close()


def test_a_state_of_another_twin_is_refused_with_the_fix(cucumber_twin, spacebar_twin, tmp_path):
    tw = load(spacebar_twin[1])
    try:
        state = save_state_file(tw, tmp_path / "s.json")
    finally:
        tw.close()
    other = load(cucumber_twin[1])
    try:
        with pytest.raises(StageError, match="twin it was saved from"):
            restore_state_file(other, state)
        data = capture_state(other.lw)
        data["version"] = 99
        (tmp_path / "v.json").write_text(json.dumps(data))
        with pytest.raises(StageError, match="re-run the plan stage"):
            restore_state_file(other, tmp_path / "v.json")
    finally:
        other.close()


def test_an_episode_planned_with_bullet_states_still_reads(cucumber_twin, tmp_path):
    twin_json = cucumber_twin[1]
    states = tmp_path / "states"
    tw = load(twin_json)
    try:
        _moved(tw)
        old = save_state_file(tw, states / "state_001.bullet")
        raw = old.read_bytes()
        with gzip.open(states / "state_001.bullet.gz", "wb") as f:  # as planners before did
            f.write(raw)
        old.unlink()
        want = capture(tw.lw).to_dict()["objects"]
    finally:
        tw.close()
    assert episode_state_file(states, 1) == states / "state_001.bullet"
    assert episode_state_file(states, 2) == states / "state_002.json"  # missing: named as written now
    other = load(twin_json)
    try:
        restore_state_file(other, episode_state_file(states, 1))
        got = capture(other.lw).to_dict()["objects"]
        for name, o in want.items():
            assert np.allclose(got[name]["position"], o["position"], atol=1e-9)
    finally:
        other.close()
