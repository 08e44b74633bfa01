"""Renderer checks: backends agree, gradients are right, depth matches a mesh rendered by pybullet."""

import sys

import numpy as np
import pytest
import torch

import pwtf.splat.render  # noqa: F401  (module object below: the package re-exports the function)
from pwtf import geometry
from pwtf.splat import Gaussians, random_gaussians, render
from pwtf.splat.model import from_points, rgb_to_sh_dc

R = sys.modules["pwtf.splat.render"]

W, H = 64, 48
K = geometry.intrinsics(60.0, 62.0, 31.0, 24.5)
C2W = geometry.look_at([0.9, 0.35, 0.6], [0.0, 0.0, 0.0])
KEYS = ("rgb", "alpha", "depth", "median_depth", "normals", "distortion")


def _scene(n=600, seed=0, sh_degree=0, dtype=torch.float32):
    return random_gaussians(
        n, extent=0.3, scale_range=(0.01, 0.06), sh_degree=sh_degree, seed=seed, dtype=dtype
    )


def _diff(a, b, k):
    x, y = getattr(a, k).double(), getattr(b, k).double()
    return float((x - y).abs().max()), float((x - y).abs().mean())


@pytest.mark.parametrize("seed,sh_degree", [(0, 0), (1, 1), (2, 3)])
def test_torch_and_numba_agree(seed, sh_degree):
    """Same pairs, same compositing. Max abs difference < 1e-4 (float32 maths), mean < 1e-6; depths
    max 1e-3 m: where the 3-D and low-pass terms tie, rounding may pick the other branch, whose depth
    (intersection vs centre) differs although alpha is continuous there."""
    g = _scene(seed=seed, sh_degree=sh_degree)
    bg = (0.2, 0.5, 0.9)
    a = render(g, K, C2W, W, H, backend="torch", background=bg)
    b = render(g, K, C2W, W, H, backend="numba", background=bg)
    assert float(a.alpha.max()) > 0.9  # the scene really covers the view
    for k in KEYS:
        mx, mean = _diff(a, b, k)
        assert mx < (1e-3 if "depth" in k else 1e-4) and mean < 1e-6, (k, mx, mean)
    assert torch.equal(a.n_contrib, b.n_contrib)
    assert torch.equal(a.visible, b.visible)


def test_pair_finders_agree():
    """The numpy pair search (no numba) gives the same image as the compiled one."""
    g = _scene(seed=3)
    a = R._render_torch(g, K, C2W, W, H, (0, 0, 0), 0.01, 100.0, 256, pairs="numpy")
    b = R._render_torch(g, K, C2W, W, H, (0, 0, 0), 0.01, 100.0, 256, pairs="numba")
    for k in KEYS:
        mx, _ = _diff(a, b, k)
        assert mx < (1e-3 if "depth" in k else 1e-4), (k, mx)


def test_per_pixel_cap_and_empty_scene():
    g = _scene(n=400, seed=4)
    for backend in ("torch", "numba"):
        out = render(g, K, C2W, W, H, backend=backend, max_per_pixel=3)
        assert int(out.n_contrib.max()) == 3
    far_away = g.replace(means=g.means + torch.tensor([0.0, 0.0, 50.0]))
    c2w = geometry.look_at([0, 0, 1], [0, 0, 0], up=(0, 1, 0))
    for backend in ("torch", "numba"):
        out = render(far_away, K, c2w, W, H, backend=backend, background=(1, 1, 1))
        assert float(out.alpha.max()) == 0.0 and torch.allclose(out.rgb, torch.ones(H, W, 3))


def test_surfel_lands_where_geometry_projects():
    """A camera-facing surfel peaks at pwtf.geometry.project's pixel and reports its depth."""
    centre = np.array([0.03, -0.02, 0.05])
    cam = geometry.look_at([0.2, -0.5, 0.4], centre)
    g = from_points(centre[None], np.array([[1.0, 0.2, 0.1]]), normals=(cam[:3, 3] - centre)[None])
    g = g.replace(log_scales=torch.full((1, 2), np.log(0.01), dtype=torch.float32))
    uv, z = geometry.project(centre[None], K, cam)
    out = render(g, K, cam, W, H, backend="numba")
    v, u = np.unravel_index(int(out.alpha.argmax()), (H, W))
    assert abs(u - uv[0, 0]) <= 0.5 and abs(v - uv[0, 1]) <= 0.5
    assert abs(float(out.depth[v, u]) - z[0]) < 1e-4


