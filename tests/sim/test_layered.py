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


def _random_layer(rng, h, w, y0, x0):
    from pwtf.sim.layered import Layer

    alpha = (rng.random((h, w)) * (rng.random((h, w)) > 0.3)).astype(np.float32)
    rgb = (rng.random((h, w, 3)) * alpha[..., None]).astype(np.float32)
    depth = np.where(alpha > 0, rng.random((h, w)) * 2 + 0.2, np.inf).astype(np.float32)
    return Layer(rgb, alpha, depth, y0, x0)


def test_compiled_compositing_matches_the_numpy_reference_bit_for_bit():
    """The compiled over/to-image loops give exactly the numpy formulas' float32 results, for
    layers that overlap the accumulator partly, interleave in depth and leave pixels empty."""
    from pwtf.sim.layered import _crop, over_into, over_into_numpy, to_image, to_image_numpy

    rng = np.random.default_rng(3)
    base = _random_layer(rng, 64, 64, 0, 0)
    layers = [
        _random_layer(rng, 20, 30, 5, 40),
        _random_layer(rng, 40, 25, 30, -5),
        _random_layer(rng, 9, 9, 60, 60),
    ]
    win = (4, 2, 50, 60)
    fast, ref = _crop(base, win), _crop(base, win)
    for ly in layers:
        over_into(fast, ly)
        over_into_numpy(ref, ly)
    for k in ("rgb", "alpha", "depth"):
        assert np.array_equal(getattr(fast, k), getattr(ref, k)), k
    assert not np.array_equal(ref.rgb, _crop(base, win).rgb)  # the layers did change it
    bg = (1.0, 0.9, 0.8)
    img = np.zeros((64, 64, 3), np.uint8)
    to_image(fast, bg, out=img)
    assert np.array_equal(img[4:54, 2:62], to_image_numpy(ref, bg))
    assert not img[:4].any() and not img[54:].any()  # only the layer's window is written
    assert np.array_equal(to_image(fast, bg), to_image_numpy(ref, bg))


def _moved(T, rng):
    R = np.array(p.getMatrixFromQuaternion(p.getQuaternionFromEuler((rng.normal(size=3) * 0.3).tolist())))
    out = T.copy()
    out[:3, :3] = R.reshape(3, 3) @ T[:3, :3]
    out[:3, 3] += rng.normal(size=3) * 0.02
    return out


def test_moved_parts_rendered_from_numpy_arrays_match_the_torch_projection(runner):
    """A moved part's layer from arrays projected in numpy (float64) is the torch-projected
    render (float32) of the transformed Gaussians: same image box, same covered pixels, colour
    and alpha within float rounding."""
    from pwtf.sim.layered import PartArrays, _splat_layer, _transformed, _window, part_layer_numpy, part_pose
    from pwtf.sim.render import scaled_K

    r, _, _ = runner
    tw, ren = r.tw, r.render_fn
    ren._ensure(tw)
    view = tw.view("front")
    K, c2w = scaled_K(view, SIZE, SIZE), np.array(view.c2w)
    rng = np.random.default_rng(0)
    for part in ren.splats.parts:
        pa = PartArrays(part.gaussians)
        for _ in range(3):
            T = _moved(part_pose(tw.client, part.body, part.link), rng)
            g = _transformed(part.gaussians, T)
            ref = _splat_layer(g, K, c2w, SIZE, "numba", _window(g, K, c2w, SIZE))
            got = part_layer_numpy(pa, T, K, c2w, SIZE)
            assert (got.y0, got.x0, got.alpha.shape) == (ref.y0, ref.x0, ref.alpha.shape)
            assert ref.alpha.max() > 0.5  # the part is in the picture
            assert np.array_equal(np.isfinite(got.depth), np.isfinite(ref.depth))
            assert np.abs(got.rgb - ref.rgb).max() < 2e-3 and np.abs(got.alpha - ref.alpha).max() < 2e-3
            fin = np.isfinite(ref.depth)
            assert np.abs(got.depth[fin] - ref.depth[fin]).max() < 1e-4


def test_numpy_part_arrays_evaluate_view_dependent_colour():
    """Surfels with degree-1 SH: the numpy projection's colours are the torch ones for the moved
    surfels' view directions (the fast path must not freeze view-dependent colour)."""
    import torch

    from pwtf.sim.layered import PartArrays
    from pwtf.splat import from_points
    from pwtf.splat.render import project

    rng = np.random.default_rng(1)
    g = from_points(rng.normal(size=(50, 3)) * 0.02, rng.random((50, 3)), sh_degree=1, opacity=0.8)
    g = g.replace(sh_rest=torch.as_tensor(rng.normal(size=(50, 3, 3)) * 0.3, dtype=g.dtype))
    T = np.eye(4)
    T[:3, 3] = [0.1, -0.05, 0.4]
    K = np.array([[200.0, 0, 64], [0, 200.0, 64], [0, 0, 1]])
    arrays, means = PartArrays(g).project(T, K, np.eye(4))
    proj = project(g.transformed(torch.as_tensor(T, dtype=g.dtype)), K, np.eye(4))
    assert np.abs(arrays["colors"] - proj.colors.double().numpy()).max() < 1e-5
    assert np.abs(arrays["T"] - proj.T.double().numpy()).max() < 1e-4
    assert np.abs(arrays["normals"] - proj.normals.double().numpy()).max() < 1e-5
    assert np.abs(arrays["colors"] - PartArrays(g).project(np.eye(4), K, np.eye(4))[0]["colors"]).max() > 1e-3


def test_gripper_window_holds_every_gripper_pixel_and_is_tight(runner):
    """The gripper's image box (its visual meshes' projected bounding boxes) holds every pixel
    the uncropped TinyRenderer draw gives the hand and fingers, in several poses and views; the
    cropped layer is that draw inside it; and it is far smaller than the box of 13 cm spheres
    around the links that it replaced."""
    from pwtf.sim.actions import execute
    from pwtf.sim.layered import _gripper_window, _sphere_window
    from pwtf.sim.render import scaled_K

    r, state, _ = runner
    tw = r.tw
    sid = r.use_state(state)
    size = 128
    actions = [
        [0, 0, 0.0, 0, 0, 0, 0],
        [0.05, -0.04, 0.03, 0.2, 0, 0.15, 0],
        [-0.06, 0.05, -0.03, 0, -0.2, -0.2, 1],
    ]
    ratios = []
    for a in actions:
        execute(tw, sid, a)
        for name in ("front", "left", "top"):
            view = tw.view(name)
            K, c2w = scaled_K(view, size, size), np.array(view.c2w)
            full = gripper_layer(tw, view, size, crop=False)
            ys, xs = np.nonzero(full.alpha)
            assert len(ys) > 20
            y0, x0, h, w = _gripper_window(tw, K, c2w, size)
            assert y0 <= ys.min() and ys.max() < y0 + h and x0 <= xs.min() and xs.max() < x0 + w, (name, a)
            crop = gripper_layer(tw, view, size)
            assert (crop.y0, crop.x0, crop.alpha.shape) == (y0, x0, (h, w))
            inner = full.alpha[y0 : y0 + h, x0 : x0 + w]
            assert (inner != crop.alpha).sum() <= 3  # rasterized with a shifted principal point
            links = np.array(
                [p.getLinkState(tw.robot.body, j, physicsClientId=tw.client)[4] for j in (8, 9, 10, 11)]
            )
            sy0, sx0, sh, sw = _sphere_window(links, K, c2w, size, 0.13)
            ratios.append(h * w / (sh * sw))
    assert max(ratios) < 0.75 and np.mean(ratios) < 0.6
