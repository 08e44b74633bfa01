"""The table plane by RANSAC over mesh vertices, and heights above it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pwtf.io import StageError


@dataclass
class Plane:
    """Points x with ``normal . x + offset = 0``; ``normal`` points up (+z side)."""

    normal: np.ndarray
    offset: float
    inliers: int = 0

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of (N,3) points above the plane."""
        return np.asarray(points) @ self.normal + self.offset

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N,3) points dropped onto the plane along its normal."""
        pts = np.asarray(points, float)
        return pts - self.height(pts)[:, None] * self.normal

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        """Two unit vectors spanning the plane (the first close to x)."""
        e1 = np.array([1.0, 0.0, 0.0]) - self.normal[0] * self.normal
        e1 /= np.linalg.norm(e1)
        return e1, np.cross(self.normal, e1)

    def to_dict(self) -> dict:
        return {"normal": self.normal.tolist(), "offset": float(self.offset), "inliers": int(self.inliers)}


def fit_plane(
    points: np.ndarray,
    iterations: int = 300,
    threshold: float = 0.003,
    max_tilt_deg: float = 20.0,
    seed: int = 0,
    path=None,
) -> Plane:
    """The dominant near-horizontal plane: RANSAC, then a least-squares refit on its inliers.

    Among near-horizontal planes with many inliers the lowest-lying wins ties (a table under
    boxes has more support than their tops anyway)."""
    pts = np.asarray(points, float)
    if len(pts) < 3:
        raise StageError(
            "segment",
            f"the scene mesh has {len(pts)} vertices: no table plane to find",
            path,
            "re-run the mesh stage; check its workspace box and depth truncation",
        )
    rng = np.random.default_rng(seed)
    sample = pts if len(pts) <= 50_000 else pts[rng.choice(len(pts), 50_000, replace=False)]
    cos_tilt = math.cos(math.radians(max_tilt_deg))
    best, best_count = None, 0
    for _ in range(iterations):
        a, b, c = sample[rng.choice(len(sample), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-12:
            continue
        n /= norm
        if n[2] < 0:
            n = -n
        if n[2] < cos_tilt:
            continue
        d = -n @ a
        count = int((np.abs(sample @ n + d) < threshold).sum())
        if count > best_count:
            best, best_count = (n, d), count
    if best is None or best_count < 0.05 * len(sample):
        raise StageError(
            "segment",
            "no near-horizontal table plane found in the scene mesh",
            path,
            "the mesh must contain the table top; check the mesh stage's workspace box",
        )
    n, d = best
    inl = pts[np.abs(pts @ n + d) < threshold]
    centre = inl.mean(0)
    _, _, vt = np.linalg.svd(inl - centre, full_matrices=False)
    n = vt[2] if vt[2][2] > 0 else -vt[2]
    return Plane(n, float(-n @ centre), len(inl))


@dataclass
class TableSurface:
    """The table as the reconstruction has it: the RANSAC plane plus a smooth per-cell offset.

    A TSDF mesh fused from estimated poses is not flat: on the ci cucumber_basket scene the table
    bulges by -4..+8 mm over the plane (5-95 % of 5 cm cells) while the scatter inside a cell is
    ~1.4 mm. Heights over a single plane then put whole table patches above ``min_height`` and
    let labels grow across them; heights over this surface do not."""

    plane: Plane
    origin: np.ndarray
    cell: float
    offsets: np.ndarray
    """(nx, ny) table height over the plane at the cell centres."""
    noise: float
    """Robust spread (1.4826 MAD) of table vertices around the surface, metres."""

    def _xy(self, points: np.ndarray) -> np.ndarray:
        e1, e2 = self.plane.basis()
        d = np.asarray(points, float) - self.origin
        return np.stack([d @ e1, d @ e2], 1) / self.cell - 0.5

    def offset(self, points: np.ndarray) -> np.ndarray:
        """Bilinear table height over the plane under (N,3) points."""
        from scipy.ndimage import map_coordinates

        g = self._xy(points)
        return map_coordinates(self.offsets, [g[:, 0], g[:, 1]], order=1, mode="nearest")

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of (N,3) points above the local table surface."""
        return self.plane.height(points) - self.offset(points)


