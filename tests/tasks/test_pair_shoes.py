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
    # Still in the hand: the good arrangement with a shoe touching the robot is not put down.
    import dataclasses

    from pwtf.tasks.state import Contact

    st = _arrange(lw, good)
    held = Contact(*sorted(("shoe_1_right", "robot")), 20.0, 0.0, fingers=2, pinched=True)
    assert not t.success(dataclasses.replace(st, contacts=[*st.contacts, held]), g)
    assert t.success(st, g)


def test_scripted_franka_one_seed(worlds, client):
    assert run_scripted(TASK, worlds, [0], client) == [True]


def test_scripted_spots_stay_in_reach(worlds, client):
    """No layout's scripted plan moves the hand nearer the robot base than the arm can fold to
    (seed 3 put a shoe down 0.263 m from it, where IK missed by 22 mm)."""
    from pwtf.tasks.pair_shoes import MIN_REACH

    t = get_task(TASK)
    for seed in worlds:
        lw = load(worlds, seed, client, robot=True)
        base = np.asarray(lw.world.robot.base_pose.position[:2])
        plan = t.scripted_solution(lw.world, capture(lw))
        near = min(float(np.hypot(*(np.asarray(w.position[:2]) - base))) for w in plan if w.kind == "move")
        assert near >= MIN_REACH, (seed, near)
        lw.robot.close()
        p.resetSimulation(physicsClientId=client)


@pytest.mark.slow
def test_scripted_franka_five_seeds(worlds, client):
    wins = run_scripted(TASK, worlds, SEEDS, client)
    print("pair_shoes scripted", wins)
    assert sum(wins) >= 4, wins


# ----------------------------------------------------------------------------- planner progress


def _shoe_goal():
    pair = {"length": 0.145, "width": 0.057}
    return {
        "type": "pair_up",
        "pairs": [
            {"left": "shoe_0_left", "right": "shoe_0_right", **pair},
            {"left": "shoe_1_left", "right": "shoe_1_right", **pair},
        ],
    }


def _hand_state(shoes, held=None, hand_yaw=0.0, q7=0.0, ee=None):
    """A hand-made state: shoes name -> (x, y, z, yaw); the hand pointing down at ``hand_yaw``
    with the wrist joint at ``q7``, pinching ``held`` (both fingers) or open above the table."""
    from pwtf.sim.robot import down_quat
    from pwtf.tasks.state import Contact, ObjectState, RobotState, SceneState

    objects = {n: ObjectState([x, y, z], list(W.yaw_quat(yaw))) for n, (x, y, z, yaw) in shoes.items()}
    contacts = []
    if held is not None:
        x, y, z, _ = shoes[held]
        ee = [x, y, z + 0.027]
        contacts.append(Contact(*sorted((held, "robot")), 20.0, 0.0, fingers=2, pinched=True))
    robot = RobotState(
        list(ee if ee is not None else [0.6, -0.2, 0.45]),
        list(down_quat(hand_yaw)),
        0.045 if held is not None else 0.08,
        [0.0, -0.7, 0.0, -2.4, 0.0, 1.6, q7],
    )
    return SceneState(objects, contacts=contacts, robot=robot)


FAR = {"shoe_1_left": (0.8, 0.25, 0.0, 0.0), "shoe_1_right": (0.8, 0.15, 0.0, 2.0)}
"""The second pair, not paired (its right shoe turned away)."""


