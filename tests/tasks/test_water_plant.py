"""Water plant: five seeded worlds, the criterion and its near misses, a scripted Franka."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from more_helpers import SEEDS, check_false_at_start, check_settled, load, make_worlds, run_scripted

from pwtf.tasks import get_task
from pwtf.tasks.state import capture

TASK = "water_plant"


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    return make_worlds(TASK, tmp_path_factory)


def test_instruction():
    assert get_task(TASK).instruction == "Water the plant with the cup"


def test_worlds_settle(worlds, client):
    check_settled(worlds, client)


def test_criterion_false_at_start(worlds, client):
    check_false_at_start(TASK, worlds, client)


def _hold_cup(lw, xy, z, tilt):
    """Cup with its mouth at (xy, z), tilted by ``tilt`` about the x axis."""
    g = lw.world.goal
    q = p.getQuaternionFromAxisAngle([1, 0, 0], tilt)
    R = np.array(p.getMatrixFromQuaternion(q)).reshape(3, 3)
    base = np.array([xy[0], xy[1], z]) - R @ [0, 0, g["cup_height"]]
    p.resetBasePositionAndOrientation(lw.bodies["cup"], base.tolist(), q, physicsClientId=lw.client)


def test_near_misses(worlds, client):
    t = get_task(TASK)
    lw = load(worlds, 2, client)
    g = lw.world.goal
    pot = np.asarray(capture(lw).objects["plant_pot"].position)
    top = pot[2] + g["rim_z"]
    # Upright over the pot: held there, not poured.
    _hold_cup(lw, pot[:2], top + 0.05, 0.0)
    assert not t.success(capture(lw), g)
    # Poured just tilted enough... but 2 cm outside the rim's circle.
    _hold_cup(lw, pot[:2] + [0.0, g["rim_radius"] + 0.02], top + 0.05, math.radians(70))
    assert not t.success(capture(lw), g)
    # Over the pot, tilted 40 degrees: short of the threshold.
    _hold_cup(lw, pot[:2], top + 0.05, math.radians(40))
    assert not t.success(capture(lw), g)
    # Over the pot, tilted 70 degrees: watering.
    _hold_cup(lw, pot[:2] + [0.01, 0.0], top + 0.05, math.radians(70))
    st = capture(lw)
    assert t.success(st, g) and t.progress(st, g) == 1.0


def test_scripted_franka_one_seed(worlds, client):
    assert run_scripted(TASK, worlds, [0], client) == [True]


@pytest.mark.slow
def test_scripted_franka_five_seeds(worlds, client):
    wins = run_scripted(TASK, worlds, SEEDS, client)
    print("water_plant scripted", wins)
    assert sum(wins) >= 4, wins


def test_progress_carries_the_cup_clear_of_the_pot(worlds, client):
    """The carry stage's best upright pose has the cup's bottom above the (solid) pot's rim: with
    the mouth a few cm over the rim the cup stands inside the pot, a pose the planner reached only
    by ramming the cup into the pot (issue 8). Touching the pot costs."""
    from pwtf.tasks.state import Contact

    t = get_task(TASK)
    lw = load(worlds, 2, client)
    g = lw.world.goal
    pot = np.asarray(capture(lw).objects["plant_pot"].position)
    top = pot[2] + g["rim_z"]

    def held_at(z, touching_pot=False):
        _hold_cup(lw, pot[:2], z, 0.0)
        st = capture(lw)
        st.contacts = [c for c in st.contacts if "cup" not in (c.a, c.b)]
        st.contacts.append(Contact("cup", "robot", 5.0, 0.0, 2, True))
        if touching_pot:
            st.contacts.append(Contact("cup", "plant_pot", 5.0, 0.0))
        return t.progress(st, g)

    inside = held_at(top + 0.04)  # the cup's bottom ~5 cm inside the pot
    clear = held_at(top + g["cup_height"] + 0.02)  # its bottom 2 cm above the rim
    assert clear > inside + 0.02, (clear, inside)
    assert held_at(top + g["cup_height"] + 0.02, touching_pot=True) < clear


def _refit(state, name, up):
    """``state`` with ``name``'s frame moved ``up`` metres along its own z (a reconstructed twin's
    frame at the solid's centre instead of the asset's at its bottom)."""
    from pwtf.tasks.more_common import rot
    from pwtf.tasks.state import ObjectState

    o = state.objects[name]
    pos = np.asarray(o.position) + rot(o.quaternion) @ [0.0, 0.0, up]
    objs = {**state.objects, name: ObjectState(pos.tolist(), o.quaternion)}
    return type(state)(objects=objs, joints=state.joints, contacts=state.contacts, robot=state.robot)


def test_bound_goal_reads_mouth_and_rim_in_a_twins_own_frames(worlds, client):
    """water_plant_s0's default twin has the cup's frame 4.2 cm and the pot's 4.5 cm above their
    bottoms. Against the assets' offsets a pour 70 degrees over the pot missed there (the mouth
    read 3-4 cm off sideways); bound to the twin's start (Task.bind) it reads as in the world."""
    t = get_task(TASK)
    lw = load(worlds, 2, client)
    g = lw.world.goal
    start = capture(lw)
    pot = np.asarray(start.objects["plant_pot"].position)
    _hold_cup(lw, pot[:2] + [0.01, 0.0], pot[2] + g["rim_z"] + 0.05, math.radians(70))
    poured = capture(lw)

    def twin(state):
        return _refit(_refit(state, "cup", 0.042), "plant_pot", 0.045)

    assert t.success(poured, g)
    (d_w, h_w, _), (d_t, h_t, _) = t.measure(poured, g), t.measure(twin(poured), g)
    assert abs(d_t - d_w) > 0.03 and abs(h_t - h_w) > 0.01  # the assets' offsets, in twin frames
    bound = t.bind(g, twin(start))
    assert t.success(twin(poured), bound)
    world_bound = t.bind(g, start)  # the world's own frames: within its 1 mm of settling
    assert np.allclose(t.measure(twin(poured), bound), t.measure(poured, world_bound), atol=1e-6)
    assert np.allclose(t.measure(poured, world_bound), t.measure(poured, g), atol=2e-3)
    assert not t.success(twin(start), bound)


def test_the_planners_goal_wants_the_hand_tilted_too(worlds, client):
    """Task.plan_goal: a cup pivoting in a twin's fingers "poured" with the hand barely tilted, a
    pour the world did not repeat (issue 8). The planner's goal needs the hand past the threshold;
    the score's goal, the task's own, only the cup."""
    t = get_task(TASK)
    lw = load(worlds, 0, client, robot=True)
    g = lw.world.goal
    plan_goal = t.plan_goal(g)
    assert plan_goal["hand_tilt_threshold"] > g["tilt_threshold"] and "hand_tilt_threshold" not in g
    assert plan_goal["rim_radius"] < g["rim_radius"]
    pot = np.asarray(capture(lw).objects["plant_pot"].position)
    _hold_cup(lw, pot[:2] + [0.01, 0.0], pot[2] + g["rim_z"] + 0.05, math.radians(70))
    st = capture(lw)  # the hand points down at home
    assert t.success(st, g) and not t.success(st, plan_goal)
    lw.robot.close()
    p.resetSimulation(physicsClientId=client)
    lw = load(worlds, 0, client, robot=True)
    lw.robot.execute(t.scripted_solution(lw.world, capture(lw)))  # tips the hand itself by 1.2 rad
    end = capture(lw)
    assert t.success(end, g) and t.success(end, plan_goal)
    lw.robot.close()
