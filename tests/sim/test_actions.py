"""One simulated action: deltas, truncation, grasp, determinism."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from pwtf.sim.actions import clip_action, execute
from pwtf.tasks.state import capture
from pwtf.twin.load import load


@pytest.fixture(scope="module")
def tw(spacebar_twin):
    t = load(spacebar_twin[1])
    yield t
    t.close()


@pytest.mark.parametrize("delta", [(0.1, 0, 0), (0, -0.08, 0), (0, 0, -0.1), (0.05, 0.05, 0.05)])
def test_action_moves_gripper_by_delta(tw, delta):
    p.restoreState(tw.state_id, physicsClientId=tw.client)
    start = np.array(tw.robot.ee_pose()[0])
    r = execute(tw, tw.state_id, list(delta) + [0, 0, 0, 0])
    assert not r.truncated
    moved = np.array(r.state.robot.ee_position) - start
    assert np.linalg.norm(moved - np.array(delta)) < 0.005
    assert len(r.trajectory) == 50 and all(len(q) == 9 for q in r.trajectory)


def test_rotation_delta_in_table_frame(tw):
    r = execute(tw, tw.state_id, [0, 0, 0, 0, 0, 0.2, 0])
    p.restoreState(tw.state_id, physicsClientId=tw.client)
    q0 = tw.robot.ee_pose()[1]
    R0 = np.array(p.getMatrixFromQuaternion(q0)).reshape(3, 3)
    R1 = np.array(p.getMatrixFromQuaternion(r.state.robot.ee_quaternion)).reshape(3, 3)
    Rz = R1 @ R0.T  # the delta, applied on the left (table frame)
    assert abs(np.arctan2(Rz[1, 0], Rz[0, 0]) - 0.2) < 0.02


def test_deterministic_and_clipped(tw):
    a = [0.3, -0.02, -0.07, 0.5, 0.1, 0.0, 0.9]
    assert clip_action(a)[0] == pytest.approx(0.1) and clip_action(a)[3] == pytest.approx(0.2)
    r1, r2 = execute(tw, tw.state_id, a), execute(tw, tw.state_id, a)
    assert r1.state.to_dict() == r2.state.to_dict() and r1.trajectory == r2.trajectory


def test_driving_into_the_table_is_truncated(tw):
    p.restoreState(tw.state_id, physicsClientId=tw.client)
    results = [execute(tw, None, [0, 0, -0.1, 0, 0, 0, 0]) for _ in range(6)]
    truncated = [r for r in results if r.truncated]
    assert truncated, [r.state.robot.ee_position for r in results]
    first = truncated[0]
    assert first.steps < 50
    assert first.reason.split(":")[0] in ("hand_static", "arm_contact", "joint_limit")
    assert first.state.robot.ee_position[2] > -0.01


def test_close_on_cucumber_reports_grasp(cucumber_twin):
    from pwtf.sim.robot import down_quat

    tw = load(cucumber_twin[1])
    try:
        c = capture(tw.lw).objects["cucumber"]
        yaw = p.getEulerFromQuaternion(c.quaternion)[2]
        # Scripted approach with the robot's own controller, then one 'close' action in place.
        tw.robot.move_to((c.position[0], c.position[1], 0.15), down_quat(yaw))
        tw.robot.move_to((c.position[0], c.position[1], max(c.position[2], 0.018)), speed=0.06)
        r = execute(tw, None, [0, 0, 0, 0, 0, 0, 1])
        assert r.grasped == "cucumber", r.state.contacts
        assert r.state.touching("cucumber", "robot")
        open_r = execute(tw, tw.state_id, [0, 0, 0, 0, 0, 0, 1])
        assert open_r.grasped is None
    finally:
        tw.close()


def test_opt_in_loose_solver_agrees_in_free_space_and_is_undone(cucumber_twin):
    """``ActionConfig.solver_residual`` (off by default): a move through free space ends where it
    does with pybullet's default solver, and the next default action is simulated exactly as if
    the loose one had never run (the client's setting is restored)."""
    from pwtf.sim.actions import ActionConfig
    from pwtf.sim.robot import down_quat

    loose = ActionConfig(solver_residual=1e-5)
    assert ActionConfig().solver_residual is None
    tw = load(cucumber_twin[1])
    try:
        up = [0, 0, 0.05, 0, 0, 0.1, 0]
        r_exact = execute(tw, tw.state_id, up)
        r_loose = execute(tw, tw.state_id, up, loose)
        assert not r_loose.state.touching("cucumber", "robot")
        ee = np.array(r_loose.state.robot.ee_position) - r_exact.state.robot.ee_position
        assert 0 < np.linalg.norm(ee) < 1e-4  # a different solve, the same place
        for name, o in r_exact.objects.items():
            assert np.linalg.norm(np.array(r_loose.objects[name].position) - o.position) < 5e-4, name
        c = capture(tw.lw).objects["cucumber"]
        p.restoreState(tw.state_id, physicsClientId=tw.client)
        yaw = p.getEulerFromQuaternion(c.quaternion)[2]
        tw.robot.move_to((c.position[0], c.position[1], 0.15), down_quat(yaw))
        tw.robot.move_to((c.position[0], c.position[1], max(c.position[2], 0.018)), speed=0.06)
        at_object = p.saveState(physicsClientId=tw.client)
        lift = [0, 0, 0.03, 0, 0, 0, 1]
        g1 = execute(tw, at_object, lift)
        g_loose = execute(tw, at_object, lift, loose)
        g2 = execute(tw, at_object, lift)
        assert g1.grasped == "cucumber"
        assert g2.state.to_dict() == g1.state.to_dict() and g2.trajectory == g1.trajectory
        assert g_loose.state.to_dict() != g1.state.to_dict()
        p.removeState(at_object, physicsClientId=tw.client)
    finally:
        tw.close()


def test_actions_run_with_fewer_solver_iterations_and_restore_the_default(cucumber_twin):
    """``ActionConfig.solver_iterations`` (an opt-in speed lever; None = pybullet's 50 by default):
    every simulation step of an action runs with it, pybullet's 50 is back afterwards, and a move
    through free space ends where it does with 50 iterations."""
    from pwtf.sim.actions import DEFAULT_SOLVER_ITERATIONS, ActionConfig

    assert ActionConfig().solver_iterations is None
    tw = load(cucumber_twin[1])
    try:
        cid = tw.client

        def iterations() -> int:
            return p.getPhysicsEngineParameters(physicsClientId=cid)["numSolverIterations"]

        seen: list[int] = []
        up = [0, 0, 0.05, 0, 0, 0.1, 0]
        r30 = execute(
            tw, tw.state_id, up, ActionConfig(solver_iterations=30), lambda k: seen.append(iterations())
        )
        assert set(seen) == {30} and len(seen) == r30.steps
        assert iterations() == DEFAULT_SOLVER_ITERATIONS
        seen.clear()
        r50 = execute(tw, tw.state_id, up, on_step=lambda k: seen.append(iterations()))
        assert set(seen) == {DEFAULT_SOLVER_ITERATIONS}
        ee = np.array(r30.state.robot.ee_position) - r50.state.robot.ee_position
        assert np.linalg.norm(ee) < 1e-3
        for name, o in r50.objects.items():
            assert np.linalg.norm(np.array(r30.objects[name].position) - o.position) < 5e-4, name
    finally:
        tw.close()


def test_joint_targets_stay_inside_the_limits_when_a_joint_starts_past_one(tw):
    """Under contact a joint can sit a few mrad past its limit; the commanded targets (what a real
    arm is sent, and what the score stage checks) must still lie inside the limits."""
    from pwtf.sim.robot import ARM

    p.restoreState(tw.state_id, physicsClientId=tw.client)
    robot = tw.robot
    j = 5  # panda_joint6, the one seen past its limit (by 2 mrad) in a suite trial
    p.resetJointState(robot.body, ARM[j], float(robot.upper[j]) + 0.002, physicsClientId=tw.client)
    assert robot.arm_q()[j] > robot.upper[j]
    r = execute(tw, None, [0, 0, 0.02, 0, 0, 0, 0])
    q = np.asarray(r.trajectory)[:, :7]
    assert np.all(q <= robot.upper + 1e-12) and np.all(q >= robot.lower - 1e-12)
    p.restoreState(tw.state_id, physicsClientId=tw.client)