def test_gsplat_backend_needs_cuda():
    g = _scene(n=10)
    if torch.cuda.is_available():
        pytest.skip("CUDA present: the error path is not reachable")
    with pytest.raises(RuntimeError, match="CUDA"):
        render(g, K, C2W, W, H, backend="gsplat")
    with pytest.raises(ValueError, match="unknown render backend"):
        render(g, K, C2W, W, H, backend="opengl")


@pytest.mark.gpu
@pytest.mark.skipif(
    not torch.cuda.is_available(), reason="gsplat rasterizes only with CUDA; no CUDA device here"
)
def test_gsplat_matches_torch():
    pytest.importorskip("gsplat", reason="gsplat (optional extra 'cuda') is not installed")
    g = _scene(seed=5)
    a = render(g, K, C2W, W, H, backend="torch")
    b = render(g.to("cuda"), K, C2W, W, H, backend="gsplat")
    for k in ("rgb", "alpha", "depth"):
        x, y = getattr(a, k), getattr(b, k).cpu()
        assert float((x - y).abs().mean()) < 1e-2, k


def test_gradients_match_finite_differences():
    """float64, 6 surfels at 16x12: analytic vs central differences for every parameter."""
    Wt, Ht = 16, 12
    Kt = geometry.intrinsics(14.0, 14.0, 7.5, 5.5)
    c2w = geometry.look_at([0.0, -0.8, 0.5], [0, 0, 0])
    g = random_gaussians(
        6, extent=0.12, scale_range=(0.05, 0.1), opacity_range=(0.4, 0.8), seed=7, dtype=torch.float64
    )
    g = g.replace(sh_rest=torch.zeros(6, 0, 3, dtype=torch.float64))
    weights = torch.Generator().manual_seed(0)
    w_rgb = torch.rand(Ht, Wt, 3, generator=weights, dtype=torch.float64)
    w_a, w_d, w_n, w_x = (
        torch.rand(Ht, Wt, *s, generator=weights, dtype=torch.float64) for s in ((), (), (3,), ())
    )

    def loss(gs):
        o = render(gs, Kt, c2w, Wt, Ht)
        return (
            (o.rgb * w_rgb).sum()
            + (o.alpha * w_a).sum()
            + (o.depth * o.alpha * w_d).sum()
            + (o.normals * w_n).sum()
            + 10 * (o.distortion * w_x).sum()
        )

    names = ("means", "quats", "log_scales", "opacity_logits", "sh_dc")
    gg = g.clone().requires_grad_()
    loss(gg).backward()
    eps = 1e-6
    for name in names:
        analytic = getattr(gg, name).grad
        base = getattr(g, name)
        fd = torch.zeros_like(base)
        for i in range(base.numel()):
            d = torch.zeros_like(base).view(-1)
            d[i] = eps
            d = d.view_as(base)
            fd.view(-1)[i] = (loss(g.replace(**{name: base + d})) - loss(g.replace(**{name: base - d}))) / (
                2 * eps
            )
        err = float((analytic - fd).abs().max())
        scale = float(fd.abs().max())
        assert scale > 1e-3, name  # the loss really depends on it
        assert err < 1e-5 * max(1.0, scale), (name, err, scale)