def test_the_held_shoe_stays_the_mover_and_turning_it_counts():
    """Carrying one shoe of the pair, progress rises as it nears its spot beside the other and as
    it turns parallel to it, whichever shoe would have been the cheaper one to move."""
    t, g = get_task(TASK), _shoe_goal()
    right = (0.5, -0.1, 0.0, 0.0)  # partner, pointing +x: the left shoe's spot is at y = 0.0
    far = t.progress(
        _hand_state({"shoe_0_left": (0.7, 0.2, 0.05, 1.0), "shoe_0_right": right, **FAR}, "shoe_0_left", 1.0),
        g,
    )
    near = t.progress(
        _hand_state(
            {"shoe_0_left": (0.55, 0.05, 0.05, 1.0), "shoe_0_right": right, **FAR}, "shoe_0_left", 1.0
        ),
        g,
    )
    turned = t.progress(
        _hand_state(
            {"shoe_0_left": (0.55, 0.05, 0.05, 0.5), "shoe_0_right": right, **FAR}, "shoe_0_left", 0.5
        ),
        g,
    )
    assert 0.25 / 2 < far < near < turned < 0.5, (far, near, turned)
    assert (
        t.current_subtask(
            _hand_state(
                {"shoe_0_left": (0.7, 0.2, 0.05, 1.0), "shoe_0_right": right, **FAR}, "shoe_0_left", 1.0
            ),
            g,
        )
        == 1
    )


def test_the_held_shoe_turns_the_way_the_wrist_can_go():
    """The partner points 150 degrees from the held shoe. With the wrist joint near its lower
    limit the short way round would run it into the limit (the hand's yaw turns by minus the
    wrist's turn), so turning the long way scores higher; with it near the upper limit, the
    short way does."""
    t, g = get_task(TASK), _shoe_goal()
    right = (0.5, -0.1, 0.0, math.radians(150))

    def prog(turned_deg, q7_start):
        yaw = math.radians(turned_deg)
        shoes = {"shoe_0_left": (0.6, 0.1, 0.05, yaw), "shoe_0_right": right, **FAR}
        return t.progress(_hand_state(shoes, "shoe_0_left", yaw, q7_start - yaw), g)

    assert prog(-20, -1.5) > prog(20, -1.5)  # short way: wrist -1.5 - 2.6 rad, past -2.9
    assert prog(20, 1.5) > prog(-20, 1.5)


def test_the_carried_shoe_comes_down_only_once_turned():
    """Held across its partner's side (90 degrees off) the shoe scores more above its spot than
    set down on it, where its toe would hit the partner; turned parallel, lower is better."""
    t, g = get_task(TASK), _shoe_goal()
    right = (0.5, -0.1, 0.0, 0.0)

    def prog(z, yaw):
        shoes = {"shoe_0_left": (0.5, 0.0, z, yaw), "shoe_0_right": right, **FAR}
        return t.progress(_hand_state(shoes, "shoe_0_left", yaw), g)

    assert prog(0.05, math.pi / 2) > prog(0.005, math.pi / 2)
    assert prog(0.005, 0.4) > prog(0.05, 0.4)


def test_the_open_hand_turns_to_the_planned_grasp():
    """Not holding: the hand turning toward the grasp yaw of the planned mover scores higher, and
    the planned mover keeps the wrist in range for the whole turn."""
    from pwtf.tasks.pair_shoes import WRIST_LIMIT, _plan

    t, g = get_task(TASK), _shoe_goal()
    shoes = {
        "shoe_0_left": (0.45, -0.15, 0.0, math.radians(-13)),
        "shoe_0_right": (0.74, 0.14, 0.0, math.radians(156)),
        **FAR,
    }
    start = _hand_state(shoes, None, math.radians(90), math.radians(45))
    plan = _plan(start, g, 0)
    final_wrist = math.radians(45) - plan.grasp_turn - plan.turn
    assert abs(final_wrist) < WRIST_LIMIT and abs(math.radians(45) - plan.grasp_turn) < WRIST_LIMIT
    step = math.copysign(0.3, plan.grasp_turn)
    turned = _hand_state(shoes, None, math.radians(90) + step, math.radians(45) - step)
    away = _hand_state(shoes, None, math.radians(90) - step, math.radians(45) + step)
    assert t.progress(turned, g) > t.progress(start, g) > t.progress(away, g)


