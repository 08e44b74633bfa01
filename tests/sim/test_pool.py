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
