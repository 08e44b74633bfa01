"""The Franka's joint velocity limits in execution: too-fast trajectories are slowed down (time
scaling, the default) or refused with a clear reason."""

from __future__ import annotations

import numpy as np
import pytest
from score_helpers import copy_episode

from pwtf.io import StageError
from pwtf.score.execute import (
    ScoreConfig,
    commanded_speed_ratio,
    execute_in_world,
    speed_violation,
    time_scale,
)

FAST = dict(fidelity=False, video=False, preview_size=0)
VMAX = np.array([2.175] * 4 + [2.61] * 3)


def test_time_scale_keeps_the_path_and_respects_limits():
    rng = np.random.default_rng(0)
    start = np.zeros(7)
    # 40 rows: a smooth ramp plus one jump of 0.1 rad on joint 2 in one 1/240 s row (24 rad/s).
    q = np.cumsum(rng.uniform(-0.004, 0.004, (40, 7)), axis=0)
    q[20:, 1] += 0.1
    targets = np.hstack([q, np.full((40, 2), 0.04)])
    steps = np.repeat([0, 1], 20)
    dt = 1 / 240
    assert commanded_speed_ratio(targets, start, dt, VMAX).max() > 10
    out, out_steps, orig = time_scale(targets, steps, start, dt, VMAX)
    assert commanded_speed_ratio(out, start, dt, VMAX).max() <= 1 + 1e-9
    assert np.array_equal(out[orig], targets) and np.array_equal(out_steps[orig], steps)
    assert len(out) > len(targets) + 9  # the jump alone needs >= 11 rows
    assert np.all(np.diff(out_steps) >= 0)
    # Inserted rows lie on the straight joint-space segment between their neighbours.
    i = int(np.flatnonzero(~orig)[0])
    a, b = out[i - 1, :7], out[i + 1 :][orig[i + 1 :]][0, :7]
    t = (out[i, 1] - a[1]) / (b[1] - a[1])
    assert np.allclose(out[i, :7], a + (b - a) * t, atol=1e-9)
    assert speed_violation(out, start, dt, VMAX) == ""
    assert speed_violation(targets, start, dt, VMAX).startswith("joint_speed_limit: row 20: panda_joint2")


@pytest.fixture(scope="module")
def fast_episode(episodes, tmp_path_factory):
    """The good press_spacebar episode played 4x faster (every 4th row): over the Franka's limits."""

    def speed_up(t):
        t["targets"] = t["targets"][::4]
        t["plan_step"] = t["plan_step"][::4]

    return copy_episode(episodes["good"], tmp_path_factory.mktemp("fast") / "ep", edit_trajectory=speed_up)


def test_too_fast_trajectory_is_refused_with_reason(spacebar_twin, fast_episode):
    r = execute_in_world(spacebar_twin[0], fast_episode, ScoreConfig(joint_speed="refuse", **FAST))
    assert r.success is False and r.rows_executed == 0
    assert r.reason.startswith("joint_speed_limit:") and "rad/s" in r.reason
    assert r.joint_speed["rows_too_fast"] > 0 and r.joint_speed["max_commanded_ratio"] > 1


def test_too_fast_trajectory_is_time_scaled_and_executed_within_limits(spacebar_twin, fast_episode):
    r = execute_in_world(spacebar_twin[0], fast_episode, ScoreConfig(**FAST))
    js = r.joint_speed
    assert js["mode"] == "time_scale" and js["limits_rad_s"] == pytest.approx(VMAX.tolist())
    assert js["max_commanded_ratio"] > 1 and js["rows_inserted"] > 0
    assert js["max_commanded_ratio_scaled"] <= 1 + 1e-9
    # Measured in the simulated execution, not only commanded.
    assert 0 < js["max_executed_ratio"] <= 1.05
    assert r.rows_executed == r.rows_total and not r.reason.startswith("joint_speed_limit")
    off = execute_in_world(spacebar_twin[0], fast_episode, ScoreConfig(joint_speed="off", **FAST))
    assert off.joint_speed["rows_inserted"] == 0 and off.joint_speed["max_executed_ratio"] > 1.05


def test_unknown_joint_speed_mode_is_an_error():
    with pytest.raises(StageError, match="joint_speed"):
        ScoreConfig.from_dict({"joint_speed": "fast"})
