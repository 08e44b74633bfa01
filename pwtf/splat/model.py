"""2D Gaussian surfels (2DGS) as a plain dataclass of tensors.

A surfel is a flat elliptical Gaussian disc: centre ``means``, orientation ``quats`` (wxyz; the
rotation's first two columns span the disc, the third is its normal) and two standard deviations
``exp(log_scales)`` along the disc axes. Colour is stored as spherical-harmonic coefficients as in
3DGS (``rgb = 0.5 + C0 * sh_dc`` for degree 0); opacity as a logit. ``object_id`` says which
object a surfel belongs to (0 = static scene), so planners can move object surfels rigidly.

Shapes use N = number of surfels, K = number of higher-order SH coefficients per channel
(0, 3, 8 or 15 for degree 0..3).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

SH_C0 = 0.28209479177387814  # 1 / (2 sqrt(pi)): the constant band of real SH
_PARAMS = ("means", "quats", "log_scales", "opacity_logits", "sh_dc", "sh_rest")


@dataclass
class Gaussians:
    """A set of N 2D Gaussian surfels.

    Attributes:
        means: (N,3) centres, world frame, metres.
        quats: (N,4) orientation quaternions, wxyz, not necessarily normalised.
        log_scales: (N,2) log standard deviations along the disc's two tangent axes.
        opacity_logits: (N,) opacity before the sigmoid.
        sh_dc: (N,3) degree-0 SH coefficient per RGB channel.
        sh_rest: (N,K,3) higher-order SH coefficients (K = (degree+1)^2 - 1; K = 0 allowed).
        object_id: (N,) int64 object label, 0 = static scene.
    """

    means: Tensor
    quats: Tensor
    log_scales: Tensor
    opacity_logits: Tensor
    sh_dc: Tensor
    sh_rest: Tensor
    object_id: Tensor

    def __post_init__(self):
        n = self.means.shape[0]
        expect = {
            "means": (n, 3),
            "quats": (n, 4),
            "log_scales": (n, 2),
            "opacity_logits": (n,),
            "sh_dc": (n, 3),
            "object_id": (n,),
        }
        for name, shape in expect.items():
            got = tuple(getattr(self, name).shape)
            if got != shape:
                raise ValueError(f"Gaussians.{name} has shape {got}, expected {shape}")
        if self.sh_rest.ndim != 3 or self.sh_rest.shape[0] != n or self.sh_rest.shape[2] != 3:
            raise ValueError(f"Gaussians.sh_rest has shape {tuple(self.sh_rest.shape)}, expected ({n},K,3)")
        if self.sh_rest.shape[1] not in (0, 3, 8, 15):
            raise ValueError(f"Gaussians.sh_rest has K={self.sh_rest.shape[1]}; K must be 0, 3, 8 or 15")

    # --- derived quantities -------------------------------------------------------------
    def __len__(self) -> int:
        return self.means.shape[0]

    @property
    def sh_degree(self) -> int:
        return int(round(math.sqrt(self.sh_rest.shape[1] + 1))) - 1

    @property
    def scales(self) -> Tensor:
        """(N,2) standard deviations along the tangent axes."""
        return torch.exp(self.log_scales)

    @property
    def opacities(self) -> Tensor:
        """(N,) opacities in (0,1)."""
        return torch.sigmoid(self.opacity_logits)

    @property
    def rotations(self) -> Tensor:
        """(N,3,3) rotation matrices; columns = tangent u, tangent v, normal."""
        return quat_to_rotmat(self.quats)

    @property
    def normals(self) -> Tensor:
        """(N,3) unit disc normals (sign arbitrary: renderers flip them towards the camera)."""
        return self.rotations[:, :, 2]

    @property
    def device(self) -> torch.device:
        return self.means.device

    @property
    def dtype(self) -> torch.dtype:
        return self.means.dtype

    # --- functional helpers -------------------------------------------------------------
    def params(self) -> dict[str, Tensor]:
        """The float tensors an optimiser updates, by name."""
        return {k: getattr(self, k) for k in _PARAMS}

    def replace(self, **changes) -> Gaussians:
        return dataclasses.replace(self, **changes)

    def to(self, device=None, dtype=None) -> Gaussians:
        """Move to a device and/or cast float tensors to ``dtype`` (object_id stays int64)."""
        out = {k: v.to(device=device, dtype=dtype) for k, v in self.params().items()}
        return Gaussians(**out, object_id=self.object_id.to(device=device))

    def detach(self) -> Gaussians:
        return Gaussians(**{k: v.detach() for k, v in self.params().items()}, object_id=self.object_id)

    def clone(self) -> Gaussians:
        return Gaussians(
            **{k: v.detach().clone() for k, v in self.params().items()}, object_id=self.object_id.clone()
        )

    def requires_grad_(self, flag: bool = True) -> Gaussians:
        for v in self.params().values():
            v.requires_grad_(flag)
        return self

    def select(self, index: Tensor) -> Gaussians:
        """Subset by boolean mask or integer index (N',)."""
        return Gaussians(**{k: v[index] for k, v in self.params().items()}, object_id=self.object_id[index])

    @staticmethod
    def cat(parts: list[Gaussians]) -> Gaussians:
        fields = {
            f.name: torch.cat([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(Gaussians)
        }
        return Gaussians(**fields)

    def state_dict(self) -> dict[str, Tensor]:
        """Tensors only, so ``torch.load(..., weights_only=True)`` can read it back."""
        return {f.name: getattr(self, f.name).detach().cpu() for f in dataclasses.fields(Gaussians)}

    @staticmethod
    def from_state_dict(state: dict[str, Tensor]) -> Gaussians:
        return Gaussians(**{f.name: state[f.name] for f in dataclasses.fields(Gaussians)})

    def transformed(self, T, mask: Tensor | None = None) -> Gaussians:
        """Surfels moved by a rigid 4x4 world transform ``T`` (e.g. a simulated object pose change).

        Only rows in ``mask`` (N,) bool move (default: all). Means and orientations are exact; SH
        bands above 0 are not rotated (view-dependent colour stays in the old frame).
        """
        T = torch.as_tensor(np.asarray(T) if not isinstance(T, Tensor) else T).to(self.device, self.dtype)
        R, t = T[:3, :3], T[:3, 3]
        q_T = torch.as_tensor(
            rotmat_to_quat(R.detach().cpu().numpy()[None]), dtype=self.dtype, device=self.device
        )
        means = self.means @ R.T + t
        quats = quat_multiply(q_T.expand_as(self.quats), self.quats)
        if mask is not None:
            m = mask.to(self.device)[:, None]
            means = torch.where(m, means, self.means)
            quats = torch.where(m, quats, self.quats)
        return self.replace(means=means, quats=quats)

    def colors(self, view_dirs: Tensor | None = None) -> Tensor:
        """(N,3) RGB, clamped at 0. ``view_dirs`` (N,3) unit vectors camera -> surfel (needed if degree > 0)."""
        return sh_to_rgb(self.sh_dc, self.sh_rest, view_dirs)


# --- rotations ------------------------------------------------------------------------------
def quat_to_rotmat(quats: Tensor) -> Tensor:
    """(N,4) wxyz quaternions (any norm) -> (N,3,3) rotation matrices."""
    q = quats / quats.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(q.shape[:-1] + (3, 3))  # fmt: skip


def quat_multiply(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product of (N,4) wxyz quaternions: rotation ``a`` after rotation ``b``."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def rotmat_to_quat(R: np.ndarray) -> np.ndarray:
    """(N,3,3) rotation matrices -> (N,4) wxyz unit quaternions (numpy; used at init)."""
    from scipy.spatial.transform import Rotation

    xyzw = Rotation.from_matrix(np.asarray(R, float)).as_quat()
    return np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)


def quats_with_normals(normals: np.ndarray) -> np.ndarray:
    """(N,3) normals -> (N,4) wxyz quaternions whose rotation's third column is the normal."""
    n = np.asarray(normals, float)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    helper = np.where(np.abs(n[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(helper, n)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(n, u)
    return rotmat_to_quat(np.stack([u, v, n], axis=2))


# --- spherical harmonics ----------------------------------------------------------------------
_C1 = 0.4886025119029199
_C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
_C3 = (
    -0.5900435899266435,
    2.890611442640554,
    -0.4570457994644658,
    0.3731763325901154,
    -0.4570457994644658,
    1.445305721320277,
    -0.5900435899266435,
)


def sh_basis(dirs: Tensor, degree: int) -> Tensor:
    """(N,3) unit directions -> (N,(degree+1)^2 - 1) real SH basis values, bands 1..degree (3DGS order)."""
    x, y, z = dirs.unbind(-1)
    out = []
    if degree >= 1:
        out += [-_C1 * y, _C1 * z, -_C1 * x]
    if degree >= 2:
        xx, yy, zz, xy, yz, xz = x * x, y * y, z * z, x * y, y * z, x * z
        out += [_C2[0] * xy, _C2[1] * yz, _C2[2] * (2 * zz - xx - yy), _C2[3] * xz, _C2[4] * (xx - yy)]
    if degree >= 3:
        out += [
            _C3[0] * y * (3 * xx - yy),
            _C3[1] * xy * z,
            _C3[2] * y * (4 * zz - xx - yy),
            _C3[3] * z * (2 * zz - 3 * xx - 3 * yy),
            _C3[4] * x * (4 * zz - xx - yy),
            _C3[5] * z * (xx - yy),
            _C3[6] * x * (xx - 3 * yy),
        ]
    return torch.stack(out, dim=-1) if out else dirs.new_zeros(dirs.shape[:-1] + (0,))


def sh_to_rgb(sh_dc: Tensor, sh_rest: Tensor, view_dirs: Tensor | None = None) -> Tensor:
    """Evaluate SH colour. sh_dc (N,3), sh_rest (N,K,3), view_dirs (N,3) -> (N,3) RGB >= 0."""
    rgb = 0.5 + SH_C0 * sh_dc
    k = sh_rest.shape[1]
    if k:
        if view_dirs is None:
            raise ValueError("view_dirs are needed to evaluate SH colour of degree > 0")
        degree = int(round(math.sqrt(k + 1))) - 1
        basis = sh_basis(view_dirs, degree)  # (N,K)
        rgb = rgb + (basis[:, :, None] * sh_rest).sum(1)
    return rgb.clamp_min(0.0)


def rgb_to_sh_dc(rgb):
    """Inverse of the degree-0 colour map: RGB in [0,1] -> SH DC coefficient."""
    return (rgb - 0.5) / SH_C0


# --- initialisation ------------------------------------------------------------------------
def from_points(
    points: np.ndarray,
    colors: np.ndarray,
    *,
    normals: str | np.ndarray = "random",
    opacity: float = 0.1,
    sh_degree: int = 0,
    scale_factor: float = 1.0,
    object_id: np.ndarray | None = None,
    seed: int = 0,
    dtype: torch.dtype = torch.float32,
    device: str | torch.device = "cpu",
) -> Gaussians:
    """Surfels at ``points`` (N,3) with ``colors`` (N,3) in [0,1] (or 0..255 uint8), e.g. SfM points.

    Both disc scales start at the mean distance to the 3 nearest neighbours (times
    ``scale_factor``), so the discs roughly tile the point cloud. ``normals`` is "random"
    (uniform rotations), "up" (+z, for a tabletop), "pca" (the least-variance direction of the
    8 nearest points: discs start tangent to the sampled surface) or an (N,3) array.
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points, float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ValueError(f"points must be (N,3) with N > 0, got {pts.shape}")
    cols = np.asarray(colors)
    cols = cols / 255.0 if cols.dtype == np.uint8 else cols.astype(float)
    n = len(pts)
    rng = np.random.default_rng(seed)
    if n > 1:
        k = min(4, n)
        dist, _ = cKDTree(pts).query(pts, k=k)
        nn = np.sqrt((dist[:, 1:] ** 2).mean(1))
        nn = np.maximum(nn, 1e-7)
    else:
        nn = np.full(1, 0.01)
    log_s = np.log(nn * scale_factor)[:, None].repeat(2, 1)
    if isinstance(normals, str) and normals == "pca" and n >= 3:
        _, idx = cKDTree(pts).query(pts, k=min(8, n))
        nb = pts[idx] - pts[idx].mean(1, keepdims=True)
        _, vecs = np.linalg.eigh(np.einsum("nki,nkj->nij", nb, nb))
        normals = vecs[:, :, 0]  # eigenvector of the smallest eigenvalue
    elif isinstance(normals, str) and normals == "pca":
        normals = "up"
    if isinstance(normals, str):
        if normals == "random":
            q = rng.normal(size=(n, 4))
            q /= np.linalg.norm(q, axis=1, keepdims=True)
        elif normals == "up":
            q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        else:
            raise ValueError(f"normals must be 'random', 'up', 'pca' or an (N,3) array, got {normals!r}")
    else:
        q = quats_with_normals(normals)
    k_rest = (sh_degree + 1) ** 2 - 1
    logit = math.log(opacity / (1 - opacity))
    oid = np.zeros(n, np.int64) if object_id is None else np.asarray(object_id, np.int64)

    def t(a):
        return torch.as_tensor(np.asarray(a), dtype=dtype, device=device).contiguous()

    return Gaussians(
        means=t(pts),
        quats=t(q),
        log_scales=t(log_s),
        opacity_logits=t(np.full(n, logit)),
        sh_dc=t(rgb_to_sh_dc(np.clip(cols, 0, 1))),
        sh_rest=torch.zeros(n, k_rest, 3, dtype=dtype, device=device),
        object_id=torch.as_tensor(oid, dtype=torch.int64, device=device),
    )


def random_gaussians(
    n: int,
    *,
    center=(0.0, 0.0, 0.0),
    extent: float = 0.5,
    scale_range=(0.01, 0.05),
    opacity_range=(0.3, 0.95),
    sh_degree: int = 0,
    seed: int = 0,
    dtype: torch.dtype = torch.float32,
) -> Gaussians:
    """N random surfels in a cube of half-size ``extent`` around ``center`` (tests, benchmarks)."""
    g = torch.Generator().manual_seed(seed)

    def u(*shape):
        return torch.rand(*shape, generator=g, dtype=dtype)

    lo, hi = math.log(scale_range[0]), math.log(scale_range[1])
    o = opacity_range[0] + (opacity_range[1] - opacity_range[0]) * u(n)
    k_rest = (sh_degree + 1) ** 2 - 1
    return Gaussians(
        means=torch.tensor(center, dtype=dtype) + extent * (2 * u(n, 3) - 1),
        quats=torch.randn(n, 4, generator=g, dtype=dtype),
        log_scales=lo + (hi - lo) * u(n, 2),
        opacity_logits=torch.log(o / (1 - o)),
        sh_dc=rgb_to_sh_dc(u(n, 3)),
        sh_rest=0.1 * torch.randn(n, k_rest, 3, generator=g, dtype=dtype),
        object_id=torch.zeros(n, dtype=torch.int64),
    )
