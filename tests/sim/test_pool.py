"""Pooled rollouts equal serial ones."""

from __future__ import annotations

import numpy as np

from pwtf.sim.actions import ACTION_SCALE, execute
from pwtf.sim.pool import make_runner, results_equal, save_state_file
from pwtf.twin.load import load


def _actions(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.uniform(-1, 1, (n, 6)) * ACTION_SCALE, rng.uniform(0, 1, (n, 1))], axis=1)


def test_pool_matches_serial(cucumber_twin, tmp_path):
    twin_json = cucumber_twin[1]
    tw = load(twin_json)
    execute(tw, None, [0.04, 0.06, -0.1, 0.0, 0.0, 0.1, 0.0])
    state = save_state_file(tw, tmp_path / "s1.bullet")
    tw.close()
    actions = _actions(3, 8)
    view = None
    with make_runner(twin_json, workers=0) as serial:
        view = serial.runner.tw.twin.views[0]
        a = serial.run(state, actions, view=view, size=32)
        a0 = serial.run(None, actions[:4])
    with make_runner(twin_json, workers=2, start_method="spawn") as pool:
        b = pool.run(state, actions, view=view, size=32)
        b0 = pool.run(None, actions[:4])
    assert results_equal(a, b) and results_equal(a0, b0)
    assert all(x.image is None or np.array_equal(x.image, y.image) for x, y in zip(a, b))
    assert not results_equal(a[:4], a0)  # the state file mattered


def test_pool_is_reproducible_in_contact(cucumber_twin, tmp_path):
    """Two fresh pools give identical results on a state where the gripper is in contact: each chunk
    goes to a fixed worker, so a worker's client history (which pybullet partly carries across
    restoreState) is the same on every run."""
    from pwtf.sim.pool import PoolConfig, RolloutPool
    from pwtf.sim.robot import down_quat
    from pwtf.tasks.state import base_pose

    twin_json = cucumber_twin[1]
    tw = load(twin_json)
    movable = [o.name for o in tw.twin.objects if o.movable]
    pos, _ = base_pose(tw.client, tw.bodies[movable[0]])
    tw.robot.move_to(pos + [0.0, 0.0, 0.03], down_quat(0.0))
    state = save_state_file(tw, tmp_path / "contact.bullet")
    tw.close()
    actions = _actions(5, 12)
    actions[:, 2] = -abs(actions[:, 2])  # down into the object
    runs = []
    for _ in range(2):
        with RolloutPool(twin_json, PoolConfig(workers=2, chunks_per_worker=3)) as pool:
            runs.append(pool.run(state, actions) + pool.run(state, actions[::-1]))
    assert results_equal(runs[0], runs[1])


def test_pool_worker_failure_is_reported(tmp_path):
    import pytest

    from pwtf.sim.pool import PoolConfig, RolloutPool

    with pytest.raises(RuntimeError, match="rollout worker failed"):
        RolloutPool(tmp_path / "missing" / "twin.json", PoolConfig(workers=1))
