"""Layered rendering: static layer once, moved objects per candidate, gripper by pybullet with
depth, composited by depth — agrees with rendering everything in one pass."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from pwtf.sim.layered import LayeredConfig, LayeredRenderer, gripper_layer, psnr
from pwtf.sim.pool import Runner
from pwtf.sim.robot import down_quat
from pwtf.tasks.state import base_pose

SIZE = 96


@pytest.fixture(scope="module")
def runner(cucumber_twin, tmp_path_factory):
    cfg = LayeredConfig(background_spacing_m=0.008, object_spacing_m=0.003)
    r = Runner(cucumber_twin[1], render_fn=LayeredRenderer(cfg))
    tw = r.tw
    pos, _ = base_pose(tw.client, tw.bodies["cucumber"])
    tw.robot.move_to(pos + [0, 0, 0.10], down_quat(0.0))
    from pwtf.sim.pool import save_state_file

    state = save_state_file(tw, tmp_path_factory.mktemp("layered") / "start.bullet")
    yield r, state, pos
    r.close()


def test_layers_agree_with_full_render_and_reuse_unmoved_objects(runner):
    r, state, pos = runner
    tw, ren = r.tw, r.render_fn
    view = tw.view("front")
    # A candidate that moves nothing but the arm: no object is re-rendered.
    still = r.run(state, [[0.0, 0.0, 0.02, 0, 0, 0, 0]], view=view, size=SIZE)[0]
    assert ren.splats.source == "mesh_samples" and {"cucumber", "basket"} <= set(ren.splats.count())
    assert ren.rerendered == 0
    assert {"render_objects", "render_gripper", "composite"} <= set(still.timings_s)
    # The gripper is drawn (pybullet, with depth) and is in the picture.
    grip = gripper_layer(tw, view, SIZE)
    assert grip is not None and grip.alpha.sum() > 20 and np.isfinite(grip.depth[grip.alpha > 0]).all()
    assert psnr(ren(tw, view, SIZE), ren.full(tw, view, SIZE)) > 30
    # Move the cucumber: only it is re-rendered; the picture changes where it was and is now, and
    # still agrees with the one-pass render.
    before = ren(tw, view, SIZE)
    p.resetBasePositionAndOrientation(
        tw.bodies["cucumber"], (pos + [0.08, 0.05, 0.0]).tolist(), [0, 0, 0, 1], physicsClientId=tw.client
    )
    after = ren(tw, view, SIZE)
    assert ren.rerendered == 1
    changed = np.abs(after.astype(int) - before.astype(int)).sum(-1) > 30
    assert 10 < changed.sum() < 0.2 * SIZE * SIZE
    assert psnr(after, ren.full(tw, view, SIZE)) > 30
    # Every candidate starts from the saved state: the cucumber is back, nothing is re-rendered.
    r.run(state, [[0.0, 0.0, 0.0, 0, 0, 0, 0]], view=view, size=SIZE)
    assert ren.rerendered == 1
