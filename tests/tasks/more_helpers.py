"""Shared fixtures for the per-task test files of the tool-use and rearrangement tasks."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from pwtf.synth import world as W
from pwtf.synth.scene import SceneConfig, generate_world
from pwtf.tasks import get_task
from pwtf.tasks.state import Contact, capture

SEEDS = range(5)


def small_textures(monkeypatch) -> None:
    """Textures at 256 px at most: generation is ~3x faster.

    Smaller textures draw fewer random numbers, so each seed's stream shifts: these layouts and
    physics differ from the full-size worlds of the same seed (still five seeded layouts).
    """
    from pwtf.synth import objects_more, textures

    real = textures.make_texture

    def small(rng, size=512, *args, **kw):
        kw["shapes"] = min(kw.get("shapes", 120), 120)
        return real(rng, min(size, 256), *args, **kw)

    monkeypatch.setattr(W, "make_texture", small)
    monkeypatch.setattr(objects_more, "make_texture", small)


def make_worlds(task: str, tmp_path_factory, seeds=SEEDS) -> dict:
    """seed -> (world folder, settle stats); odd seeds get a distractor."""
    out = {}
    with pytest.MonkeyPatch.context() as mp:
        small_textures(mp)
        for seed in seeds:
            root = tmp_path_factory.mktemp(f"{task}_{seed}")
            _, stats = generate_world(SceneConfig(task=task, seed=seed, distractors=seed % 2), root)
            out[seed] = (root, stats)
    return out


def load(worlds, seed, client, robot=False):
    root, _ = worlds[seed]
    return W.build_world(root / "world.json", client, robot=robot)


def check_settled(worlds, client) -> None:
    for seed, (_, stats) in worlds.items():
        # Objects start 1 mm above the table: settling drops them that far and no further.
        assert stats["displacement_mm_max"] < 3.0, (seed, stats)
        assert stats["penetration_mm_max"] < 2.0, (seed, stats)
    again = W.settle(load(worlds, 0, client))
    assert again["displacement_mm_max"] < 1.0, again


def check_false_at_start(task_name, worlds, client) -> None:
    t = get_task(task_name)
    for seed in worlds:
        lw = load(worlds, seed, client, robot=True)
        st = capture(lw)
        assert not t.success(st, lw.world.goal), seed
        assert 0.0 <= t.progress(st, lw.world.goal) < 0.5, seed
        lw.robot.close()
        p.resetSimulation(physicsClientId=client)


def run_scripted(task_name, worlds, seeds, client) -> list[bool]:
    t = get_task(task_name)
    wins = []
    for seed in seeds:
        lw = load(worlds, seed, client, robot=True)
        start = capture(lw)
        errors = lw.robot.execute(t.scripted_solution(lw.world, start))
        end = capture(lw)
        wins.append(bool(t.success(end, lw.world.goal)))
        if wins[-1]:
            assert t.progress(end, lw.world.goal) > t.progress(start, lw.world.goal)
            assert max(errors) < 0.01, errors
        lw.robot.close()
        p.resetSimulation(physicsClientId=client)
    return wins


def put_head(lw, stick, head, yaw):
    """Stick level along ``yaw`` with its head centre at ``head``."""
    g = lw.world.goal
    u = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    base = np.asarray(head) - g["head_offset"][0] * u
    p.resetBasePositionAndOrientation(
        lw.bodies[stick], base.tolist(), W.yaw_quat(yaw), physicsClientId=lw.client
    )
    lw.step(1)


def with_hold(state, stick):
    state.contacts.append(Contact(*sorted((stick, "robot")), 10.0, 0.0))
    return state


def reframe(state, name, offset, rpy=(0.0, 0.0, 0.0)):
    """``state`` with ``name``'s frame moved by ``offset`` (its own axes) and turned by ``rpy``
    (its own axes): how a reconstructed twin's frame sits against the asset's (at the solid's
    centre of mass, in the table's axes), read the same way at every instant."""
    from pwtf.tasks.more_common import rot
    from pwtf.tasks.state import ObjectState

    o = state.objects[name]
    pos = np.asarray(o.position) + rot(o.quaternion) @ np.asarray(offset, float)
    quat = p.multiplyTransforms([0, 0, 0], o.quaternion, [0, 0, 0], p.getQuaternionFromEuler(list(rpy)))[1]
    objs = {**state.objects, name: ObjectState(pos.tolist(), list(quat))}
    return type(state)(objects=objs, joints=state.joints, contacts=list(state.contacts), robot=state.robot)
