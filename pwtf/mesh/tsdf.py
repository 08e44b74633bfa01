"""TSDF fusion of metric depth maps into a coloured triangle mesh of the tabletop.

Inputs are plain arrays so any depth source fits: ground-truth depth in tests, the splat's
rendered median depth in the pipeline. Cameras are camera-to-world 4x4 (OpenCV) in the table
frame (see :mod:`pwtf.geometry`); the fused mesh is cropped to a workspace box in that frame.

open3d 0.20's ``ScalableTSDFVolume`` returns empty meshes, so two working backends are offered:
``voxelblockgrid`` (sparse, tensor API, the default) and ``uniform`` (a dense cube over the box).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import trimesh
from tqdm import tqdm


@dataclass
class MeshConfig:
    """How depth maps are fused into the scene mesh. Lengths in metres, table frame."""

    voxel_m: float = 0.004
    """TSDF voxel edge. 4 mm resolves tabletop objects; memory grows with its inverse cube."""
    sdf_trunc_m: float = 0.016
    """Truncation distance of the signed distance field (about 4 voxels)."""
    depth_trunc_m: float | None = None
    """Depths beyond this are ignored. None: the farthest workspace-box corner seen from any camera,
    so nothing inside the box is ever cut off (a too-small value is what leaves holes)."""
    x_min: float = -0.35
    """Workspace box, x lower bound (table frame)."""
    x_max: float = 0.65
    """Workspace box, x upper bound."""
    y_min: float = -0.45
    """Workspace box, y lower bound."""
    y_max: float = 0.55
    """Workspace box, y upper bound."""
    z_min: float = -0.01
    """Workspace box, z lower bound: just below the table top (z = 0) so the table is kept."""
    z_max: float = 0.4
    """Workspace box, z upper bound."""
    table_clamp_m: float = 0.05
    """Depth points that land less than this far below the table top (z = 0 in the table frame) are
    moved back along their ray onto the table top; 0 turns it off. Nothing is below the table top, so
    such a point was seen through a surface the renderer left semi-transparent: measured on
    cucumber_basket_s0 (ci), the splat lets the white board squares (the colour of the learned
    background) show surfels under the table, and their median depth, ~24 mm too far, carved holes
    into the table. Points farther below (the floor past the table's edge) are left to the box mask."""
    table_tol_m: float = 0.004
    """Points between the table top and this far below it are fused as they are (depth noise)."""
    fill_table_holes: bool = True
    """Pixels without depth (the renderer's alpha below its threshold) that form a region enclosed by
    the table in the image (not touching the border, at least 90 % of its rim on the table top,
    within 2 x table_tol_m) get the depth of the table top: the same white squares, where the fit
    left even less opacity. Off where there is no table frame (see table_clamp_m)."""
    mask_outside_box: bool = True
    """Drop depth pixels whose 3-D point lies outside the box (grown by sdf_trunc) before fusion:
    background walls and floor cost nothing and cannot leak into the crop."""
    keep_clusters: int = 0
    """Keep only this many largest connected components (the paper's code keeps 3); 0 keeps all."""
    min_cluster_triangles: int = 100
    """Drop connected components with fewer triangles than this (floating TSDF noise)."""
    min_observations: float = 3.0
    """voxelblockgrid only: a surface must be seen in about this many frames (TSDF weight) to be kept."""
    backend: str = "voxelblockgrid"
    """'voxelblockgrid' (sparse, open3d tensor API) or 'uniform' (a dense cube over the box's longest
    side: ~1.2 GB and ~0.5 s/frame for the default box at 4 mm; same accuracy)."""
    progress: bool = True
    """Show a tqdm progress bar over frames."""

    @property
    def box_min(self) -> np.ndarray:
        return np.array([self.x_min, self.y_min, self.z_min])

    @property
    def box_max(self) -> np.ndarray:
        return np.array([self.x_max, self.y_max, self.z_max])

    def validate(self):
        if self.voxel_m <= 0 or self.sdf_trunc_m <= 0:
            raise ValueError("voxel_m and sdf_trunc_m must be positive")
        if np.any(self.box_max <= self.box_min):
            raise ValueError(f"empty workspace box: min {self.box_min.tolist()}, max {self.box_max.tolist()}")
        if self.table_clamp_m < 0 or self.table_tol_m < 0:
            raise ValueError("table_clamp_m and table_tol_m must be >= 0")
        if self.backend not in ("voxelblockgrid", "uniform"):
            raise ValueError(f"unknown TSDF backend {self.backend!r} (use 'voxelblockgrid' or 'uniform')")


def box_corners(cfg: MeshConfig) -> np.ndarray:
    """The 8 corners of the workspace box, (8, 3)."""
    lo, hi = cfg.box_min, cfg.box_max
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def auto_depth_trunc(c2ws, cfg: MeshConfig) -> float:
    """Distance from the farthest camera to the farthest box corner, plus the truncation band."""
    corners = box_corners(cfg)
    centres = np.array([np.asarray(c)[:3, 3] for c in c2ws])
    dist = np.linalg.norm(corners[None] - centres[:, None], axis=-1)
    return float(dist.max() + cfg.sdf_trunc_m)


def resolve_depth_trunc(c2ws, cfg: MeshConfig) -> float:
    """The configured depth_trunc_m, or :func:`auto_depth_trunc` when it is None. Warns when a configured
    value cuts into the workspace box: that is what leaves holes in the far part of the scene."""
    needed = auto_depth_trunc(c2ws, cfg)
    if not cfg.depth_trunc_m:
        return needed
    if cfg.depth_trunc_m < needed - cfg.sdf_trunc_m:
        warnings.warn(
            f"depth_trunc_m={cfg.depth_trunc_m:.3f} m is shorter than the {needed:.3f} m from the "
            "cameras to the far corners of the workspace box: distant surfaces will have holes "
            "(leave depth_trunc_m unset to derive it)",
            stacklevel=2,
        )
    return float(cfg.depth_trunc_m)


def inside_box(points: np.ndarray, cfg: MeshConfig, margin: float = 0.0) -> np.ndarray:
    """(N,) bool: points inside the workspace box grown by ``margin``."""
    return np.all((points >= cfg.box_min - margin) & (points <= cfg.box_max + margin), axis=1)


def clean_depth(depth: np.ndarray, depth_trunc: float) -> np.ndarray:
    """float32 depth with NaN, inf, non-positive and too-far values set to 0 (= no measurement)."""
    d = np.asarray(depth, dtype=np.float32).copy()
    bad = ~np.isfinite(d) | (d <= 0) | (d > depth_trunc)
    d[bad] = 0.0
    return d


def pixel_rays(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H*W, 3) float32 camera-frame rays with z = 1, one per pixel (row-major)."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    x = (u - np.float32(K[0, 2])) / np.float32(K[0, 0])
    y = (v - np.float32(K[1, 2])) / np.float32(K[1, 1])
    return np.stack([x, y, np.ones_like(x)], -1).reshape(-1, 3)


def mask_depth_to_box(
    depth: np.ndarray, K: np.ndarray, c2w: np.ndarray, cfg: MeshConfig, rays=None
) -> np.ndarray:
    """Zero the pixels whose back-projected point falls outside the box grown by sdf_trunc."""
    h, w = depth.shape
    rays = pixel_rays(K, w, h) if rays is None else rays
    dirs = rays @ c2w[:3, :3].T.astype(np.float32)
    pw = dirs * depth.reshape(-1, 1) + c2w[:3, 3].astype(np.float32)
    lo = (cfg.box_min - cfg.sdf_trunc_m).astype(np.float32)
    hi = (cfg.box_max + cfg.sdf_trunc_m).astype(np.float32)
    keep = ((pw >= lo) & (pw <= hi)).all(axis=1).reshape(h, w)
    return np.where(keep, depth, np.float32(0.0))


def clamp_below_table(
    depth: np.ndarray, K: np.ndarray, c2w: np.ndarray, cfg: MeshConfig, rays=None
) -> tuple[np.ndarray, int]:
    """(depth, count): pixels whose point lies between ``table_tol_m`` and ``table_clamp_m`` below the
    table top (z = 0) get the depth where their ray meets the table top instead. ``count`` is how
    many pixels were moved. The ray crossed the table top before reaching such a point, so the first
    surface along it is the table (or an object on it that the renderer missed): fusing the point as
    it is would carve the table out of the volume (the white-board-square holes of issue #5)."""
    if cfg.table_clamp_m <= 0:
        return depth, 0
    h, w = depth.shape
    rays = pixel_rays(K, w, h) if rays is None else rays
    dz = rays @ c2w[2, :3].astype(np.float32)  # world z per unit optical depth
    cz = np.float32(c2w[2, 3])
    d = depth.reshape(-1)
    z = d * dz + cz
    sel = (d > 0) & (dz < 0) & (z < -cfg.table_tol_m) & (z > -cfg.table_clamp_m)
    if cz <= 0 or not sel.any():
        return depth, 0
    out = d.copy()
    out[sel] = -cz / dz[sel]
    return out.reshape(h, w), int(sel.sum())


TABLE_RIM_FRACTION = 0.9
"""A depthless region is filled as table only if this much of its one-pixel rim lies on the table."""


def fill_table_holes(
    depth: np.ndarray, K: np.ndarray, c2w: np.ndarray, cfg: MeshConfig, rays=None
) -> tuple[np.ndarray, int]:
    """(depth, count): the depthless regions that the table encloses in this image (see
    ``MeshConfig.fill_table_holes``) filled with the depth of the table top z = 0; ``count`` pixels.
    Regions touching the image border (the backdrop past the table's edge), rimmed by objects, or
    whose table point would fall outside the workspace box are left empty."""
    from scipy import ndimage

    h, w = depth.shape
    cz = float(c2w[2, 3])
    if not cfg.fill_table_holes or cz <= 0:
        return depth, 0
    rays = pixel_rays(K, w, h) if rays is None else rays
    dz = rays @ c2w[2, :3].astype(np.float32)
    d = depth.reshape(-1)
    t_plane = np.where(dz < 0, -cz / np.minimum(dz, -1e-9), 0.0).astype(np.float32)
    xy = (rays * t_plane[:, None]) @ c2w[:2, :3].T.astype(np.float32) + c2w[:2, 3].astype(np.float32)
    in_box = np.all((xy >= cfg.box_min[:2]) & (xy <= cfg.box_max[:2]), axis=1) & (t_plane > 0)
    candidate = ((d <= 0) & in_box).reshape(h, w)
    labels, n = ndimage.label(candidate)
    if n == 0:
        return depth, 0
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    grown = ndimage.grey_dilation(labels, size=3)
    rim = (labels == 0) & (grown > 0)
    z = (d * dz + np.float32(cz)).reshape(h, w)
    on_table = rim & (depth > 0) & (np.abs(z) <= 2 * cfg.table_tol_m)
    rim_n = np.bincount(grown[rim], minlength=n + 1)
    table_n = np.bincount(grown[on_table], minlength=n + 1)
    good = table_n >= TABLE_RIM_FRACTION * np.maximum(rim_n, 1)
    good[0] = False
    good[border] = False
    fill = good[labels].reshape(-1)
    if not fill.any():
        return depth, 0
    out = d.copy()
    out[fill] = t_plane[fill]
    return out.reshape(h, w), int(fill.sum())


VBG_PIXEL_OFFSET = 0.5
"""open3d's VoxelBlockGrid samples depth at floor(u) where the pinhole model means round(u); shifting
its principal point by half a pixel removes a ~2 mm bias into oblique surfaces (tests pin it)."""


def _fuse_voxelblockgrid(frames, K, cfg: MeshConfig, depth_trunc: float):
    import open3d as o3d
    import open3d.core as o3c

    device = o3c.Device("CPU:0")
    block_res = 16
    block_m = cfg.voxel_m * block_res
    extent = (cfg.box_max - cfg.box_min) / block_m + 2
    block_count = int(np.prod(np.ceil(extent))) + 1000
    vbg = o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight", "color"),
        attr_dtypes=(o3c.float32, o3c.float32, o3c.float32),
        attr_channels=((1), (1), (3)),
        voxel_size=cfg.voxel_m,
        block_resolution=block_res,
        block_count=block_count,
        device=device,
    )
    Kv = np.asarray(K, dtype=np.float64).copy()
    Kv[:2, 2] += VBG_PIXEL_OFFSET
    intr = o3c.Tensor(Kv)
    integrated = 0
    for depth, color, c2w in frames:
        if not np.any(depth > 0):
            continue  # open3d aborts on a frame that touches no block
        integrated += 1
        extr = o3c.Tensor(np.linalg.inv(c2w).astype(np.float64))
        d_img = o3d.t.geometry.Image(o3c.Tensor(depth))
        c_img = o3d.t.geometry.Image(o3c.Tensor(color.astype(np.float32) / 255.0))
        blocks = vbg.compute_unique_block_coordinates(d_img, intr, extr, 1.0, depth_trunc, 1.0)
        vbg.integrate(blocks, d_img, c_img, intr, intr, extr, 1.0, depth_trunc, cfg.sdf_trunc_m / cfg.voxel_m)
    if integrated == 0:
        return o3d.geometry.TriangleMesh()
    return vbg.extract_triangle_mesh(weight_threshold=cfg.min_observations).to_legacy()


