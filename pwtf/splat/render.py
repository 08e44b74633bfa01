"""Rendering 2D Gaussian surfels: one function, three backends.

``render(gaussians, K, c2w, width, height, backend=...)``

* ``torch``: differentiable reference (the oracle). CPU or CUDA: the device follows the tensors.
  Which (pixel, surfel) pairs composite is decided without gradients (by the numba kernel when
  numba is installed, else a vectorised numpy/torch search); alpha, depth and the sums are then
  recomputed with autograd on just those pairs (flat per-pixel segments, no padding).
* ``numba``: forward only, compiled single-threaded CPU kernel: 16x16 tiles, surfels visited front
  to back, each touching only the pixels of its exact ellipse box. Same rules, same outputs.
  (Single-threaded on purpose: OpenMP worker threads spin after a parallel region and starved
  torch on the 2-core machines, ~100x slower elementwise ops; planning parallelises by process.)
* ``gsplat``: ``gsplat.rasterization_2dgs`` (CUDA only), imported lazily. Mapped conventions:
  viewmats = inverse(c2w) (OpenCV axes, as gsplat expects), principal point + 0.5 px (gsplat
  samples pixel centres at i + 0.5), scales padded with a zero third axis. Its distortion map uses
  its own depth convention and ``n_contrib``/``visible`` are not reported.

The image model is 2DGS (Huang et al. 2024). Each surfel k spans the plane
``P(u,v) = mu + s_u u t_u + s_v v t_v``; with K and the world-to-camera transform this gives a
3x3 homography ``T`` from homogeneous disc coordinates (u,v,1) to homogeneous pixels. For pixel
(x,y) the two planes ``T_0 - x T_2`` and ``T_1 - y T_2`` meet the disc at
``(u,v,1) ~ (T_0 - x T_2) x (T_1 - y T_2)``: an exact ray-splat intersection, no affine
approximation. The Gaussian value is ``max(G(u,v), G((p - c)/sigma))`` with sigma = sqrt(2)/2 px
(a low-pass floor so that edge-on or sub-pixel surfels do not vanish); depth is the intersection
depth when the 3-D term wins, else the centre's depth.

Shared rules (every backend follows them, which is what the agreement tests check):
pixel centres at integer coordinates (OpenCV); surfels sorted by centre depth; a pair counts if
alpha = min(0.99, o G) >= 1/255; compositing stops once transmittance falls below 1e-4 and after
``max_per_pixel`` counted surfels. Outputs, with w_i = alpha_i T_i:

* rgb (H,W,3) = sum w_i c_i + (1 - alpha) background
* alpha (H,W) = sum w_i
* depth (H,W) = sum w_i z_i / alpha (expected depth, 0 where nothing was hit)
* median_depth (H,W) = z of the surfel where transmittance crosses 0.5 (0 if it never does)
* normals (H,W,3) = sum w_i n_i, world frame, each n_i flipped to face the camera (not normalised)
* distortion (H,W) = sum_{i,j<i} w_i w_j (z_i - z_j)^2 (the 2DGS depth-distortion term, metric z)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from .model import Gaussians

ALPHA_MIN = 1.0 / 255.0
ALPHA_MAX = 0.99
T_MIN = 1e-4
LOWPASS_INV_VAR = 2.0  # 1 / sigma^2 with sigma = sqrt(2)/2 px
TILE = 16
_PAIR_CHUNK = 1 << 20


@dataclass
class RenderOutput:
    """One rendered view. Tensors share the Gaussians' device and dtype.

    Attributes:
        rgb: (H,W,3) colour composited over the background.
        alpha: (H,W) accumulated opacity.
        depth: (H,W) expected depth along the optical axis (normalised by alpha; 0 if empty).
        median_depth: (H,W) depth where transmittance crosses 0.5; 0 where alpha never reaches 0.5.
        normals: (H,W,3) alpha-weighted world-frame normals facing the camera.
        distortion: (H,W) 2DGS depth distortion, metres^2.
        n_contrib: (H,W) int64 number of surfels composited per pixel.
        visible: (N,) bool, surfels that contributed to at least one pixel (None for gsplat).
    """

    rgb: Tensor
    alpha: Tensor
    depth: Tensor
    median_depth: Tensor
    normals: Tensor
    distortion: Tensor
    n_contrib: Tensor
    visible: Tensor | None


@dataclass
class Projected:
    """Per-surfel quantities for one camera (differentiable where they come from parameters).

    Attributes:
        T: (N,3,3) homography disc (u,v,1) -> homogeneous pixel; T[:,2] gives camera depth.
        means2d: (N,2) projected centres, pixels.
        depths: (N,) centre depth along the optical axis.
        opacities: (N,) in (0,1).
        colors: (N,3) RGB for this view.
        normals: (N,3) world-frame unit normals flipped towards the camera.
    """

    T: Tensor
    means2d: Tensor
    depths: Tensor
    opacities: Tensor
    colors: Tensor
    normals: Tensor


def _as_tensor(x, like: Tensor) -> Tensor:
    return torch.as_tensor(np.asarray(x) if not isinstance(x, Tensor) else x).to(like.device, like.dtype)


def project(gaussians: Gaussians, K, c2w) -> Projected:
    """Per-surfel camera quantities. K (3,3), c2w (4,4) OpenCV camera-to-world (numpy or torch)."""
    g = gaussians
    K = _as_tensor(K, g.means)
    c2w = _as_tensor(c2w, g.means)
    R_cw, cam = c2w[:3, :3], c2w[:3, 3]
    rot = g.rotations  # (N,3,3)
    s = g.scales
    a_u = (rot[:, :, 0] @ R_cw) * s[:, 0:1]  # tangent u in camera frame, scaled (R_wc @ t_u)
    a_v = (rot[:, :, 1] @ R_cw) * s[:, 1:2]
    p_c = (g.means - cam) @ R_cw  # R_wc (mu - cam)
    M = torch.stack([a_u, a_v, p_c], dim=-1)  # (N,3,3) columns
    T = K @ M
    depths = T[:, 2, 2]
    means2d = T[:, :2, 2] / depths.clamp_min(1e-12)[:, None]
    view = g.means - cam
    view_dirs = view / view.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    n = rot[:, :, 2]
    n = torch.where(((n * view).sum(-1) > 0)[:, None], -n, n)
    return Projected(T, means2d, depths, g.opacities, g.colors(view_dirs), n)


def _bboxes(
    T: np.ndarray, m2d: np.ndarray, z: np.ndarray, o: np.ndarray, W: int, H: int, near: float, far: float
):
    """Conservative integer pixel boxes (inclusive) holding every pixel where alpha >= 1/255.

    3-D term: alpha >= 1/255 needs u^2+v^2 <= r^2 with r^2 = 2 ln(255 o). The image of that disc
    is an ellipse; its vertical tangents x = x0 solve sum_k f_k (T0_k - x0 T2_k)^2 = 0 with
    f = (r^2, r^2, -1) (dual conic), giving the exact x-extent (same for y with T1). Low-pass term:
    |p - c|^2 <= ln(255 o). A disc reaching the near plane gets the whole image.
    Returns x0, x1, y0, y1 (int64) and a keep mask (N,).
    """
    keep = (z > near) & (z < far) & (o >= ALPHA_MIN)
    lo = np.log(np.maximum(255.0 * o, 1.0))
    r2 = 2.0 * lo
    f = np.stack([r2, r2, -np.ones_like(r2)], 1)  # (N,3)
    T0, T1, T2 = T[:, 0], T[:, 1], T[:, 2]
    # nearest depth on the disc: centre depth minus r times the depth slope along the disc
    front = T2[:, 2] - np.sqrt(r2 * (T2[:, 0] ** 2 + T2[:, 1] ** 2)) > near
    a = (f * T2 * T2).sum(1)  # < 0 whenever the disc is in front of the camera
    a = np.where(front & (a < 0), a, -1.0)
    with np.errstate(invalid="ignore"):
        cx, cy = (f * T0 * T2).sum(1) / a, (f * T1 * T2).sum(1) / a
        hx = np.sqrt(np.maximum(cx * cx - (f * T0 * T0).sum(1) / a, 0.0))
        hy = np.sqrt(np.maximum(cy * cy - (f * T1 * T1).sum(1) / a, 0.0))
    px = np.stack([cx - hx, cx + hx], 1)
    py = np.stack([cy - hy, cy + hy], 1)
    lp = np.sqrt(lo)
    eps = 1e-3
    x0 = np.minimum(px.min(1), m2d[:, 0] - lp) - eps
    x1 = np.maximum(px.max(1), m2d[:, 0] + lp) + eps
    y0 = np.minimum(py.min(1), m2d[:, 1] - lp) - eps
    y1 = np.maximum(py.max(1), m2d[:, 1] + lp) + eps
    x0 = np.where(front, x0, 0)
    y0 = np.where(front, y0, 0)
    x1 = np.where(front, x1, W - 1)
    y1 = np.where(front, y1, H - 1)
    with np.errstate(invalid="ignore"):
        x0 = np.clip(np.ceil(x0), 0, W).astype(np.int64)
        y0 = np.clip(np.ceil(y0), 0, H).astype(np.int64)
        x1 = np.clip(np.floor(x1), -1, W - 1).astype(np.int64)
        y1 = np.clip(np.floor(y1), -1, H - 1).astype(np.int64)
    keep &= (x1 >= x0) & (y1 >= y0) & np.isfinite(T.reshape(len(T), -1)).all(1)
    return x0, x1, y0, y1, keep


def _surfel_features(proj: Projected) -> Tensor:
    """(23,N) packed per-surfel features so that each pair needs one gather.

    Columns: A, B, C (3 each) with the ray-plane cross product ``(T0 - x T2) x (T1 - y T2) =
    A - x B - y C`` (A = T0 x T1, B = T2 x T1, C = T0 x T2), then T2 (3), means2d (2), depth,
    opacity, colour (3), normal (3).
    """
    T0, T1, T2 = proj.T[:, 0], proj.T[:, 1], proj.T[:, 2]
    A = torch.linalg.cross(T0, T1, dim=-1)
    B = torch.linalg.cross(T2, T1, dim=-1)
    C = torch.linalg.cross(T0, T2, dim=-1)
    cols = [
        A,
        B,
        C,
        T2,
        proj.means2d,
        proj.depths[:, None],
        proj.opacities[:, None],
        proj.colors,
        proj.normals,
    ]
    return torch.cat(cols, 1).T.contiguous()


def _gather(feat: Tensor, idx: Tensor) -> list[Tensor]:
    """Rows of ``feat`` (F,N) gathered at ``idx`` (P,) as F contiguous (P,) tensors: elementwise maths
    on contiguous rows is ~20x faster on CPU than on strided columns of a (P,F) gather."""
    return [row.index_select(0, idx) for row in feat]


def _eval_pairs(f: list[Tensor], px: Tensor, py: Tensor, near: float):
    """Alpha (P,) and depth (P,) of P (surfel, pixel) pairs; f = 23 gathered feature rows (P,)."""
    cz = f[2] - px * f[5] - py * f[8]
    ok = cz.abs() > 1e-12
    cz = torch.where(ok, cz, 1.0)
    u = (f[0] - px * f[3] - py * f[6]) / cz
    v = (f[1] - px * f[4] - py * f[7]) / cz
    rho3 = u * u + v * v
    dx, dy = px - f[12], py - f[13]
    rho2 = LOWPASS_INV_VAR * (dx * dx + dy * dy)
    use3 = ok & (rho3 <= rho2)
    z3 = f[9] * u + f[10] * v + f[11]
    rho = torch.where(use3, rho3, rho2)
    z = torch.where(use3, z3, f[14])
    alpha = (f[15] * torch.exp(-0.5 * rho)).clamp_max(ALPHA_MAX)
    alpha = torch.where(use3 & (z3 <= near), 0.0, alpha)
    return alpha, z


def _seg_excl_cumsum(x: Tensor, seg_start_of: Tensor) -> Tensor:
    """Exclusive cumulative sum within sorted segments. x (P,), seg_start_of (P,) index of each
    entry's segment start. Done in float64: a global cumsum minus its value at the segment start."""
    c = torch.cumsum(x, 0)
    incl_start = c[seg_start_of] - x[seg_start_of]
    return c - x - incl_start


