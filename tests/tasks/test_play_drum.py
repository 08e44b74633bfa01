"""Play drum: five seeded worlds, the criterion and its near misses, a scripted Franka."""

from __future__ import annotations

import numpy as np
import pytest
from more_helpers import (
    SEEDS,
    check_false_at_start,
    check_settled,
    load,
    make_worlds,
    put_head,
    reframe,
    run_scripted,
    with_hold,
)

from pwtf.tasks import get_task
from pwtf.tasks.state import capture

TASK = "play_drum"


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    return make_worlds(TASK, tmp_path_factory)


def test_instruction():
    assert get_task(TASK).instruction == "Hit the drum with the drum stick"


def test_worlds_settle(worlds, client):
    check_settled(worlds, client)


def test_criterion_false_at_start(worlds, client):
    check_false_at_start(TASK, worlds, client)


def test_near_misses(worlds, client):
    t = get_task(TASK)
    lw = load(worlds, 3, client)
    g = lw.world.goal
    drum = np.asarray(capture(lw).objects["drum"].position)
    top = drum[2] + g["membrane_z"]
    r = g["head_radius"]
    # Head on the membrane but the stick lying there, not held (pushed onto the drum).
    put_head(lw, "drum_stick", drum[:2].tolist() + [top + r - 0.001], 0.3)
    st = capture(lw)
    assert st.touching("drum_stick", "drum") and not t.success(st, g)
    assert t.success(with_hold(st, "drum_stick"), g)
    # Held, the head against the shell's side: touching the drum, not its membrane.
    side = drum[:2] + (g["membrane_radius"] + 0.004 + r - 0.001) * np.array([1.0, 0.0])
    put_head(lw, "drum_stick", side.tolist() + [top - 0.03], 0.0)
    st = with_hold(capture(lw), "drum_stick")
    assert st.touching("drum_stick", "drum") and not t.success(st, g)
    # Held, 1 cm above the membrane: no contact.
    put_head(lw, "drum_stick", drum[:2].tolist() + [top + r + 0.01], 0.3)
    st = with_hold(capture(lw), "drum_stick")
    assert not t.success(st, g) and t.progress(st, g) > 0.5


def test_scripted_franka_one_seed(worlds, client):
    assert run_scripted(TASK, worlds, [0], client) == [True]


@pytest.mark.slow
def test_scripted_franka_five_seeds(worlds, client):
    wins = run_scripted(TASK, worlds, SEEDS, client)
    print("play_drum scripted", wins)
    assert sum(wins) >= 4, wins


def test_bound_goal_reads_membrane_and_head_in_a_twins_own_frames(worlds, client):
    """play_drum_s0's default twin has the drum's frame 5.0 cm above its bottom and the stick's
    frame level, 2.7 mm below the asset's tilted axis. Against the assets' offsets the membrane
    read 5 cm up there, so a held stick touching the drum anywhere, its head 1.5 cm over the
    membrane, counted as a hit; bound to the twin's start (Task.bind) each reads as in the world."""
    import pybullet as pb

    from pwtf.tasks.state import Contact

    t = get_task(TASK)
    lw = load(worlds, 3, client)
    g = lw.world.goal
    start = capture(lw)
    pitch = -pb.getEulerFromQuaternion(start.objects["drum_stick"].quaternion)[1]  # level it

    def twin(state):
        return reframe(reframe(state, "drum", [0, 0, 0.05]), "drum_stick", [0, 0, -0.0027], [0, pitch, 0])

    drum = np.asarray(start.objects["drum"].position)
    top, r = drum[2] + g["membrane_z"], g["head_radius"]
    put_head(lw, "drum_stick", drum[:2].tolist() + [top + r + 0.015], 0.3)
    above = with_hold(capture(lw), "drum_stick")
    above.contacts.append(Contact("drum", "drum_stick", 1.0, 0.0))  # its handle on the rim, say
    put_head(lw, "drum_stick", drum[:2].tolist() + [top + r - 0.001], 0.3)
    on_membrane = with_hold(capture(lw), "drum_stick")
    assert on_membrane.touching("drum_stick", "drum")
    assert not t.success(above, g) and t.success(on_membrane, g)
    assert t.success(twin(above), g)  # the assets' offsets, in twin frames
    bound, world_bound = t.bind(g, twin(start)), t.bind(g, start)
    assert not t.success(twin(above), bound) and t.success(twin(on_membrane), bound)
    for st in (above, on_membrane):
        assert np.allclose(t.measure(twin(st), bound), t.measure(st, world_bound), atol=1e-3)
        assert np.allclose(t.measure(st, world_bound), t.measure(st, g), atol=5e-4)


def test_the_planners_goal_wants_the_hit_level_or_head_down(worlds, client):
    """Task.plan_goal: a head-up stick pivots in the fingers as its head meets the membrane, and
    differently in a twin and in the world (full play_drum_s0 trials hit in the twin and left the
    world's head 9 mm over the membrane, issue 8). The score's goal takes any pitch."""
    import pybullet as p

    t = get_task(TASK)
    lw = load(worlds, 3, client, robot=True)
    g = lw.world.goal
    plan_goal = t.plan_goal(g)
    drum = np.asarray(capture(lw).objects["drum"].position)
    head = np.array([*drum[:2], drum[2] + g["membrane_z"] + g["head_radius"] - 0.001])
    for pitch, planner_counts in ((-0.05, True), (0.1, False)):  # 2.9 degrees head-down, 5.7 up
        q = p.getQuaternionFromEuler([0.0, -pitch, 0.3])
        R = np.array(p.getMatrixFromQuaternion(q)).reshape(3, 3)
        base = head - R @ np.asarray(g["head_offset"])
        p.resetBasePositionAndOrientation(lw.bodies["drum_stick"], base.tolist(), q, physicsClientId=client)
        lw.step(1)
        st = with_hold(capture(lw), "drum_stick")
        assert t.success(st, g), pitch
        assert t.success(st, plan_goal) == planner_counts, pitch
    assert t.progress(st, plan_goal) < 1.0
    lw.robot.close()
    p.resetSimulation(physicsClientId=client)
    lw = load(worlds, 0, client, robot=True)
    lw.robot.execute(t.scripted_solution(lw.world, capture(lw)))  # the strike tips the head down
    end = capture(lw)
    assert t.success(end, g) and t.success(end, plan_goal)
    lw.robot.close()