def _fuse_uniform(frames, K, cfg: MeshConfig, depth_trunc: float, width: int, height: int):
    import open3d as o3d

    integ = o3d.pipelines.integration
    length = float((cfg.box_max - cfg.box_min).max())
    resolution = int(math.ceil(length / cfg.voxel_m))
    length = resolution * cfg.voxel_m
    vol = integ.UniformTSDFVolume(
        length,
        resolution,
        cfg.sdf_trunc_m,
        integ.TSDFVolumeColorType.RGB8,
        cfg.box_min.reshape(3, 1).astype(np.float64),
    )
    intr = o3d.camera.PinholeCameraIntrinsic(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2])
    for depth, color, c2w in frames:
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray(color)),
            o3d.geometry.Image(depth),
            depth_scale=1.0,
            depth_trunc=depth_trunc,
            convert_rgb_to_intensity=False,
        )
        vol.integrate(rgbd, intr, np.linalg.inv(c2w))
    return vol.extract_triangle_mesh()


def _to_trimesh(mesh) -> trimesh.Trimesh:
    verts = np.asarray(mesh.vertices)
    faces = np.asarray(mesh.triangles)
    if mesh.has_vertex_colors():
        rgb = np.clip(np.asarray(mesh.vertex_colors) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    else:
        rgb = np.full((len(verts), 3), 200, np.uint8)
    rgba = np.concatenate([rgb, np.full((len(verts), 1), 255, np.uint8)], 1)
    return trimesh.Trimesh(verts, faces, vertex_colors=rgba, process=False)


def crop_to_box(mesh: trimesh.Trimesh, cfg: MeshConfig) -> trimesh.Trimesh:
    """Keep the faces whose three vertices lie inside the box; drop unreferenced vertices."""
    if len(mesh.faces) == 0:
        return mesh
    keep_v = inside_box(mesh.vertices, cfg)
    keep_f = keep_v[mesh.faces].all(axis=1)
    out = mesh.submesh([np.nonzero(keep_f)[0]], append=True) if keep_f.any() else trimesh.Trimesh()
    return out


def drop_small_clusters(mesh: trimesh.Trimesh, cfg: MeshConfig) -> trimesh.Trimesh:
    """Remove connected components below ``min_cluster_triangles``; keep the ``keep_clusters`` largest."""
    if len(mesh.faces) == 0:
        return mesh
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(mesh.faces))
    sizes = np.bincount(labels)
    order = np.argsort(-sizes)
    keep = [c for c in order if sizes[c] >= cfg.min_cluster_triangles]
    if cfg.keep_clusters > 0:
        keep = keep[: cfg.keep_clusters]
    mask = np.isin(labels, keep)
    if not mask.any():
        return trimesh.Trimesh()
    return mesh.submesh([np.nonzero(mask)[0]], append=True)


