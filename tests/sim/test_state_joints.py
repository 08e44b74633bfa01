"""Break-away joints travel with saved states: a runner restoring a state file gets the joint as it
was saved (connected or broken), not a guess from how far the plug sits from its seat (issue 7)."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from pwtf.sim.actions import execute
from pwtf.sim.pool import SerialRunner, save_state_file
from pwtf.synth import world as W
from pwtf.twin.fixtures import cached_gt_twin
from pwtf.twin.load import load

KEY = "charger/socket"


@pytest.fixture(scope="module")
def charger_twin(tmp_path_factory):
    return cached_gt_twin("unplug_charger", 0, tmp_path_factory)[1]


def _push(tw, force, steps):
    body = tw.lw.bodies["charger"]
    for _ in range(steps):
        pos = p.getBasePositionAndOrientation(body, physicsClientId=tw.client)[0]
        p.applyExternalForce(body, -1, list(force), pos, p.WORLD_FRAME, physicsClientId=tw.client)
        tw.lw.step(1)


def _up(tw) -> np.ndarray:
    b = tw.lw.breakables[KEY]
    quat = b._link_pose(tw.client, *b.parent)[1]
    return np.asarray(p.getMatrixFromQuaternion(quat)).reshape(3, 3) @ b.spec.axis


def test_a_plug_pushed_off_its_seat_stays_plugged_in_a_fresh_runner(charger_twin, tmp_path):
    tw = load(charger_twin)
    try:
        b = tw.lw.breakables[KEY]
        assert b.connected
        # One step pushed sideways just above what the joint holds: 2.5 mm off its seat, connected
        # (unplug_charger_s3 after a planning step: 2.6 mm off, seated but pushed).
        mass = p.getDynamicsInfo(tw.lw.bodies["charger"], -1, physicsClientId=tw.client)[0]
        over = mass * 2.5e-3 / W.TIME_STEP**2
        _push(tw, [W.MAX_FORCE_FACTOR * b.spec.break_force + over, 0.0, 0.0], 1)
        dist = b.seat_error(tw.client)[0]
        assert b.connected and 2e-3 < dist < 3.5e-3 and dist > W.SEAT_TOLERANCE[0], dist
        pushed = save_state_file(tw, tmp_path / "pushed.bullet")
        # And a state where the pull broke it: saved broken, restored broken.
        _push(tw, 1.5 * b.spec.break_force * _up(tw), 24)
        assert not b.connected and b.broke_at is not None
        broken = save_state_file(tw, tmp_path / "broken.bullet")
    finally:
        tw.close()
    runner = SerialRunner(charger_twin)
    try:
        rtw = runner.runner.tw
        rb = rtw.lw.breakables[KEY]
        sid = runner.runner.use_state(pushed)
        # A rollout from it (the arm moves, away from the charger), then the next one's restore.
        r = execute(rtw, sid, [0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0])
        assert rb.connected and r.state is not None
        p.restoreState(stateId=sid, physicsClientId=rtw.client)
        weight = 9.81 * p.getDynamicsInfo(rtw.lw.bodies["charger"], -1, physicsClientId=rtw.client)[0]
        _push(rtw, (0.6 * rb.spec.break_force + weight) * _up(rtw), 240)  # the joint feels 9 N
        assert rb.connected and rb.broke_at is None, "the restored plug came loose under 9 N"
        assert rb.seat_error(rtw.client)[0] < 1e-3  # held back on its seat
        # The broken state: free, a gentle lift takes it out.
        sid = runner.runner.use_state(broken)
        execute(rtw, sid, [0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0])
        assert not rb.connected and rb.broke_at is not None
    finally:
        runner.close()