@pytest.mark.parametrize("sh_degree", [0, 1])
def test_numba_gradients_match_torch(sh_degree):
    """The compiled backward (numba backend with autograd on) gives torch's gradients for every
    parameter through every output (rgb over a background, alpha, depth, median depth, normals,
    distortion), float64, 600 surfels at 64x48; its forward matches the forward-only kernel."""
    g = _scene(seed=4, sh_degree=sh_degree, dtype=torch.float64)
    gen = torch.Generator().manual_seed(1)
    ws = [torch.rand(H, W, *s, generator=gen, dtype=torch.float64) for s in ((3,), (), (), (), (3,), ())]
    bg = (0.2, 0.5, 0.9)
    grads, outs = {}, {}
    for backend in ("torch", "numba"):
        gg = g.clone().requires_grad_()
        o = render(gg, K, C2W, W, H, backend=backend, background=bg)
        parts = (o.rgb, o.alpha, o.depth, o.median_depth, o.normals, 10 * o.distortion)
        sum((x * w).sum() for x, w in zip(parts, ws)).backward()
        grads[backend] = {k: v.grad for k, v in gg.params().items()}
        outs[backend] = o
    plain = render(g, K, C2W, W, H, backend="numba", background=bg)
    for k in KEYS:
        assert torch.equal(getattr(outs["numba"], k), getattr(plain, k)), k
    for name, ref in grads["torch"].items():
        if not getattr(g, name).numel():
            continue
        got = grads["numba"][name]
        scale = float(ref.abs().max())
        assert scale > 1e-3, name  # the loss really depends on it
        assert float((got - ref).abs().max()) < 1e-7 * scale, (name, float((got - ref).abs().max()), scale)


def test_median_depth_matches_pybullet_mesh():
    """Dense surfels on a tilted box vs pybullet's depth render of the same box.

    TinyRenderer's principal point is effectively (W/2, H/2 - 1); pwtf.geometry's projection
    matrix compensates, so pybullet's pixel (i, j) samples the ray of OpenCV pixel (i, j). Measured
    before that fix: pybullet matched OpenCV pixel (i - 0.5, j + 0.5) exactly (a 0.7 px shift, 1.5 mm
    mean depth error here). The test also checks that such a shift would be caught.
    """
    pb = pytest.importorskip("pybullet")
    from scipy import ndimage
    from scipy.spatial.transform import Rotation

    Wb, Hb = 128, 96
    Kb = geometry.intrinsics(120.0, 120.0, (Wb - 1) / 2, (Hb - 1) / 2)
    c2w = geometry.look_at([0.22, -0.3, 0.3], [0.0, 0.0, 0.05])
    half = np.array([0.12, 0.09, 0.07])
    rot = Rotation.from_euler("xyz", [0.3, -0.2, 0.5])
    centre = np.array([0.0, 0.0, 0.05])
    near, far = 0.05, 5.0
    cid = pb.connect(pb.DIRECT)
    try:
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=cid)
        pb.createMultiBody(0, -1, vis, centre.tolist(), rot.as_quat().tolist(), physicsClientId=cid)
        img = pb.getCameraImage(
            Wb,
            Hb,
            geometry.pybullet_view_matrix(c2w),
            geometry.pybullet_projection_matrix(Kb, Wb, Hb, near, far),
            renderer=pb.ER_TINY_RENDERER,
            physicsClientId=cid,
        )
    finally:
        pb.disconnect(cid)
    depth_pb = geometry.pybullet_depth_to_metric(np.reshape(img[3], (Hb, Wb)), near, far)
    hit = depth_pb < far * 0.99
    # surfels on a grid over all six faces, spacing h, sigma = h
    h = 0.004
    pts, nrm = [], []
    for axis in range(3):
        a, b = [i for i in range(3) if i != axis]
        ga = np.arange(-half[a], half[a] + 1e-9, h)
        gb = np.arange(-half[b], half[b] + 1e-9, h)
        A, B = np.meshgrid(ga, gb)
        for sign in (-1, 1):
            p = np.zeros((A.size, 3))
            p[:, a], p[:, b], p[:, axis] = A.ravel(), B.ravel(), sign * half[axis]
            n = np.zeros_like(p)
            n[:, axis] = sign
            pts.append(p)
            nrm.append(n)
    pts = rot.apply(np.concatenate(pts)) + centre
    nrm = rot.apply(np.concatenate(nrm))
    g = from_points(pts, np.full_like(pts, 0.5), normals=nrm, opacity=0.99)
    g = g.replace(log_scales=torch.full((len(pts), 2), float(np.log(1.5 * h)), dtype=torch.float32))
    out = render(g, Kb, c2w, Wb, Hb, backend="torch")
    med = out.median_depth.numpy()
    # Compare on faces, 4+ px from silhouettes and creases: within 2-3 px of a crease the surfels of
    # one face overhang the edge (Gaussian tails past the last row) and sit in front of the other
    # face (measured: up to 22 mm there, on ~1% of face pixels). Surfels are 1.5 h wide so that the
    # 3-D term, not the low-pass floor (centre depth), wins on the grazing faces.
    lap = np.abs(ndimage.laplace(np.where(hit, depth_pb, 0.0)))
    flat = ndimage.binary_erosion(hit & (lap < 1e-3), iterations=4)
    assert flat.sum() > 0.3 * hit.sum()
    err = np.abs(med - depth_pb)[flat]
    print(
        f"median-depth error on {flat.sum()} of {hit.sum()} box pixels: median {np.median(err) * 1e3:.4f} mm, "
        f"max {err.max() * 1e3:.4f} mm"
    )
    assert np.median(err) < 1e-5 and err.max() < 1e-3, (np.median(err), err.max())
    assert (out.alpha.numpy()[flat] > 0.99).all()
    # a (+0.5, -0.5) px principal-point error (the old TinyRenderer offset) is measurably worse
    K_off = Kb.copy()
    K_off[0, 2] += 0.5
    K_off[1, 2] -= 0.5
    err0 = np.abs(render(g, K_off, c2w, Wb, Hb, backend="numba").median_depth.numpy() - depth_pb)[flat]
    print(f"with a (0.5, -0.5) px shift: mean {err0.mean() * 1e3:.3f} mm, max {err0.max() * 1e3:.3f} mm")
    assert err0.mean() > 2 * err.mean()


