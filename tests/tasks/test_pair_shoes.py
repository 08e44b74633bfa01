"""Pair up shoes: five seeded worlds, the criterion and its near misses, a scripted Franka."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from more_helpers import SEEDS, check_false_at_start, check_settled, load, make_worlds, run_scripted

from pwtf.synth import world as W
from pwtf.tasks import get_task
from pwtf.tasks.state import capture

TASK = "pair_shoes"


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    return make_worlds(TASK, tmp_path_factory)


def test_instruction_and_mirror_soles(worlds):
    import trimesh

    assert get_task(TASK).instruction == "Pair up the shoes"
    root = worlds[0][0]
    left = trimesh.load(root / "objects" / "shoe_0_left" / "surface.obj")
    right = trimesh.load(root / "objects" / "shoe_0_right" / "surface.obj")

    def points(v):
        return {tuple(r) for r in np.round(np.asarray(v), 5)}

    # A right shoe is the left one mirrored, and not the left one turned round.
    assert points(left.vertices * [1, -1, 1]) == points(right.vertices)
    assert points(left.vertices * [-1, -1, 1]) != points(right.vertices)


def test_worlds_settle(worlds, client):
    check_settled(worlds, client)


def test_criterion_false_at_start(worlds, client):
    check_false_at_start(TASK, worlds, client)


def _arrange(lw, layout):
    """layout: name -> (x, y, yaw)."""
    for name, (x, y, yaw) in layout.items():
        p.resetBasePositionAndOrientation(
            lw.bodies[name], [x, y, 0.002], W.yaw_quat(yaw), physicsClientId=lw.client
        )
    lw.step(60)
    return capture(lw)


def _spot(x, y, yaw, side):
    """A point ``side`` metres to the right of (x, y) facing ``yaw``."""
    return x + side * math.sin(yaw), y - side * math.cos(yaw)


def test_near_misses(worlds, client):
    t = get_task(TASK)
    lw = load(worlds, 0, client)
    g = lw.world.goal
    yaw = 0.4
    a, b = (0.5, -0.12), (0.55, 0.16)

    def pair(origin, left, right, right_yaw=yaw, side=0.1):
        return {left: (*origin, yaw), right: (*_spot(*origin, yaw, side), right_yaw)}

    good = {**pair(a, "shoe_0_left", "shoe_0_right"), **pair(b, "shoe_1_left", "shoe_1_right")}
    st = _arrange(lw, good)
    assert t.success(st, g) and t.progress(st, g) == 1.0
    # Anti-parallel: the right shoe of pair 1 turned round.
    st = _arrange(lw, {**good, **pair(b, "shoe_1_left", "shoe_1_right", right_yaw=yaw + math.pi)})
    assert not t.success(st, g)
    # Swapped: the right shoe on the left shoe's left.
    st = _arrange(lw, {**good, **pair(b, "shoe_1_left", "shoe_1_right", side=-0.1)})
    assert not t.success(st, g)
    # Mixed: each left shoe beside the other pair's right shoe.
    st = _arrange(lw, {**pair(a, "shoe_0_left", "shoe_1_right"), **pair(b, "shoe_1_left", "shoe_0_right")})
    assert not t.success(st, g)
    # Only one pair done: half way.
    st = _arrange(lw, {**pair(a, "shoe_0_left", "shoe_0_right"), "shoe_1_right": (0.75, 0.2, -1.0)})
    assert not t.success(st, g) and t.progress(st, g) >= 0.45


def test_scripted_franka_one_seed(worlds, client):
    assert run_scripted(TASK, worlds, [0], client) == [True]


@pytest.mark.slow
def test_scripted_franka_five_seeds(worlds, client):
    wins = run_scripted(TASK, worlds, SEEDS, client)
    print("pair_shoes scripted", wins)
    assert sum(wins) >= 4, wins