def table_surface(
    points: np.ndarray,
    plane: Plane,
    normals: np.ndarray | None = None,
    cell: float = 0.05,
    faces: np.ndarray | None = None,
    band: float = 0.012,
    min_count: int = 20,
) -> TableSurface:
    """Fit :class:`TableSurface` to mesh vertices: per ``cell`` (m) the median plane height of the
    vertices within ``band`` of the plane (upward-facing ones when ``normals`` are given, so an
    object's sides do not lift the table under it; with ``faces``, only the largest connected
    patch of them); cells with fewer than ``min_count`` such
    vertices (under objects, off the table) are filled by harmonic interpolation from the cells
    around them (the table continues smoothly under an object). ``cell <= 0`` gives the plane
    itself (zero offsets) with its noise."""
    pts = np.asarray(points, float)
    h = plane.height(pts)
    sel = np.abs(h) < band
    if normals is not None and len(normals) == len(pts):
        sel &= np.asarray(normals, float) @ plane.normal > 0.8
    if faces is not None and sel.sum() > 3:
        # Only the table itself: the largest edge-connected patch of such vertices (a basket's
        # floor is walled off from it, and must stay free to be grown into the basket).
        from scipy import sparse

        f = np.asarray(faces)
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        e = e[sel[e[:, 0]] & sel[e[:, 1]]]
        g = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(len(pts), len(pts)))
        _, comp = sparse.csgraph.connected_components(g, directed=False)
        sizes = np.bincount(comp[sel])
        sel &= comp == sizes.argmax()
    e1, e2 = plane.basis()
    if sel.sum() < 3:
        return TableSurface(plane, np.zeros(3), 1.0, np.zeros((1, 1)), 0.0)
    origin_xy = None
    if cell > 0:
        xy = np.stack([pts[sel] @ e1, pts[sel] @ e2], 1)
        lo = xy.min(0)
        ij = np.floor((xy - lo) / cell).astype(int)
        shape = tuple(ij.max(0) + 1)
        flat = np.ravel_multi_index(ij.T, shape)
        count = np.bincount(flat, minlength=int(np.prod(shape)))
        order = np.argsort(flat, kind="stable")
        starts = np.concatenate([[0], np.cumsum(count)])
        hs = h[sel][order]
        med = np.full(len(count), np.nan)
        for k in np.nonzero(count >= min_count)[0]:
            med[k] = np.median(hs[starts[k] : starts[k + 1]])
        grid = med.reshape(shape)
        if np.isnan(grid).all():
            grid = np.zeros(shape)
        known = ~np.isnan(grid)
        if not known.all():
            grid = _inpaint(grid, known)
        origin_xy = lo
    else:
        grid = np.zeros((1, 1))
        origin_xy = np.zeros(2)
        cell = 1.0
    origin = -plane.offset * plane.normal + origin_xy[0] * e1 + origin_xy[1] * e2
    surf = TableSurface(plane, origin, float(cell), grid, 0.0)
    r = surf.height(pts[sel])
    r = r[np.abs(r) < band]
    surf.noise = float(1.4826 * np.median(np.abs(r - np.median(r)))) if len(r) else 0.0
    return surf


def _inpaint(grid: np.ndarray, known: np.ndarray, iterations: int = 500) -> np.ndarray:
    """Unknown cells of ``grid`` as the harmonic interpolation (mean of the 4 neighbours, known
    cells fixed) of the known ones."""
    from scipy import ndimage

    idx = ndimage.distance_transform_edt(~known, return_distances=False, return_indices=True)
    g = grid[tuple(idx)]  # nearest known value: the start
    for _ in range(iterations):
        p = np.pad(g, 1, mode="edge")
        avg = (p[:-2, 1:-1] + p[2:, 1:-1] + p[1:-1, :-2] + p[1:-1, 2:]) / 4
        new = np.where(known, grid, avg)
        if np.abs(new - g).max() < 1e-6:
            g = new
            break
        g = new
    return g
