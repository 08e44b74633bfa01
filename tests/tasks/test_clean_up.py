"""Clean up: five seeded worlds, the criterion and its near misses, a scripted Franka."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
from more_helpers import SEEDS, check_false_at_start, check_settled, load, make_worlds, reframe, run_scripted

from pwtf.synth import world as W
from pwtf.tasks import get_task
from pwtf.tasks.state import capture

TASK = "clean_up"


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    return make_worlds(TASK, tmp_path_factory)


def test_instruction_and_spill_in_world_json(worlds):
    from pwtf import schemas

    assert get_task(TASK).instruction == "Wipe the tea with the sponge"
    world = schemas.load(worlds[0][0] / "world.json", schemas.World)
    spill = next(o for o in world.objects if o.name == "spill")
    assert spill.kind == "static" and [r.name for r in world.regions] == ["spill"]


def test_worlds_settle(worlds, client):
    check_settled(worlds, client)


def test_criterion_false_at_start(worlds, client):
    check_false_at_start(TASK, worlds, client)


def _put(lw, xy, z, yaw=0.0):
    p.resetBasePositionAndOrientation(
        lw.bodies["sponge"], [xy[0], xy[1], z], W.yaw_quat(yaw), physicsClientId=lw.client
    )


def test_near_misses(worlds, client):
    t = get_task(TASK)
    lw = load(worlds, 1, client)
    g = lw.world.goal
    c = np.asarray(g["spill_center"])
    hx, hy, _ = g["sponge_half_extents"]
    # On the table, its edge 1 cm beside the spill's inscribed circle: no contact.
    _put(lw, c + [g["spill_radius"] + hx + 0.01, 0.0], 0.001)
    lw.step(60)
    assert not t.success(capture(lw), g)
    # Hovering 2 cm above the middle of the spill.
    _put(lw, c, 0.02)
    assert not t.success(capture(lw), g)
    # Down on the spill: success, and progress is full.
    _put(lw, c + [0.01, 0.0], 0.001, yaw=0.4)
    lw.step(60)
    st = capture(lw)
    assert t.success(st, g) and t.progress(st, g) == 1.0


def test_scripted_franka_one_seed(worlds, client):
    assert run_scripted(TASK, worlds, [0], client) == [True]


@pytest.mark.slow
def test_scripted_franka_five_seeds(worlds, client):
    wins = run_scripted(TASK, worlds, SEEDS, client)
    print("clean_up scripted", wins)
    assert sum(wins) >= 4, wins


def test_bound_goal_reads_the_sponge_in_a_twins_own_frame(worlds, client):
    """clean_up_s0's default twin has the sponge's frame 15 mm above its bottom (its centre of
    mass). Against the asset's box, given from the bottom, the sponge down on the spill read 15 mm
    up there, not down; bound to the twin's start (Task.bind) it reads as in the world, and one
    tipped 25 degrees with its lowest edge a centimetre over the table is not down in either."""
    import math

    t = get_task(TASK)
    lw = load(worlds, 1, client)
    g = lw.world.goal
    start = capture(lw)
    hz = g["sponge_half_extents"][2]

    def twin(state):
        return reframe(state, "sponge", [0.0, 0.0, hz])

    c = np.asarray(g["spill_center"])
    _put(lw, c + [0.01, 0.0], 0.001, yaw=0.4)
    lw.step(60)
    down = capture(lw)
    p.resetBasePositionAndOrientation(
        lw.bodies["sponge"],
        [c[0], c[1], 0.01 + hz],
        p.getQuaternionFromEuler([math.radians(25), 0, 0]),
        physicsClientId=lw.client,
    )
    tipped = capture(lw)  # lifted: its lowest edge a centimetre over the table
    assert t.success(down, g) and not t.success(tipped, g)
    assert not t.success(twin(down), g)  # the asset's box, in the twin's frame
    bound, world_bound = t.bind(g, twin(start)), t.bind(g, start)
    assert t.success(twin(down), bound) and not t.success(twin(tipped), bound)
    for st in (down, tipped):
        assert np.allclose(t._measure(twin(st), bound), t._measure(st, world_bound), atol=1e-6)
        assert np.allclose(t._measure(st, world_bound), t._measure(st, g), atol=2e-3)
    assert t.progress(twin(down), bound) == t.progress(down, world_bound) == 1.0


def test_a_pinch_of_the_sponges_top_edge_is_no_hold(worlds, client):
    """Both fingers pinching the sponge with the fingertips' centre at its mid-height is a hold
    (the carry stage); 1.7 cm higher, on the top edge of a sponge under 3 cm tall, it is not (in
    the suite the twin's rigid sponge held there and the world's foam slipped out mid-carry)."""
    import dataclasses

    from pwtf.sim.robot import down_quat
    from pwtf.tasks.clean_up import GRIP_ABOVE
    from pwtf.tasks.more_common import APPROACH_W, HOLD_W, yaw_of
    from pwtf.tasks.state import Contact, RobotState

    t = get_task(TASK)
    lw = load(worlds, 0, client)
    g = lw.world.goal
    start = capture(lw)
    s = start.objects["sponge"]
    hz = g["sponge_half_extents"][2]

    def pinched_at(dz):
        ee = [s.position[0], s.position[1], s.position[2] + hz + dz]
        robot = RobotState(ee, list(down_quat(yaw_of(s.quaternion))), 0.05, [0.0] * 7)
        pinch = Contact(*sorted(("sponge", "robot")), 20.0, 0.0, fingers=2, pinched=True)
        return dataclasses.replace(start, robot=robot, contacts=[pinch])

    assert t.progress(pinched_at(0.0), g) >= HOLD_W
    assert t.progress(pinched_at(GRIP_ABOVE - 0.001), g) >= HOLD_W
    assert t.progress(pinched_at(0.017), g) < APPROACH_W


def test_the_planner_presses_the_sponge_down_further(worlds, client):
    """A sponge over the spill with its lowest corner 3 mm up counts for the task (4 mm) and not
    for the planner's goal (0.5 mm: a twin's rigid sponge reads lower than the world's held foam);
    set down on the table it counts for both."""
    from pwtf.tasks.clean_up import DOWN_TOL, PLAN_DOWN_TOL

    t = get_task(TASK)
    lw = load(worlds, 1, client)
    g = lw.world.goal
    plan = t.plan_goal(g)
    c = np.asarray(g["spill_center"])
    _put(lw, c, 0.003)
    hovering = capture(lw)
    assert PLAN_DOWN_TOL < t._measure(hovering, g)[1] < DOWN_TOL
    assert t.success(hovering, g) and not t.success(hovering, plan)
    assert t.progress(hovering, plan) < 1.0
    _put(lw, c + [0.01, 0.0], 0.001, yaw=0.4)
    lw.step(60)
    down = capture(lw)
    assert t.success(down, g) and t.success(down, plan)