def test_gaussians_validation():
    g = _scene(n=5)
    with pytest.raises(ValueError, match="log_scales"):
        Gaussians(**{**g.state_dict(), "log_scales": torch.zeros(5, 3)})
    assert torch.allclose(g.colors()[:, 0], 0.5 + 0.28209479177387814 * g.sh_dc[:, 0])
    assert float(rgb_to_sh_dc(0.5)) == 0.0


def test_rigid_transform_moves_the_image():
    """Moving surfels by T renders like moving the camera by T^-1."""
    g = _scene(seed=6)
    T = np.eye(4)
    T[:3, :3] = geometry.look_at([0, 0, 0], [0.3, 1.0, 0.2])[:3, :3]
    T[:3, 3] = [0.05, -0.02, 0.03]
    a = render(g.transformed(T), K, C2W, W, H, backend="numba")
    b = render(g, K, np.linalg.inv(T) @ C2W, W, H, backend="numba")
    assert float((a.rgb - b.rgb).abs().max()) < 1e-4
    assert float((a.median_depth - b.median_depth).abs().max()) < 1e-4
    half = g.transformed(T, mask=torch.arange(len(g)) < 10)
    assert torch.equal(half.means[10:], g.means[10:]) and not torch.equal(half.means[:10], g.means[:10])


def test_pixel_boxes_are_conservative(monkeypatch):
    """Whole-image boxes give the same image: the tight ellipse boxes drop no pixel with alpha >= 1/255."""
    g = _scene(n=300, seed=8)
    g = g.replace(opacity_logits=torch.full((300,), 6.0))  # opaque: the widest boxes
    tight = render(g, K, C2W, W, H, backend="numba")
    real = R._bboxes

    def whole(T, m2d, z, o, W_, H_, near, far):
        *_, keep = real(T, m2d, z, o, W_, H_, near, far)
        n = len(z)
        return np.zeros(n, np.int64), np.full(n, W_ - 1), np.zeros(n, np.int64), np.full(n, H_ - 1), keep

    monkeypatch.setattr(R, "_bboxes", whole)
    full = render(g, K, C2W, W, H, backend="numba")
    for k in KEYS:
        assert torch.equal(getattr(tight, k), getattr(full, k)), k


def test_pca_init_normals_follow_the_surface():
    rng = np.random.default_rng(0)
    n_true = np.array([0.3, -0.2, 0.93])
    n_true /= np.linalg.norm(n_true)
    a = np.cross(n_true, [1.0, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(n_true, a)
    uv = rng.uniform(-0.1, 0.1, (400, 2))
    pts = uv[:, :1] * a + uv[:, 1:] * b
    g = from_points(pts, np.full((400, 3), 0.5), normals="pca")
    cos = np.abs(g.normals.numpy() @ n_true)
    assert cos.min() > 0.999