def prepare_frames(depths, colors, K, c2ws, cfg: MeshConfig, depth_trunc: float, stats: dict | None = None):
    """Yield (clean float32 depth, uint8 rgb, c2w) per frame: points just below the table top moved
    onto it (:func:`clamp_below_table`), depthless regions the table encloses filled
    (:func:`fill_table_holes`, only with the clamp on: both need the table frame), then masked to the
    box if configured. ``stats`` (a dict), if given, receives ``depth_pixels``,
    ``clamped_to_table_pixels`` and ``filled_as_table_pixels`` totals."""
    rays = None
    stats = {} if stats is None else stats
    stats.setdefault("depth_pixels", 0)
    stats.setdefault("clamped_to_table_pixels", 0)
    stats.setdefault("filled_as_table_pixels", 0)
    for depth, color, c2w in zip(depths, colors, c2ws):
        c2w = np.asarray(c2w, dtype=np.float64)
        d = clean_depth(depth, depth_trunc)
        if rays is None or len(rays) != d.size:
            rays = pixel_rays(K, d.shape[1], d.shape[0])
        d, n = clamp_below_table(d, K, c2w, cfg, rays)
        stats["clamped_to_table_pixels"] += n
        if cfg.table_clamp_m > 0:
            d, n = fill_table_holes(d, K, c2w, cfg, rays)
            stats["filled_as_table_pixels"] += n
        stats["depth_pixels"] += int(np.count_nonzero(d))
        if cfg.mask_outside_box:
            d = mask_depth_to_box(d, K, c2w, cfg, rays)
        rgb = np.ascontiguousarray(np.asarray(color)[..., :3], dtype=np.uint8)
        yield d, rgb, c2w