def _pairs_numpy(proj: Projected, W: int, H: int, near: float, far: float, cap: int):
    """Sorted, filtered (pixel, surfel) pairs (no gradients): returns pixel ids (P,), surfel ids (P,)."""
    with torch.no_grad():
        Tn = proj.T.detach().cpu().double().numpy()
        m2d = proj.means2d.detach().cpu().double().numpy()
        zc = proj.depths.detach().cpu().double().numpy()
        o = proj.opacities.detach().cpu().double().numpy()
        x0, x1, y0, y1, keep = _bboxes(Tn, m2d, zc, o, W, H, near, far)
        ids = np.flatnonzero(keep)
        bw, bh = (x1 - x0 + 1)[ids], (y1 - y0 + 1)[ids]
        cnt = bw * bh
        total = int(cnt.sum())
        empty = np.zeros(0, np.int64)
        if total == 0:
            return empty, empty
        gid = np.repeat(ids, cnt)
        start = np.repeat(np.cumsum(cnt) - cnt, cnt)
        off = np.arange(total, dtype=np.int64) - start
        bwr = np.repeat(bw, cnt)
        pxs = np.repeat(x0[ids], cnt) + off % bwr
        pys = np.repeat(y0[ids], cnt) + off // bwr
        del start, off, bwr
        # alpha test on every candidate pair, in chunks to bound memory
        dev, dt = proj.T.device, proj.T.dtype
        feat = _surfel_features(proj).detach()
        good = np.zeros(total, bool)
        for a in range(0, total, _PAIR_CHUNK):
            b = min(total, a + _PAIR_CHUNK)
            gi = torch.from_numpy(gid[a:b]).to(dev)
            xs = torch.from_numpy(pxs[a:b]).to(dev, dt)
            ys = torch.from_numpy(pys[a:b]).to(dev, dt)
            al, _ = _eval_pairs(_gather(feat, gi), xs, ys, near)
            good[a:b] = (al >= ALPHA_MIN).cpu().numpy()
        gid, pix = gid[good], (pys * W + pxs)[good]
        if len(gid) == 0:
            return empty, empty
        # sort by (pixel, centre depth); numpy's sort is much faster than torch's on CPU
        rank = np.empty(len(zc), np.int64)
        rank[np.argsort(zc, kind="stable")] = np.arange(len(zc))
        order = np.argsort(pix * len(zc) + rank[gid])
        gid, pix = gid[order], pix[order]
        # position within each pixel's list -> cap
        new = np.ones(len(pix), bool)
        new[1:] = pix[1:] != pix[:-1]
        seg_start = np.maximum.accumulate(np.where(new, np.arange(len(pix)), 0))
        pos = np.arange(len(pix)) - seg_start
        sel = pos < cap
        return pix[sel], gid[sel]


