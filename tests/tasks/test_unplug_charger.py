"""Unplug charger: five seeded worlds, the criterion and its near misses, a scripted Franka."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
from more_helpers import SEEDS, check_false_at_start, check_settled, load, make_worlds, run_scripted

from pwtf.synth import world as W
from pwtf.tasks import get_task
from pwtf.tasks.state import capture

TASK = "unplug_charger"


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    return make_worlds(TASK, tmp_path_factory)


@pytest.fixture
def client():
    cid = W.new_client()
    yield cid
    p.disconnect(cid)


def test_instruction():
    assert get_task(TASK).instruction == "Unplug the charger"


def test_worlds_settle_with_the_charger_seated(worlds, client):
    check_settled(worlds, client)
    t = get_task(TASK)
    lw = load(worlds, 0, client)
    up, side = t.measure(capture(lw), lw.world.goal)
    assert up == pytest.approx(-lw.world.goal["socket_depth"], abs=1e-3) and side < 1e-3


def test_criterion_false_at_start(worlds, client):
    check_false_at_start(TASK, worlds, client)


def _lift(lw, dz, dxy=(0.0, 0.0)):
    body = lw.bodies["charger"]
    pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=lw.client)
    p.resetBasePositionAndOrientation(
        body, (np.asarray(pos) + [dxy[0], dxy[1], dz]).tolist(), quat, physicsClientId=lw.client
    )


def test_near_misses(worlds, client):
    t = get_task(TASK)
    lw = load(worlds, 1, client)
    g = lw.world.goal
    start = capture(lw)
    # Pulled up 8 mm: the core is still in the 12 mm recess.
    _lift(lw, 0.008)
    half = capture(lw)
    assert not t.success(half, g) and t.progress(half, g) > t.progress(start, g)
    # Released there, it drops back into the socket (nothing is irreversible about a half pull).
    lw.step(120)
    assert not t.success(capture(lw), g)
    # Pulled 2.5 cm up: out.
    _lift(lw, 0.025)
    assert t.success(capture(lw), g)
    # Set down on the table beside the strip: still out.
    p.resetSimulation(physicsClientId=client)
    lw = load(worlds, 1, client)
    st = capture(lw)
    strip = np.asarray(st.objects["power_strip"].position)
    R = np.array(p.getMatrixFromQuaternion(st.objects["power_strip"].quaternion)).reshape(3, 3)
    beside = strip + R @ [0.0, -0.1, 0.0]
    p.resetBasePositionAndOrientation(
        lw.bodies["charger"],
        [beside[0], beside[1], 0.002],
        st.objects["charger"].quaternion,
        physicsClientId=client,
    )
    lw.step(120)
    assert t.success(capture(lw), g)


def test_scripted_franka_one_seed(worlds, client):
    assert run_scripted(TASK, worlds, [0], client) == [True]


@pytest.mark.slow
def test_scripted_franka_five_seeds(worlds, client):
    wins = run_scripted(TASK, worlds, SEEDS, client)
    print("unplug_charger scripted", wins)
    assert sum(wins) >= 4, wins