def fuse(
    depths, colors, K, c2ws, cfg: MeshConfig | None = None, stats: dict | None = None
) -> trimesh.Trimesh:
    """Fuse per-frame metric depth (H,W float32, metres along the optical axis; 0/NaN = none) and
    colour (H,W,3 uint8) seen by cameras ``c2ws`` (camera-to-world, OpenCV, table frame) with
    intrinsics ``K`` into a vertex-coloured mesh cropped to the workspace box.

    The result may be empty; callers decide whether that is an error (see :mod:`pwtf.mesh.stage`).
    ``stats``: an optional dict that receives the depth-pixel counts of :func:`prepare_frames`.
    """
    cfg = cfg or MeshConfig()
    cfg.validate()
    K = np.asarray(K, dtype=np.float64)
    c2ws = [np.asarray(c, dtype=np.float64) for c in c2ws]
    if not (len(depths) == len(colors) == len(c2ws)):
        raise ValueError(f"{len(depths)} depth maps, {len(colors)} colour images, {len(c2ws)} cameras")
    depth_trunc = resolve_depth_trunc(c2ws, cfg)
    frames = tqdm(
        prepare_frames(depths, colors, K, c2ws, cfg, depth_trunc, stats),
        total=len(c2ws),
        desc="tsdf",
        disable=not cfg.progress,
        leave=False,
    )
    if cfg.backend == "uniform":
        h, w = np.asarray(depths[0]).shape[:2]
        raw = _fuse_uniform(frames, K, cfg, depth_trunc, w, h)
    else:
        raw = _fuse_voxelblockgrid(frames, K, cfg, depth_trunc)
    mesh = crop_to_box(_to_trimesh(raw), cfg)
    return drop_small_clusters(mesh, cfg)