def test_letting_go_in_place_scores_above_holding_on():
    """The last pair's mover held in its place beside its partner: opening the hand there scores
    above holding on even while a finger still touches the shoe (the suite's planner held such a
    shoe for 6 steps and never let go), and below success once the hand is clear. Let go of
    inside the tolerances but not inside their margin, it does not."""
    import dataclasses

    from pwtf.tasks.state import Contact

    t, g = get_task(TASK), _shoe_goal()
    paired0 = {"shoe_0_left": (0.8, 0.25, 0.0, 0.0), "shoe_0_right": (0.8, 0.15, 0.0, 0.0)}

    def states(side):
        shoes = {
            "shoe_1_left": (0.5, -0.1 + side, 0.0, 0.0),
            "shoe_1_right": (0.5, -0.1, 0.0, 0.0),
            **paired0,
        }
        held = _hand_state(shoes, "shoe_1_left")
        touch = Contact(*sorted(("shoe_1_left", "robot")), 2.0, 0.0, fingers=1, pinched=False)
        robot = dataclasses.replace(held.robot, gripper_width=0.08)
        let_go = dataclasses.replace(held, contacts=[touch], robot=robot)
        clear = dataclasses.replace(held, contacts=[], robot=robot)
        return held, let_go, clear

    held, let_go, clear = states(0.1)
    assert t.progress(held, g) < t.progress(let_go, g) < t.progress(clear, g) == 1.0
    assert t.current_subtask(let_go, g) == t.current_subtask(held, g) == 3
    held, let_go, clear = states(0.065)  # 6.5 cm: within SIDE, not 1 cm inside it
    assert t.success(clear, g) and t.progress(let_go, g) < t.progress(held, g)


# ----------------------------------------------------------------------------- layouts


TURN_BOUND_STEPS = 2 * (math.radians(90.0) - math.radians(20.0)) / 0.2
"""Steps at the action's turn bound (0.2 rad) that the worst layout's two movers turn beyond the
20-degree tolerance, each pair at most 90 degrees apart (headings within +-45 of a common one)."""


def _yaws(st):
    from pwtf.tasks.more_common import yaw_of

    return {n: yaw_of(o.quaternion) for n, o in st.objects.items() if n.startswith("shoe_")}


def test_the_criterion_is_unchanged():
    """The layouts got easier to turn, the criterion did not: 20 degrees, 6-15 cm, 4 cm."""
    from pwtf.tasks import pair_shoes as PS

    assert PS.YAW_TOL == pytest.approx(math.radians(20.0))
    assert PS.UPRIGHT_TOL == pytest.approx(math.radians(20.0))
    assert PS.SIDE == (0.06, 0.15) and PS.LEVEL_TOL == 0.04
    assert PS.TURN_STEP == 0.2 and PS.HEADING_SPREAD <= math.radians(45.0)


def test_layouts_face_roughly_one_way_and_start_unpaired(worlds, client):
    """Every seeded layout: the four shoes head within 90 degrees of each other (uniform headings
    needed 17-22 steps of turning at the bound on 4 of 5 suite layouts), the turning to pair both
    fits :data:`TURN_BOUND_STEPS`, no pair starts paired, and left and right shoes are mixed."""
    from pwtf.tasks.pair_shoes import TURN_STEP, YAW_TOL, _relative

    t, sides = get_task(TASK), []
    for seed in worlds:
        lw = load(worlds, seed, client)
        st, goal = capture(lw), lw.world.goal
        yaws = _yaws(st)
        spread = max(abs(math.remainder(a - b, 2 * math.pi)) for a in yaws.values() for b in yaws.values())
        assert spread <= math.radians(90.0) + 0.02, (seed, math.degrees(spread))
        turn = 0.0
        for pair in goal["pairs"]:
            assert not t.paired(st, pair), (seed, pair)
            sides.append(_relative(st, pair["left"], pair["right"])[0] > 0)
            dyaw = abs(math.remainder(yaws[pair["left"]] - yaws[pair["right"]], 2 * math.pi))
            turn += max(dyaw - YAW_TOL, 0.0) / TURN_STEP
        assert turn <= TURN_BOUND_STEPS, (seed, turn)
        p.resetSimulation(physicsClientId=client)
    # Right shoes start to their left shoe's right in some pairs and to its left in others.
    assert any(sides) and not all(sides), sides


