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


def test_twin_splats_are_read_in_object_frames(cucumber_twin, tmp_path):
    """A twin that carries Gaussians (as the reconstructed twin does: object-local PLYs) renders
    like the same Gaussians sampled from its meshes."""
    import json
    import shutil

    from pwtf.sim.layered import _urdf_visuals, sample_mesh_gaussians
    from pwtf.splat import write_ply
    from pwtf.twin.load import load

    cfg = LayeredConfig(background_spacing_m=0.01, object_spacing_m=0.004)
    src = cucumber_twin[1].parent
    dst = tmp_path / "twin"
    shutil.copytree(src, dst)
    data = json.loads((dst / "twin.json").read_text())
    tw = load(src / "twin.json")
    try:
        view = tw.view("front")
        meshed = LayeredRenderer(cfg)
        ref = meshed(tw, view, SIZE)
        for o in data["objects"]:
            body = tw.bodies[o["name"]]
            meshes = _urdf_visuals(dst / o["urdf"])[o["name"]]
            spacing = cfg.object_spacing_m if o["movable"] else cfg.background_spacing_m
            cap = cfg.max_gaussians_per_part if o["movable"] else None
            g = sample_mesh_gaussians(meshes, spacing, cfg, seed=body * 101, cap=cap)
            rel = f"objects/{o['name']}/gaussians.ply"
            write_ply(dst / rel, g)
            o["gaussians"] = rel
    finally:
        tw.close()
    (dst / "twin.json").write_text(json.dumps(data))
    tw = load(dst / "twin.json")
    try:
        splatted = LayeredRenderer(cfg)
        img = splatted(tw, tw.view("front"), SIZE)
        assert splatted.splats.source == "twin"
        assert psnr(img, ref) > 40
    finally:
        tw.close()
