"""Lowest tune: five seeded worlds, the criterion and its near misses, a scripted Franka."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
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

from pwtf import schemas
from pwtf.tasks import get_task
from pwtf.tasks.state import capture

TASK = "lowest_tune"


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    return make_worlds(TASK, tmp_path_factory)


def test_instruction_and_graded_bars(worlds):
    assert get_task(TASK).instruction == "Play the lowest pitch with the drum stick"
    world = schemas.load(worlds[0][0] / "world.json", schemas.World)
    bars = [o for o in world.objects if o.role == "instrument_bar"]
    lengths = [b["length"] for b in world.goal["bars"]]
    assert len(bars) == len(lengths) >= 5 and all(b.kind == "static" for b in bars)
    assert lengths == sorted(lengths, reverse=True) and world.goal["target"] == world.goal["bars"][0]["name"]


def test_worlds_settle(worlds, client):
    check_settled(worlds, client)


def test_criterion_false_at_start(worlds, client):
    check_false_at_start(TASK, worlds, client)


def test_near_misses(worlds, client):
    t = get_task(TASK)
    lw = load(worlds, 1, client)
    g = lw.world.goal
    st = capture(lw)
    bar = [np.asarray(st.objects[b["name"]].position) for b in g["bars"]]
    yaw = p.getEulerFromQuaternion(st.objects[g["target"]].quaternion)[2] + math.pi / 2
    top = bar[0][2] + g["bar_half_thickness"]
    r = g["head_radius"]
    # Head on the longest bar, the stick not held.
    put_head(lw, "drum_stick", bar[0][:2].tolist() + [top + r - 0.0005], yaw)
    st = capture(lw)
    assert st.touching("drum_stick", g["target"]) and not t.success(st, g)
    assert t.success(with_hold(st, "drum_stick"), g)
    # Held, on the second-longest bar.
    put_head(lw, "drum_stick", bar[1][:2].tolist() + [top + r - 0.0005], yaw)
    st = with_hold(capture(lw), "drum_stick")
    assert st.touching("drum_stick", g["bars"][1]["name"]) and not t.success(st, g)
    # Held, over the gap: touching the longest bar and its neighbour.
    mid = (bar[0][:2] + bar[1][:2]) / 2
    put_head(lw, "drum_stick", mid.tolist() + [top + r - 0.0008], yaw)
    st = with_hold(capture(lw), "drum_stick")
    assert st.touching("drum_stick", g["target"]) and st.touching("drum_stick", g["bars"][1]["name"])
    assert not t.success(st, g)


def test_scripted_franka_one_seed(worlds, client):
    assert run_scripted(TASK, worlds, [0], client) == [True]


@pytest.mark.slow
def test_scripted_franka_five_seeds(worlds, client):
    wins = run_scripted(TASK, worlds, SEEDS, client)
    print("lowest_tune scripted", wins)
    assert sum(wins) >= 4, wins


def test_bound_goal_reads_the_bar_in_a_twins_own_frames(worlds, client):
    """A reconstructed bar's frame has the table's axes, not the bar's: read in them the bar's
    rectangle was turned by the xylophone's yaw (lowest_tune_s0's default twin: the head's
    distance outside it 3.4 cm off at the start). Bound to the twin's start (Task.bind, the bars'
    spacing tells how the bar lies in its frame) it reads as in the world."""
    from pwtf.tasks.more_common import point, yaw_of

    t = get_task(TASK)
    seed = max(SEEDS, key=lambda k: abs(math.sin(2 * _xylophone_yaw(worlds, k))))
    lw = load(worlds, seed, client)
    g = lw.world.goal
    start = capture(lw)
    yaw = yaw_of(start.objects[g["target"]].quaternion)
    assert abs(math.sin(2 * yaw)) > 0.3  # a turn that matters
    bars = [b["name"] for b in g["bars"]]

    def twin(state):
        for b in bars:
            state = reframe(state, b, [0, 0, 0], [0, 0, -yaw_of(state.objects[b].quaternion)])
        return state

    bar = start.objects[g["target"]]
    hx, hy, hz = g["target_half_extents"]
    for along in (0.0, 0.7):  # the bar's middle, and out towards its end
        head = point(bar.position, bar.quaternion, [0.0, along * hy, hz + g["head_radius"] - 0.001])
        put_head(lw, "drum_stick", head.tolist(), yaw + math.pi / 2)
        st = with_hold(capture(lw), "drum_stick")
        bound, world_bound = t.bind(g, twin(start)), t.bind(g, start)
        assert np.allclose(t.measure(twin(st), bound), t.measure(st, world_bound), atol=1e-6)
        assert np.allclose(t.measure(st, world_bound), t.measure(st, g), atol=5e-4)
        if along:
            assert t.measure(st, g)[0] < 1e-6 < 0.01 < t.measure(twin(st), g)[0]  # unbound: off the bar


def _xylophone_yaw(worlds, seed):
    from pwtf.tasks.more_common import yaw_of

    world = schemas.load(worlds[seed][0] / "world.json", schemas.World)
    return yaw_of(next(o for o in world.objects if o.name == world.goal["target"]).pose.quaternion)


def test_bound_goal_reads_the_bars_top_from_the_table_not_its_frame(worlds, client):
    """A reconstructed bar's frame sits at its solid's centre of mass, which the fused rails below
    pull down: on lowest_tune_s0's default twin the head touching the bar read 8-10 mm above its
    top (ON_TOL 5 mm), so the twin never saw a hit. Bound (Task.bind: the top's height from the
    xylophone's bottom) the head on the bar reads on it, as in the world."""
    from pwtf.tasks.lowest_tune import ON_TOL
    from pwtf.tasks.more_common import point, yaw_of

    t = get_task(TASK)
    lw = load(worlds, 0, client)
    g = lw.world.goal
    start = capture(lw)
    bar = start.objects[g["target"]]
    hz = g["target_half_extents"][2]
    head = point(bar.position, bar.quaternion, [0.0, 0.0, hz + g["head_radius"] - 0.001])
    put_head(lw, "drum_stick", head.tolist(), yaw_of(bar.quaternion) + math.pi / 2)
    st = with_hold(capture(lw), "drum_stick")

    def twin(state):
        return reframe(state, g["target"], [0.0, 0.0, -0.009])

    world_h = t.measure(st, t.bind(g, start))[1]
    assert abs(world_h - t.measure(st, g)[1]) < 5e-4 and world_h < ON_TOL
    assert abs(t.measure(twin(st), t.bind(g, twin(start)))[1] - world_h) < 5e-4
    assert t.measure(twin(st), g)[1] > ON_TOL  # unbound: the head on the bar reads 9 mm above it