def test_a_layout_that_starts_paired_is_placed_again(tmp_path, monkeypatch):
    """A placement that happens to put a pair side by side is drawn again; if every one does,
    the build fails and says so."""
    from more_helpers import small_textures

    from pwtf.io import StageError
    from pwtf.tasks import pair_shoes as PS
    from pwtf.tasks.more_common import yaw_of
    from pwtf.tasks.state import ObjectState, SceneState

    small_textures(monkeypatch)
    real, calls = W.place, []

    def place_paired(rng, items, **kw):
        """The real placement, then (while ``calls`` is under ``paired``) shoe_0_right beside shoe_0_left."""
        real(rng, items, **kw)
        calls.append(1)
        if len(calls) <= paired:
            objs = {it.obj.name: it.obj for it in items}
            left, right = objs["shoe_0_left"].pose, objs["shoe_0_right"].pose
            x, y = _spot(left.position[0], left.position[1], yaw_of(left.quaternion), 0.1)
            right.position, right.quaternion = [x, y, left.position[2]], list(left.quaternion)

    monkeypatch.setattr(W, "place", place_paired)
    t = get_task(TASK)
    paired = 1
    layout = t.build(np.random.default_rng(0), 0, W.AssetWriter(tmp_path / "a"))
    assert len(calls) == 2
    st = SceneState(
        {o.name: ObjectState(list(o.pose.position), list(o.pose.quaternion)) for o in layout.objects}
    )
    assert not any(t.paired(st, pair) for pair in layout.goal["pairs"])
    paired, calls[:] = PS.LAYOUT_TRIES, []
    with pytest.raises(StageError, match="already paired"):
        t.build(np.random.default_rng(0), 0, W.AssetWriter(tmp_path / "b"))


def test_two_carries_get_one_and_a_half_budgets():
    """pair_shoes plans 45 steps where plan.mpc.max_steps gives a one-move task 30 (the ground-truth
    twin ended 0.93-0.96 done after 30); every other task keeps the configured budget."""
    from pwtf.plan.mpc import step_budget
    from pwtf.tasks import known_tasks

    assert step_budget(get_task("pair_shoes"), 30) == 45
    assert step_budget(get_task("pair_shoes"), 8) == 12
    assert all(step_budget(get_task(n), 30) == 30 for n in known_tasks() if n != "pair_shoes")


def test_bound_goal_grasps_a_twins_shoe_at_mid_upper():
    """A reconstructed shoe's frame sits at its centre of mass (22 mm up on pair_shoes_s2's
    default twin). Read from there, the unbound grasp point (27 mm over the frame) is over the
    45 mm upper's top, where the default table's full method closed its fingers (0/8); bound to
    the twin's start (Task.bind) the open hand over the mover at the shoe's true mid-upper scores
    as in the world, and the one 21 mm higher scores less."""
    from more_helpers import reframe

    from pwtf.tasks.pair_shoes import _plan

    t, g = get_task(TASK), _shoe_goal()
    shoes = {"shoe_0_left": (0.45, -0.15, 0.001, 0.0), "shoe_0_right": (0.74, 0.14, 0.001, 0.0), **FAR}
    com = 0.021

    def twin(state):
        for name in shoes:
            state = reframe(state, name, [0.0, 0.0, com])
        return state

    start = _hand_state(shoes, None, 0.0, 0.0)
    world_bound, twin_bound = t.bind(g, start), t.bind(g, twin(start))
    plan = _plan(start, world_bound, 0)
    x, y, _, _ = shoes[plan.mover]

    def over_mover(z):
        return _hand_state(shoes, None, plan.grasp_turn, -plan.grasp_turn, ee=[x, y, z])

    mid, top = over_mover(0.028), over_mover(0.028 + com)
    assert t.progress(twin(mid), twin_bound) == pytest.approx(t.progress(mid, world_bound), abs=1e-9)
    assert t.progress(twin(mid), twin_bound) > t.progress(twin(top), twin_bound)
    assert t.progress(twin(top), g) > t.progress(twin(mid), g)  # unbound: the top edge wins