def _find_pairs(proj: Projected, W, H, near, far, cap, impl: str = "auto"):
    if impl == "auto":
        try:
            import numba  # noqa: F401

            impl = "numba"
        except ImportError:
            impl = "numpy"
    return (_pairs_numba if impl == "numba" else _pairs_numpy)(proj, W, H, near, far, cap)


def _render_torch(
    g: Gaussians, K, c2w, W, H, background, near, far, cap, pairs: str = "auto"
) -> RenderOutput:
    proj = project(g, K, c2w)
    dev, dt = g.device, g.dtype
    pix_np, gid_np = _find_pairs(proj, W, H, near, far, cap, pairs)
    npx = W * H
    pix = torch.from_numpy(pix_np).to(dev)
    gid = torch.from_numpy(gid_np).to(dev)
    xs = torch.from_numpy((pix_np % W).astype(np.float32)).to(dev, dt)
    ys = torch.from_numpy((pix_np // W).astype(np.float32)).to(dev, dt)
    f = _gather(_surfel_features(proj), gid)
    alpha, z = _eval_pairs(f, xs, ys, near)
    P = len(pix_np)
    new = np.ones(P, bool)
    new[1:] = pix_np[1:] != pix_np[:-1]
    seg_start = torch.from_numpy(np.maximum.accumulate(np.where(new, np.arange(P), 0))).to(dev)
    # transmittance before each pair: exclusive per-pixel cumsum of log(1 - alpha), in float64 so
    # that a cumsum over the whole image minus its value at each pixel's start stays exact
    log_t = torch.log1p(-alpha.double())
    T_excl = torch.exp(_seg_excl_cumsum(log_t, seg_start))
    live = (T_excl >= T_MIN).detach()
    if not bool(live.all()):  # early termination (numba pairs already apply it; numpy pairs do not)
        pix, gid, alpha, z, T_excl = pix[live], gid[live], alpha[live], z[live], T_excl[live]
        f = [r[live] for r in f]
    w = (alpha.double() * T_excl).to(dt)

    def splat(vals: Tensor) -> Tensor:
        out = torch.zeros((npx,) + vals.shape[1:], dtype=vals.dtype, device=dev)
        return out.index_add_(0, pix, vals)

    acc = splat(w)
    rgb = splat(torch.stack([w * f[16], w * f[17], w * f[18]], 1))
    nrm = splat(torch.stack([w * f[19], w * f[20], w * f[21]], 1))
    wz = w * z
    dsum = splat(wz)
    depth = dsum / acc.clamp_min(1e-10)
    bg = torch.as_tensor(background, dtype=dt, device=dev)
    rgb = rgb + (1 - acc)[:, None] * bg
    # median depth: z where transmittance crosses 0.5
    T_after = T_excl * (1 - alpha.double())
    cross = ((T_excl > 0.5) & (T_after <= 0.5)).detach()
    med = torch.zeros(npx, dtype=dt, device=dev).index_add_(0, pix[cross], z[cross])
    # distortion sum_{i,j<i} w_i w_j (z_i - z_j)^2 = acc * sum w dz^2 - (sum w dz)^2 for any shift;
    # shifting by the (detached) expected depth avoids float32 cancellation
    dz = z - depth.detach()[pix]
    wdz = w * dz
    dist = (acc * splat(wdz * dz) - splat(wdz) ** 2).clamp_min(0.0)
    n_contrib = torch.zeros(npx, dtype=torch.int64, device=dev).index_add_(0, pix, torch.ones_like(pix))
    visible = torch.zeros(len(g), dtype=torch.bool, device=dev)
    visible[gid] = True
    return RenderOutput(
        rgb=rgb.reshape(H, W, 3),
        alpha=acc.reshape(H, W),
        depth=depth.reshape(H, W),
        median_depth=med.reshape(H, W),
        normals=nrm.reshape(H, W, 3),
        distortion=dist.reshape(H, W),
        n_contrib=n_contrib.reshape(H, W),
        visible=visible,
    )


# --- numba backend ---------------------------------------------------------------------------
_numba_kernels = None


def _get_numba_kernels():
    global _numba_kernels
    if _numba_kernels is not None:
        return _numba_kernels
    import numba as nb

    @nb.njit(cache=True)
    def bin_tiles(order, x0, x1, y0, y1, n_tx, n_ty):
        """Per-tile surfel lists in depth order, and per-tile bounds on the number of pairs."""
        n_tiles = n_tx * n_ty
        counts = np.zeros(n_tiles + 1, np.int64)
        bound = np.zeros(n_tiles + 1, np.int64)
        for g in order:
            for ty in range(y0[g] // TILE, y1[g] // TILE + 1):
                h = min(y1[g], ty * TILE + TILE - 1) - max(y0[g], ty * TILE) + 1
                for tx in range(x0[g] // TILE, x1[g] // TILE + 1):
                    w = min(x1[g], tx * TILE + TILE - 1) - max(x0[g], tx * TILE) + 1
                    counts[ty * n_tx + tx + 1] += 1
                    bound[ty * n_tx + tx + 1] += w * h
        offsets = np.cumsum(counts)
        fill = offsets[:-1].copy()
        lists = np.empty(offsets[-1], np.int64)
        for g in order:  # depth order in, depth order out: tile lists need no sort
            for ty in range(y0[g] // TILE, y1[g] // TILE + 1):
                for tx in range(x0[g] // TILE, x1[g] // TILE + 1):
                    t = ty * n_tx + tx
                    lists[fill[t]] = g
                    fill[t] += 1
        return offsets, lists, np.cumsum(bound)

    @nb.njit(cache=True)
    def raster(offsets, lists, T, m2d, zc, o, col, nrm, x0, x1, y0, y1, W, H, n_tx, near, cap, out, ncon, vis,
               write, pair_off, pair_pix, pair_gid, tile_count):  # fmt: skip
        """Surfel-major compositing per tile: each surfel (front to back) visits only the pixels of
        its box, so no per-pixel box tests. With ``write``, also emits the composited (pixel, surfel)
        pairs, grouped by pixel and depth-ordered within a pixel, at pair_off[tile]."""
        n_tiles = len(offsets) - 1
        npt = TILE * TILE
        Tr = np.empty(npt)
        cnt = np.empty(npt, np.int64)
        acc = np.empty((npt, 13))  # r g b alpha wz median n0 n1 n2 dist A D D2
        done = np.empty(npt, np.bool_)
        max_bound = 0
        for t in range(n_tiles):
            max_bound = max(max_bound, pair_off[t + 1] - pair_off[t]) if write else 0
        buf_li = np.empty(max_bound, np.int64)
        buf_g = np.empty(max_bound, np.int64)
        start = np.empty(npt + 1, np.int64)
        for t in range(n_tiles):
            tx, ty = t % n_tx, t // n_tx
            px0, py0 = tx * TILE, ty * TILE
            tw, th = min(TILE, W - px0), min(TILE, H - py0)
            Tr[:] = 1.0
            cnt[:] = 0
            acc[:] = 0.0
            done[:] = False
            live = tw * th
            nemit = 0
            for k in range(offsets[t], offsets[t + 1]):
                if live == 0:
                    break
                g = lists[k]
                a0, a1, a2 = T[g, 0, 0], T[g, 0, 1], T[g, 0, 2]
                b0, b1, b2 = T[g, 1, 0], T[g, 1, 1], T[g, 1, 2]
                c0, c1, c2 = T[g, 2, 0], T[g, 2, 1], T[g, 2, 2]
                mx, my, zg, og = m2d[g, 0], m2d[g, 1], zc[g], o[g]
                for py in range(max(y0[g], py0), min(y1[g], py0 + th - 1) + 1):
                    for px in range(max(x0[g], px0), min(x1[g], px0 + tw - 1) + 1):
                        li = (py - py0) * TILE + (px - px0)
                        if done[li]:
                            continue
                        hu0, hu1, hu2 = a0 - px * c0, a1 - px * c1, a2 - px * c2
                        hv0, hv1, hv2 = b0 - py * c0, b1 - py * c1, b2 - py * c2
                        cz = hu0 * hv1 - hu1 * hv0
                        dx, dy = px - mx, py - my
                        rho = LOWPASS_INV_VAR * (dx * dx + dy * dy)
                        z = zg
                        if abs(cz) > 1e-12:
                            u = (hu1 * hv2 - hu2 * hv1) / cz
                            v = (hu2 * hv0 - hu0 * hv2) / cz
                            rho3 = u * u + v * v
                            if rho3 <= rho:
                                z3 = c0 * u + c1 * v + c2
                                if z3 <= near:
                                    continue
                                rho = rho3
                                z = z3
                        al = min(ALPHA_MAX, og * math.exp(-0.5 * rho))
                        if al < ALPHA_MIN:
                            continue
                        Tl = Tr[li]
                        w = al * Tl
                        ac = acc[li]
                        ac[0] += w * col[g, 0]
                        ac[1] += w * col[g, 1]
                        ac[2] += w * col[g, 2]
                        ac[3] += w
                        ac[4] += w * z
                        T_next = Tl * (1.0 - al)
                        if Tl > 0.5 and T_next <= 0.5:
                            ac[5] = z
                        ac[6] += w * nrm[g, 0]
                        ac[7] += w * nrm[g, 1]
                        ac[8] += w * nrm[g, 2]
                        ac[9] += w * (z * z * ac[10] - 2.0 * z * ac[11] + ac[12])
                        ac[10] += w
                        ac[11] += w * z
                        ac[12] += w * z * z
                        Tr[li] = T_next
                        cnt[li] += 1
                        vis[g] = True
                        if write:
                            buf_li[nemit] = li
                            buf_g[nemit] = g
                            nemit += 1
                        # nothing after this can count: the next pair would see T < T_MIN or the cap
                        if T_next < T_MIN or cnt[li] >= cap:
                            done[li] = True
                            live -= 1
            for ly in range(th):
                for lx in range(tw):
                    li = ly * TILE + lx
                    ac = acc[li]
                    py, px = py0 + ly, px0 + lx
                    out[py, px, 0] = ac[0]
                    out[py, px, 1] = ac[1]
                    out[py, px, 2] = ac[2]
                    out[py, px, 3] = ac[3]
                    out[py, px, 4] = ac[4] / max(ac[3], 1e-10)
                    out[py, px, 5] = ac[5]
                    out[py, px, 6] = ac[6]
                    out[py, px, 7] = ac[7]
                    out[py, px, 8] = ac[8]
                    out[py, px, 9] = ac[9]
                    ncon[py, px] = cnt[li]
            if write:
                # counting sort of this tile's pairs by pixel (stable: keeps depth order)
                start[0] = 0
                for li in range(npt):
                    start[li + 1] = start[li] + cnt[li]
                base = pair_off[t]
                for e in range(nemit):
                    li = buf_li[e]
                    j = base + start[li]
                    start[li] += 1
                    pair_pix[j] = (py0 + li // TILE) * W + px0 + li % TILE
                    pair_gid[j] = buf_g[e]
                tile_count[t] = nemit

    @nb.njit(cache=True)
    def composite_backward(feat, pix, gid, W, bg, near, cap, g_rgb, g_acc, g_dep, g_med, g_nrm, g_dist, grad):
        """Gradients of the composited outputs w.r.t. the per-surfel features (N,22) (the rows of
        :func:`_surfel_features`), for the pairs ``pix``/``gid`` (grouped by pixel, front to back).
        Per pixel: recompute alpha, depth and transmittance of its pairs, then walk them back to
        front (dL/dalpha_k = T_k G_k - sum_{i>k} G_i w_i / (1 - alpha_k), G = dL/dw)."""
        P = len(pix)
        a_ = np.empty(cap)
        z_ = np.empty(cap)
        t_ = np.empty(cap)
        u_ = np.empty(cap)
        v_ = np.empty(cap)
        cz_ = np.empty(cap)
        e_ = np.empty(cap)
        dx_ = np.empty(cap)
        dy_ = np.empty(cap)
        use3_ = np.empty(cap, np.bool_)
        clamp_ = np.empty(cap, np.bool_)
        i0 = 0
        while i0 < P:
            p = pix[i0]
            i1 = i0 + 1
            while i1 < P and pix[i1] == p:
                i1 += 1
            n = i1 - i0
            x = float(p % W)
            y = float(p // W)
            T = 1.0
            acc = 0.0
            D = 0.0
            med_k = -1
            for k in range(n):
                f = feat[gid[i0 + k]]
                cz = f[2] - x * f[5] - y * f[8]
                dx, dy = x - f[12], y - f[13]
                rho = LOWPASS_INV_VAR * (dx * dx + dy * dy)
                z = f[14]
                use3 = False
                u = v = 0.0
                if abs(cz) > 1e-12:
                    u = (f[0] - x * f[3] - y * f[6]) / cz
                    v = (f[1] - x * f[4] - y * f[7]) / cz
                    r3 = u * u + v * v
                    if r3 <= rho:
                        rho = r3
                        z = f[9] * u + f[10] * v + f[11]
                        use3 = True
                e = math.exp(-0.5 * rho)
                al = f[15] * e
                cl = al > ALPHA_MAX
                if cl:
                    al = ALPHA_MAX
                a_[k], z_[k], t_[k], u_[k], v_[k], cz_[k], e_[k] = al, z, T, u, v, cz, e
                dx_[k], dy_[k], use3_[k], clamp_[k] = dx, dy, use3, cl
                w = al * T
                acc += w
                D += w * z
                T_next = T * (1.0 - al)
                if T > 0.5 and T_next <= 0.5:
                    med_k = k
                T = T_next
            accc = max(acc, 1e-10)
            depth = D / accc
            S1 = 0.0
            S2 = 0.0
            for k in range(n):
                w = a_[k] * t_[k]
                d = z_[k] - depth
                S1 += w * d
                S2 += w * d * d
            gdist = g_dist[p] if acc * S2 - S1 * S1 > 0.0 else 0.0
            gr0, gr1, gr2 = g_rgb[p, 0], g_rgb[p, 1], g_rgb[p, 2]
            gn0, gn1, gn2 = g_nrm[p, 0], g_nrm[p, 1], g_nrm[p, 2]
            gd = g_dep[p]
            G0 = g_acc[p] - (bg[0] * gr0 + bg[1] * gr1 + bg[2] * gr2)
            suffix = 0.0
            for k in range(n - 1, -1, -1):
                g = gid[i0 + k]
                f = feat[g]
                al, z, Tk = a_[k], z_[k], t_[k]
                w = al * Tk
                d = z - depth
                G = G0 + f[16] * gr0 + f[17] * gr1 + f[18] * gr2 + f[19] * gn0 + f[20] * gn1 + f[21] * gn2
                G += gd * (d / acc if acc >= 1e-10 else z / 1e-10)
                G += gdist * (S2 + acc * d * d - 2.0 * S1 * d)
                dz = w * gd / accc + 2.0 * w * gdist * (acc * d - S1)
                if k == med_k:
                    dz += g_med[p]
                da = Tk * G - suffix / (1.0 - al)
                suffix += G * w
                gg = grad[g]
                gg[16] += w * gr0
                gg[17] += w * gr1
                gg[18] += w * gr2
                gg[19] += w * gn0
                gg[20] += w * gn1
                gg[21] += w * gn2
                drho = 0.0
                if not clamp_[k]:
                    gg[15] += da * e_[k]
                    drho = -0.5 * da * al
                if use3_[k]:
                    u, v, cz = u_[k], v_[k], cz_[k]
                    gg[9] += dz * u
                    gg[10] += dz * v
                    gg[11] += dz
                    du = 2.0 * u * drho + dz * f[9]
                    dv = 2.0 * v * drho + dz * f[10]
                    dnu, dnv = du / cz, dv / cz
                    dcz = -(du * u + dv * v) / cz
                    gg[0] += dnu
                    gg[3] -= x * dnu
                    gg[6] -= y * dnu
                    gg[1] += dnv
                    gg[4] -= x * dnv
                    gg[7] -= y * dnv
                    gg[2] += dcz
                    gg[5] -= x * dcz
                    gg[8] -= y * dcz
                else:
                    gg[14] += dz
                    gg[12] -= 2.0 * LOWPASS_INV_VAR * dx_[k] * drho
                    gg[13] -= 2.0 * LOWPASS_INV_VAR * dy_[k] * drho
            i0 = i1

    _numba_kernels = (bin_tiles, raster, composite_backward)
    return _numba_kernels


_PROJECTED = ("T", "means2d", "depths", "opacities", "colors", "normals")


def _numba_prepare(proj: Projected, W, H, near, far):
    """Numpy float64 copies of the projected surfels, boxes and depth-ordered tile lists."""
    a = {k: np.ascontiguousarray(getattr(proj, k).detach().cpu().double().numpy()) for k in _PROJECTED}
    return _numba_prepare_arrays(a, W, H, near, far)


def _numba_prepare_arrays(a: dict, W, H, near, far):
    """:func:`_numba_prepare` on projected surfels given as contiguous float64 numpy arrays."""
    x0, x1, y0, y1, keep = _bboxes(a["T"], a["means2d"], a["depths"], a["opacities"], W, H, near, far)
    ids = np.flatnonzero(keep)
    order = ids[np.argsort(a["depths"][ids], kind="stable")]
    n_tx, n_ty = (W + TILE - 1) // TILE, (H + TILE - 1) // TILE
    bin_tiles = _get_numba_kernels()[0]
    offsets, lists, bound = bin_tiles(order, x0, x1, y0, y1, n_tx, n_ty)
    return a, (x0, x1, y0, y1), offsets, lists, bound, n_tx


def _numba_raster(proj: Projected, W, H, near, far, cap, write_pairs: bool):
    return _numba_raster_prepared(_numba_prepare(proj, W, H, near, far), W, H, near, cap, write_pairs)


def raster_projected(arrays: dict, width: int, height: int, near: float, far: float, cap: int = 256):
    """Forward-only numba compositing of already projected surfels, without torch: ``arrays``
    holds contiguous float64 numpy arrays named as :class:`Projected`'s fields (T (N,3,3),
    means2d (N,2), depths, opacities (N,), colors, normals (N,3)), e.g. from a caller that
    projects a few hundred moved surfels itself. Returns the (H, W, 10) float64 buffer of
    :func:`render`'s numba path without background: rgb 0:3, alpha 3, depth 4, median depth 5,
    normals 6:9, distortion 9."""
    prepared = _numba_prepare_arrays(arrays, width, height, near, far)
    return _numba_raster_prepared(prepared, width, height, near, cap, False)[0]


def _numba_raster_prepared(prepared, W, H, near, cap, write_pairs: bool):
    raster = _get_numba_kernels()[1]
    a, (x0, x1, y0, y1), offsets, lists, bound, n_tx = prepared
    out = np.zeros((H, W, 10))
    ncon = np.zeros((H, W), np.int64)
    vis = np.zeros(len(a["depths"]), np.bool_)
    n_tiles = len(offsets) - 1
    if write_pairs:
        pair_pix = np.empty(int(bound[-1]), np.int64)
        pair_gid = np.empty(int(bound[-1]), np.int64)
        pair_off = bound
    else:
        pair_pix = pair_gid = np.zeros(0, np.int64)
        pair_off = np.zeros(n_tiles + 1, np.int64)
    tile_count = np.zeros(n_tiles, np.int64)
    raster(offsets, lists, a["T"], a["means2d"], a["depths"], a["opacities"], a["colors"], a["normals"],
           x0, x1, y0, y1, W, H, n_tx, float(near), int(cap), out, ncon, vis,
           write_pairs, pair_off, pair_pix, pair_gid, tile_count)  # fmt: skip
    if not write_pairs:
        return out, ncon, vis, None, None
    # keep the filled head of each tile's slot
    total = int(tile_count.sum())
    first = np.repeat(pair_off[:-1] - (np.cumsum(tile_count) - tile_count), tile_count)
    idx = np.arange(total, dtype=np.int64) + first
    return out, ncon, vis, pair_pix[idx], pair_gid[idx]


def _pairs_numba(proj: Projected, W: int, H: int, near: float, far: float, cap: int):
    """Same pairs as :func:`_pairs_numpy` (grouped by pixel, tile by tile), found by the compiled
    loop in one pass."""
    *_, pix, gid = _numba_raster(proj, W, H, near, far, cap, write_pairs=True)
    return pix, gid


class _CompositeFn(torch.autograd.Function):
    """The numba-composited outputs (no background) as a function of the per-surfel features
    (N,22): forward returns the raster's outputs, backward runs ``composite_backward`` on the same
    (pixel, surfel) pairs."""

    @staticmethod
    def forward(ctx, feat, out, pix, gid, near, cap):
        ctx.save_for_backward(feat)
        ctx.meta = (pix, gid, out.shape[1], near, cap)
        o = torch.from_numpy(out).to(feat.device, feat.dtype)
        return tuple(o[..., a:b].squeeze(-1).contiguous() if b - a == 1 else o[..., a:b].contiguous()
                     for a, b in ((0, 3), (3, 4), (4, 5), (5, 6), (6, 9), (9, 10)))  # fmt: skip

    @staticmethod
    def backward(ctx, g_rgb, g_acc, g_dep, g_med, g_nrm, g_dist):
        (feat,) = ctx.saved_tensors
        pix, gid, W, near, cap = ctx.meta
        grads = (g_rgb, g_acc, g_dep, g_med, g_nrm, g_dist)
        n_img = next(x.shape[0] * x.shape[1] for x in grads if x is not None)

        def arr(t, *shape):
            if t is None:
                return np.zeros((n_img, *shape))
            return np.ascontiguousarray(t.detach().cpu().double().numpy().reshape(n_img, *shape))

        f64 = np.ascontiguousarray(feat.detach().cpu().double().numpy())
        grad = np.zeros_like(f64)
        if len(pix):
            _get_numba_kernels()[2](f64, pix, gid, int(W), np.zeros(3), float(near), int(cap), arr(g_rgb, 3),
                                    arr(g_acc), arr(g_dep), arr(g_med), arr(g_nrm, 3), arr(g_dist), grad)  # fmt: skip
        return torch.from_numpy(grad).to(feat.device, feat.dtype), None, None, None, None, None


def _render_numba_grad(g: Gaussians, K, c2w, W, H, background, near, far, cap) -> RenderOutput:
    """Differentiable numba path: features with autograd (cheap, per surfel), the per-pair work
    (forward raster, backward compositing) in compiled loops."""
    proj = project(g, K, c2w)
    out, ncon, vis, pix, gid = _numba_raster(proj, W, H, near, far, cap, write_pairs=True)
    feat = _surfel_features(proj).T  # (N,22) view: one row per surfel
    bg = np.asarray(background, float)
    rgb, alpha, depth, med, nrm, dist = _CompositeFn.apply(feat, out, pix, gid, near, cap)
    rgb = rgb + (1 - alpha)[..., None] * torch.as_tensor(bg, dtype=g.dtype, device=g.device)
    return RenderOutput(
        rgb=rgb,
        alpha=alpha,
        depth=depth,
        median_depth=med,
        normals=nrm,
        distortion=dist,
        n_contrib=torch.from_numpy(ncon).to(g.device),
        visible=torch.from_numpy(vis).to(g.device),
    )


def _render_numba(g: Gaussians, K, c2w, W, H, background, near, far, cap) -> RenderOutput:
    if torch.is_grad_enabled() and any(t.requires_grad for t in g.params().values()):
        return _render_numba_grad(g, K, c2w, W, H, background, near, far, cap)
    with torch.no_grad():
        proj = project(g.detach(), K, c2w)
    out, ncon, vis, _, _ = _numba_raster(proj, W, H, near, far, cap, write_pairs=False)
    bg = np.asarray(background, float)
    out[..., :3] += (1.0 - out[..., 3:4]) * bg

    def t(a):
        return torch.from_numpy(np.ascontiguousarray(a)).to(g.device, g.dtype)

    return RenderOutput(
        rgb=t(out[..., :3]),
        alpha=t(out[..., 3]),
        depth=t(out[..., 4]),
        median_depth=t(out[..., 5]),
        normals=t(out[..., 6:9]),
        distortion=t(out[..., 9]),
        n_contrib=torch.from_numpy(ncon).to(g.device),
        visible=torch.from_numpy(vis).to(g.device),
    )


# --- gsplat backend --------------------------------------------------------------------------
def _render_gsplat(g: Gaussians, K, c2w, W, H, background, near, far, cap) -> RenderOutput:
    if not torch.cuda.is_available():
        raise RuntimeError(
            "render(backend='gsplat') needs a CUDA GPU: gsplat's rasterization_2dgs runs only on CUDA, "
            "and torch.cuda.is_available() is False on this machine. Use backend='torch' "
            "(differentiable) or backend='numba' (fast forward) on CPU."
        )
    try:
        from gsplat import rasterization_2dgs
    except ImportError as exc:
        raise RuntimeError(
            "render(backend='gsplat') needs the optional 'gsplat' package (pip install gsplat; it compiles "
            f"its CUDA kernels on first use with an nvcc matching torch's CUDA): {exc}"
        ) from exc
    dev = g.device if g.device.type == "cuda" else torch.device("cuda")
    gg = g.to(dev)
    dt = gg.dtype
    c2w_t = _as_tensor(c2w, gg.means)
    viewmat = torch.linalg.inv(c2w_t)  # world-to-camera, OpenCV axes: what gsplat expects
    Kg = _as_tensor(K, gg.means).clone()
    Kg[0, 2] += 0.5  # gsplat samples pixel centres at (i + 0.5, j + 0.5); ours are at (i, j)
    Kg[1, 2] += 0.5
    scales = torch.cat([gg.scales, torch.zeros_like(gg.scales[:, :1])], 1)  # 2DGS ignores the 3rd axis
    if gg.sh_rest.shape[1]:
        colors, sh_degree = torch.cat([gg.sh_dc[:, None], gg.sh_rest], 1), gg.sh_degree
    else:
        colors, sh_degree = gg.colors(), None
    bg = torch.as_tensor(background, dtype=dt, device=dev)[None]
    rc, ra, rn, _surf_n, rd, rm, _meta = rasterization_2dgs(
        means=gg.means,
        quats=gg.quats,
        scales=scales,
        opacities=gg.opacities,
        colors=colors,
        viewmats=viewmat[None],
        Ks=Kg[None],
        width=W,
        height=H,
        near_plane=near,
        far_plane=far,
        sh_degree=sh_degree,
        backgrounds=bg,
        render_mode="RGB+ED",
        packed=False,
    )
    alpha = ra[0, ..., 0]
    return RenderOutput(
        rgb=rc[0, ..., :3],
        alpha=alpha,
        depth=rc[0, ..., 3],
        median_depth=rm[0, ..., 0],
        normals=rn[0],
        distortion=rd[0, ..., 0],
        n_contrib=torch.zeros((H, W), dtype=torch.int64, device=dev),
        visible=None,
    )


_BACKENDS = {"torch": _render_torch, "numba": _render_numba, "gsplat": _render_gsplat}


def render(
    gaussians: Gaussians,
    K,
    c2w,
    width: int,
    height: int,
    backend: str = "torch",
    background=(0.0, 0.0, 0.0),
    near: float = 0.01,
    far: float = 100.0,
    max_per_pixel: int = 256,
) -> RenderOutput:
    """Render surfels into one W x H view.

    Args:
        gaussians: N surfels (see :class:`pwtf.splat.model.Gaussians`).
        K: (3,3) pinhole intrinsics, pixel centres at integer coordinates.
        c2w: (4,4) camera-to-world, OpenCV axes (x right, y down, z forward).
        width, height: image size in pixels.
        backend: "torch" (differentiable), "numba" (forward, CPU) or "gsplat" (CUDA).
        background: RGB composited behind the surfels.
        near, far: surfels whose centre depth is outside (near, far) are culled.
        max_per_pixel: at most this many surfels are composited per pixel (torch/numba).
    """
    try:
        fn = _BACKENDS[backend]
    except KeyError:
        raise ValueError(f"unknown render backend {backend!r}; choose one of {sorted(_BACKENDS)}") from None
    return fn(
        gaussians, K, c2w, int(width), int(height), background, float(near), float(far), int(max_per_pixel)
    )
