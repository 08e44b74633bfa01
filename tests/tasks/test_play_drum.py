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
