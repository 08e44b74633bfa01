"""Object candidates: 2-D masks in every orbit view, tracked across views, voted onto vertices.

The pipeline mirrors the paper's (a 2-D segmenter on rendered views, masks lifted to mesh vertices
through per-pixel face ids) with components that run without a GPU:

1. :func:`geometry_masks` / :func:`color_masks` propose 2-D masks per view: connected pixels that
   see mesh faces above the table plane (split at depth discontinuities), and flat regions on the
   table whose colour stands out (a spill). A stronger 2-D segmenter plugs in here: anything that
   returns boolean masks for a :class:`~pwtf.segment.render.Render`.
2. :func:`track_masks` links masks across the orbit into candidates (face-set IoU with what each
   candidate has covered so far), as a video tracker would.
3. :func:`vote` turns eroded masks into per-vertex votes; a vertex takes the label it carries in at
   least ``vote_fraction`` of the views that see it.
4. :func:`clean_labels` spreads labels over low, eroded borders, merges candidates joined above
   the table, keeps each label's largest connected part and returns stray faces to the background.
5. :func:`color_regions` adds the flat off-colour regions on the table (a spill) as mesh-connected
   parts of one colour: colour is a property of the vertices, so no view is needed, and the
   chessboard's black and white squares do not swallow a spill into one track. A region that
   stands above the table around it (a low flat top) is no spill: it joins the object it borders.
6. :func:`grow_from_point` (called by the stage only for a name whose click no candidate lies
   near): a candidate grown over the mesh above the table from the click, bounded in size;
   :func:`add_floor` (for a candidate a click names by its footprint): its floor, taken for table.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy import ndimage, sparse

from pwtf.segment.config import SegmentConfig
from pwtf.segment.plane import Plane, table_surface
from pwtf.segment.render import Render


@dataclass
class Mask:
    view: int
    kind: str
    """'geometry' (above the table; parts joined above the table are merged later), 'color' (flat,
    on the table) or 'object' (a whole object from a 2-D segmenter: never merged)."""
    pixels: np.ndarray
    """(H, W) bool."""
    faces: np.ndarray
    """Unique face ids under the mask."""
    track: int = -1


@dataclass
class Track:
    kind: str
    covered: np.ndarray
    """(F,) bool: faces any of its masks has covered."""
    masks: list[Mask] = field(default_factory=list)


@dataclass
class Candidate:
    """A segmented part of the scene mesh that may be an object."""

    index: int
    kind: str
    faces: np.ndarray
    vertices: np.ndarray
    centroid: np.ndarray
    bounds: np.ndarray
    """(2, 3) axis-aligned bounds."""
    area: float
    best_view: int = -1
    """The orbit view in which it covers most pixels (for crops)."""
    name: str = ""
    role: str = ""

    def summary(self) -> dict:
        return {
            "index": self.index,
            "kind": self.kind,
            "name": self.name,
            "role": self.role,
            "faces": int(len(self.faces)),
            "vertices": int(len(self.vertices)),
            "centroid": self.centroid.tolist(),
            "bounds": self.bounds.tolist(),
            "area_m2": float(self.area),
            "best_view": int(self.best_view),
        }


MaskProposer = Callable[[Render, "MeshInfo", SegmentConfig, int], list[Mask]]
"""(render, mesh info, config, view index) -> masks of that view: the seam for stronger 2-D
segmenters (SAM2 tracking Molmo's points, as in the paper): return kind 'object' masks."""


class MeshInfo:
    """Per-face and per-vertex quantities shared by the steps."""

    def __init__(self, mesh: trimesh.Trimesh, plane: Plane, cfg: SegmentConfig):
        self.mesh = mesh
        self.faces = np.asarray(mesh.faces)
        normals = np.asarray(mesh.vertex_normals) if len(mesh.faces) else None
        self.table = table_surface(mesh.vertices, plane, normals, cfg.table_cell, self.faces)
        self.noise = self.table.noise
        """Measured table noise (m): the spread of table vertices about the local surface."""
        self.min_height = max(cfg.min_height, cfg.noise_min_height * self.noise)
        """Effective 'above the table' height: ``min_height``, raised on a noisy table."""
        self.grow_height = max(cfg.grow_height, cfg.noise_grow_height * self.noise)
        """Effective ``grow_height``, raised on a noisy table."""
        self.vertex_height = self.table.height(mesh.vertices)
        self.face_height = self.vertex_height[self.faces].mean(1)
        colors = getattr(mesh.visual, "vertex_colors", None)
        rgb = (
            np.asarray(colors)[:, :3].astype(float)
            if colors is not None and len(colors) == len(mesh.vertices)
            else np.full((len(mesh.vertices), 3), 200.0)
        )
        self.vertex_rgb = rgb
        on_table = np.abs(self.vertex_height) < max(cfg.ransac_threshold, 2 * self.noise)
        smooth = _smooth_vertices(mesh, rgb, cfg.color_smooth_rings)
        table = smooth[on_table] if on_table.sum() > 10 else smooth
        self.table_rgb = np.median(table, 0)
        spread = 1.4826 * np.median(np.abs(table - self.table_rgb), 0) + 2.0
        # Largest per-channel deviation, in units of the table's spread: a brown spill on a pink
        # table differs in one channel by far more than the table's own texture does.
        dist = (np.abs(smooth - self.table_rgb) / spread).max(1)
        self.vertex_color_distance = dist
        self.vertex_rgb_smooth = smooth
        """Vertex colours averaged over ``color_smooth_rings`` rings."""
        self.color_spread = spread
        """Per-channel robust spread of the table's smoothed colour."""
        # Chromaticity (colour over brightness) tells a spill from a textured table whose bright and
        # dark patches share its hue: ci clean_up_s4's tea spill lies 3.8 spreads from its green
        # table in every channel (under color_threshold) but 8.6 in chromaticity.
        chroma = smooth / np.maximum(smooth.sum(1, keepdims=True), 1.0)
        table_chroma = chroma[on_table] if on_table.sum() > 10 else chroma
        self.table_chroma = np.median(table_chroma, 0)
        chroma_spread = 1.4826 * np.median(np.abs(table_chroma - self.table_chroma), 0) + 0.005
        self.vertex_chroma_distance = (np.abs(chroma - self.table_chroma) / chroma_spread).max(1)
        odd = dist > cfg.color_threshold
        if cfg.color_chroma_threshold > 0:
            odd |= self.vertex_chroma_distance > cfg.color_chroma_threshold
        self.vertex_odd_color = odd & (np.abs(self.vertex_height) < self.min_height)
        self.face_odd_color = self.vertex_odd_color[self.faces].sum(1) >= 2


def _smooth_vertices(mesh: trimesh.Trimesh, values: np.ndarray, rings: int) -> np.ndarray:
    """``values`` (V, C) averaged over each vertex's ``rings``-ring neighbourhood."""
    if rings <= 0 or len(mesh.vertices) == 0:
        return values
    n = len(mesh.vertices)
    e = np.asarray(mesh.edges_unique)
    a = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    a = (a + a.T + sparse.eye(n)).tocsr()
    deg = np.asarray(a.sum(1)).ravel()[:, None]
    out = values.astype(float)
    for _ in range(rings):
        out = (a @ out) / deg
    return out


def _components(valid: np.ndarray, depth: np.ndarray, depth_edge: float, min_px: int) -> list[np.ndarray]:
    """4-connected components of ``valid`` pixels, cut where depth jumps by more than the edge."""
    ok = valid.copy()
    if depth_edge > 0:
        tol = depth_edge * np.maximum(depth, 1e-3) / 0.5
        jump_x = np.abs(np.diff(depth, axis=1)) > np.minimum(tol[:, 1:], tol[:, :-1])
        jump_y = np.abs(np.diff(depth, axis=0)) > np.minimum(tol[1:], tol[:-1])
        edge = np.zeros_like(ok)
        edge[:, 1:] |= jump_x
        edge[:, :-1] |= jump_x
        edge[1:] |= jump_y
        edge[:-1] |= jump_y
        ok &= ~edge
    labels, n = ndimage.label(ok)
    if n == 0:
        return []
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    return [labels == i for i in range(1, n + 1) if sizes[i] >= min_px]


def geometry_masks(r: Render, info: MeshInfo, cfg: SegmentConfig, view: int) -> list[Mask]:
    """Masks of pixels that see faces above the table plane."""
    hit = r.face >= 0
    above = hit & (info.face_height[np.maximum(r.face, 0)] > info.min_height)
    out = []
    for m in _components(above, r.depth, cfg.depth_edge, cfg.min_mask_px):
        out.append(Mask(view, "geometry", m, np.unique(r.face[m])))
    return out


def color_masks(r: Render, info: MeshInfo, cfg: SegmentConfig, view: int) -> list[Mask]:
    """Masks of flat pixels on the table whose colour stands out from the table's."""
    hit = r.face >= 0
    odd = hit & info.face_odd_color[np.maximum(r.face, 0)]
    out = []
    for m in _components(odd, r.depth, 0.0, cfg.min_mask_px):
        out.append(Mask(view, "color", m, np.unique(r.face[m])))
    return out


def track_masks(
    masks_per_view: list[list[Mask]], num_faces: int, cfg: SegmentConfig, info: MeshInfo | None = None
) -> list[Track]:
    """Link masks across views: each joins the track of its kind with the highest face IoU.

    With ``info``, a geometry / object mask's face set is first grown by ``cfg.track_rings`` rings of mesh
    neighbours: an orbit render samples only some of a dense mesh's faces (a 240 px view of a
    small object on a 4 mm TSDF mesh hits ~100 of its ~1800 faces), so two views of the same
    object share few sampled faces."""
    tracks: list[Track] = []
    grow = None
    if info is not None and cfg.track_rings > 0 and len(info.faces):
        f = info.faces
        nf = len(f)
        fv = sparse.csr_matrix(
            (np.ones(3 * nf, bool), (np.repeat(np.arange(nf), 3), f.ravel())),
            shape=(nf, len(info.mesh.vertices)),
        )

        def grow(faces: np.ndarray) -> np.ndarray:
            sel = np.zeros(nf, bool)
            sel[faces] = True
            for _ in range(cfg.track_rings):
                verts = np.asarray(fv[sel].sum(0)).ravel() > 0
                sel = np.asarray(fv @ verts).ravel() > 0
            return np.nonzero(sel)[0]

    for masks in masks_per_view:
        for m in sorted(masks, key=lambda m: -len(m.faces)):
            m_faces = grow(m.faces) if grow is not None and m.kind != "color" else m.faces
            best, best_iou, best_ov, best_ov_i = -1, 0.0, 0.0, -1
            for t_i, t in enumerate(tracks):
                if t.kind != m.kind:
                    continue
                inter = int(t.covered[m_faces].sum())
                if inter == 0:
                    continue
                n_cov = int(t.covered.sum())
                iou = inter / (n_cov + len(m_faces) - inter)
                if iou > best_iou:
                    best, best_iou = t_i, iou
                ov = inter / min(n_cov, len(m_faces))
                if ov > best_ov:
                    best_ov, best_ov_i = ov, t_i
            if (best < 0 or best_iou < cfg.track_iou) and best_ov >= cfg.track_overlap > 0:
                # A small object on a noisy mesh: each view sees a different ~100 faces of it, so
                # face IoU stays low while most of one set lies inside the other.
                best, best_iou = best_ov_i, cfg.track_iou
            if best < 0 or best_iou < cfg.track_iou:
                tracks.append(Track(m.kind, np.zeros(num_faces, bool)))
                best = len(tracks) - 1
            tracks[best].covered[m_faces] = True
            tracks[best].masks.append(m)
            m.track = best
    return tracks


def vote(renders: list[Render], tracks: list[Track], info: MeshInfo, cfg: SegmentConfig) -> np.ndarray:
    """(V,) vertex labels: 0 background, k > 0 the k-th track (1-based)."""
    nv = len(info.mesh.vertices)
    seen = np.zeros(nv, np.int32)
    votes = np.zeros((len(tracks) + 1, nv), np.int32)
    structure = ndimage.generate_binary_structure(2, 1)
    for v_i, r in enumerate(renders):
        faces = np.unique(r.face[r.face >= 0])
        seen[np.unique(info.faces[faces])] += 1
        for t_i, t in enumerate(tracks):
            for m in t.masks:
                if m.view != v_i:
                    continue
                px = ndimage.binary_erosion(m.pixels, structure, cfg.erode_px) if cfg.erode_px else m.pixels
                if px.sum() < cfg.min_mask_px:
                    # A thin object (a 14 mm drum stick is ~4 px wide in a 240 px orbit view):
                    # erosion would remove it from every view, so its mask votes uneroded.
                    px = m.pixels
                if not px.any():
                    continue
                verts = np.unique(info.faces[np.unique(r.face[px])])
                votes[t_i + 1, verts] += 1
    votes[0] = 0
    best = votes.argmax(0)
    frac = votes[best, np.arange(nv)] / np.maximum(seen, 1)
    labels = np.where((frac >= cfg.vote_fraction) & (seen >= cfg.min_views_seen) & (best > 0), best, 0)
    return labels


def _vertex_adjacency(mesh: trimesh.Trimesh) -> sparse.csr_matrix:
    e = np.asarray(mesh.edges_unique)
    n = len(mesh.vertices)
    a = sparse.coo_matrix((np.ones(len(e), bool), (e[:, 0], e[:, 1])), shape=(n, n))
    return (a + a.T).tocsr()


def grow_labels(labels: np.ndarray, info: MeshInfo, cfg: SegmentConfig, max_iter: int = 200) -> np.ndarray:
    """Spread labels over mesh edges to unlabelled vertices above ``grow_height`` (a basket floor,
    the eroded borders); a vertex reached by two labels takes the one most of its labelled
    neighbours carry."""
    labels = labels.copy()
    adj = _vertex_adjacency(info.mesh)
    open_ = info.vertex_height > info.grow_height
    n_labels = int(labels.max())
    if n_labels == 0:
        return labels
    adj = adj.astype(np.float64)
    for _ in range(max_iter):
        todo = np.nonzero(open_ & (labels == 0))[0]
        if not len(todo):
            break
        lab = np.nonzero(labels > 0)[0]
        onehot = sparse.csr_matrix((np.ones(len(lab)), (lab, labels[lab] - 1)), shape=(len(labels), n_labels))
        counts = (adj[todo] @ onehot).tocsr()  # sparse: only the open vertices, not (V, labels)
        reach = counts.getnnz(1) > 0
        if not reach.any():
            break
        labels[todo[reach]] = np.asarray(counts[reach].argmax(axis=1)).ravel() + 1
    return labels


def face_labels(vertex_labels: np.ndarray, info: MeshInfo) -> np.ndarray:
    """A face takes a label two or three of its vertices carry."""
    fl = vertex_labels[info.faces]
    lab = np.where(
        fl[:, 0] == fl[:, 1],
        fl[:, 0],
        np.where(fl[:, 1] == fl[:, 2], fl[:, 1], np.where(fl[:, 0] == fl[:, 2], fl[:, 0], 0)),
    )
    return lab


def _face_graph(mesh: trimesh.Trimesh, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    adj = np.asarray(mesh.face_adjacency)
    if len(adj) == 0:
        return adj.reshape(0, 2), np.zeros(0, bool)
    return adj, keep[adj[:, 0]] & keep[adj[:, 1]]


def clean_labels(
    flabels: np.ndarray,
    info: MeshInfo,
    kinds: list[str],
    cfg: SegmentConfig,
    merge_touching: bool = True,
    min_shared_edges: int = 5,
) -> np.ndarray:
    """Merge geometry candidates joined above the table, keep each label's largest connected part,
    drop candidates that are too small; everything else goes back to the background (0)."""
    mesh = info.mesh
    flabels = flabels.copy()
    adj = np.asarray(mesh.face_adjacency)
    if merge_touching and len(adj):
        a, b = flabels[adj[:, 0]], flabels[adj[:, 1]]
        geo = np.array([False] + [k == "geometry" for k in kinds])
        touch = (a > 0) & (b > 0) & (a != b) & geo[a] & geo[b]
        if touch.any():
            pairs, counts = np.unique(
                np.sort(np.stack([a[touch], b[touch]], 1), 1), axis=0, return_counts=True
            )
            n = len(kinds) + 1
            parent = np.arange(n)

            def find(i):
                while parent[i] != i:
                    parent[i] = parent[parent[i]]
                    i = parent[i]
                return i

            for (i, j), c in zip(pairs, counts):
                if c >= min_shared_edges:
                    ri, rj = find(i), find(j)
                    parent[max(ri, rj)] = min(ri, rj)
            root = np.array([find(i) for i in range(n)])
            flabels = root[flabels]
    out = np.zeros_like(flabels)
    for lab in np.unique(flabels[flabels > 0]):
        sel = flabels == lab
        if sel.sum() < cfg.min_candidate_faces:
            continue
        idx = np.nonzero(sel)[0]
        e, keep = _face_graph(mesh, sel)
        e = e[keep]
        remap = -np.ones(len(flabels), np.int64)
        remap[idx] = np.arange(len(idx))
        g = sparse.coo_matrix((np.ones(len(e)), (remap[e[:, 0]], remap[e[:, 1]])), shape=(len(idx), len(idx)))
        n_comp, comp = sparse.csgraph.connected_components(g, directed=False)
        largest = np.bincount(comp).argmax()
        part = idx[comp == largest]
        if len(part) < cfg.min_candidate_faces:
            continue
        ext = np.ptp(mesh.vertices[np.unique(info.faces[part])], axis=0)
        if ext.max() < cfg.min_candidate_size:
            continue
        out[part] = lab
    return out


def color_regions(
    flabels: np.ndarray, kinds: list[str], info: MeshInfo, cfg: SegmentConfig
) -> tuple[np.ndarray, list[str]]:
    """``flabels`` / ``kinds`` with one more label (kind 'color') per connected region of flat
    off-colour faces not already labelled: faces joined over a shared edge when their colours
    differ by at most ``color_threshold`` table spreads in every channel (a black square beside a
    white one, or a spill beside the board, are separate regions). Regions under
    ``min_candidate_faces`` are left out; area and count limits apply in
    :func:`candidates_from_labels`."""
    flabels = flabels.copy()
    kinds = list(kinds)
    odd = info.face_odd_color & (flabels == 0)
    if not odd.any():
        return flabels, kinds
    col = info.vertex_rgb_smooth[info.faces].mean(1) / info.color_spread
    adj = np.asarray(info.mesh.face_adjacency)
    if len(adj):
        adj = adj[odd[adj[:, 0]] & odd[adj[:, 1]]]
        adj = adj[np.abs(col[adj[:, 0]] - col[adj[:, 1]]).max(1) <= cfg.color_threshold]
    nf = len(flabels)
    g = (
        sparse.coo_matrix((np.ones(len(adj)), (adj[:, 0], adj[:, 1])), shape=(nf, nf))
        if len(adj)
        else sparse.coo_matrix((nf, nf))
    )
    _, comp = sparse.csgraph.connected_components(g, directed=False)
    comp = np.where(odd, comp, -1)
    ids, counts = np.unique(comp[comp >= 0], return_counts=True)
    base = flabels.copy()
    for i in ids[counts >= cfg.min_candidate_faces]:
        sel = comp == i
        if _raised(sel, base, info, cfg) is not None:
            # A raised flat top (a low tray, a book) that the local table surface was fitted onto:
            # not a spill. Its faces join the geometry candidate they border (its rim), if any.
            joined = _bordering_label(sel, base, kinds, info)
            if joined > 0:
                flabels[sel] = joined
            continue
        kinds.append("color")
        flabels[sel] = len(kinds)
    return flabels, kinds


def _raised(sel: np.ndarray, flabels: np.ndarray, info: MeshInfo, cfg: SegmentConfig) -> float | None:
    """How far (m) the faces ``sel`` stand above the table around them, when that is more than
    ``color_max_step`` (raised on a noisy table like ``min_height``); None when they lie level with it.

    The table around them: unlabelled, upward-facing vertices outside the region within
    ``color_ring`` of it (in the table plane), measured over the fitted plane itself (not the local
    table surface, which a large flat top within its band can lift to its own height)."""
    if cfg.color_ring <= 0:
        return None
    from scipy.spatial import cKDTree

    mesh = info.mesh
    plane = info.table.plane
    e1, e2 = plane.basis()
    v = np.asarray(mesh.vertices)
    xy = np.stack([v @ e1, v @ e2], 1)
    region = np.unique(info.faces[sel])
    lo, hi = xy[region].min(0) - cfg.color_ring, xy[region].max(0) + cfg.color_ring
    near = np.all((xy >= lo) & (xy <= hi), 1)
    in_region = np.zeros(len(v), bool)
    in_region[region] = True
    labelled = np.zeros(len(v), bool)
    labelled[np.unique(info.faces[flabels > 0])] = True
    up = np.asarray(mesh.vertex_normals) @ plane.normal > 0.8
    ring = np.nonzero(near & ~in_region & ~labelled & up)[0]
    if len(ring) < 10:
        return None
    d, _ = cKDTree(xy[region]).query(xy[ring], distance_upper_bound=cfg.color_ring)
    ring = ring[np.isfinite(d)]
    if len(ring) < 10:
        return None
    h = plane.height(v)
    step = float(np.median(h[region]) - np.median(h[ring]))
    limit = max(cfg.color_max_step, cfg.noise_min_height * info.noise)
    return step if step > limit else None


def _bordering_label(sel: np.ndarray, flabels: np.ndarray, kinds: list[str], info: MeshInfo) -> int:
    """The geometry / object label sharing most mesh edges with the faces ``sel`` (0: none)."""
    adj = np.asarray(info.mesh.face_adjacency)
    if not len(adj):
        return 0
    a, b = adj[:, 0], adj[:, 1]
    other = np.concatenate([flabels[b[sel[a]]], flabels[a[sel[b]]]])
    other = other[other > 0]
    other = other[[kinds[k - 1] != "color" for k in other]] if len(other) else other
    if not len(other):
        return 0
    return int(np.bincount(other).argmax())


def _chroma(rgb: np.ndarray) -> float:
    """Chroma (0-255) of the mean colour of ``rgb`` (N, 3): max minus min channel."""
    m = np.asarray(rgb, float).reshape(-1, 3).mean(0) if len(rgb) else np.zeros(3)
    return float(m.max() - m.min())


def candidates_from_labels(
    flabels: np.ndarray, info: MeshInfo, kinds: list[str], renders: list[Render], cfg: SegmentConfig
) -> list[Candidate]:
    """Candidates (0-based, ordered: geometry first, then colour regions by area) from face labels."""
    mesh = info.mesh
    areas = np.asarray(mesh.area_faces)
    out = []
    for lab in np.unique(flabels[flabels > 0]):
        faces = np.nonzero(flabels == lab)[0]
        verts = np.unique(info.faces[faces])
        pts = mesh.vertices[verts]
        area = float(areas[faces].sum())
        kind = kinds[lab - 1]
        if kind == "color" and area < cfg.color_min_area:
            continue
        w = areas[faces][:, None]
        centroid = (mesh.triangles_center[faces] * w).sum(0) / max(w.sum(), 1e-12)
        out.append(Candidate(-1, kind, faces, verts, centroid, np.stack([pts.min(0), pts.max(0)]), area))
    # Chromatic regions first (a tea spill), then grey ones (the chessboard's black and white
    # squares, highlights, shadows), largest first within each: the board's squares alone make
    # more than max_color_candidates regions.
    colour = sorted(
        [c for c in out if c.kind == "color"],
        key=lambda c: (_chroma(info.vertex_rgb[c.vertices]) < cfg.color_min_chroma, -c.area),
    )[: cfg.max_color_candidates]
    geo = sorted([c for c in out if c.kind != "color"], key=lambda c: -c.area)
    out = geo + colour
    lookup = np.zeros(len(flabels) + 1, np.int64)
    for i, c in enumerate(out):
        c.index = i
        lookup[c.faces + 1] = i + 1
    if out and renders:
        counts = np.zeros((len(renders), len(out) + 1), np.int64)
        for v_i, r in enumerate(renders):
            counts[v_i] = np.bincount(lookup[r.face.ravel() + 1], minlength=len(out) + 1)
        for i, c in enumerate(out):
            c.best_view = int(counts[:, i + 1].argmax())
    return out


def split_candidate(
    cand: Candidate, seeds: list[np.ndarray], mesh: trimesh.Trimesh, cfg: SegmentConfig
) -> list[Candidate] | None:
    """Split one candidate between the objects clicked on it (touching objects: a charger in its
    power strip, a cup against a pot): each vertex goes to the click it is nearest to along the
    candidate's surface, where crossing a crease (a concave or convex edge between two surfaces)
    costs ``split_crease_weight`` times more than a flat step and climbing costs
    ``split_height_weight`` per metre of height (table frame: z up). One part per seed, in seed order;
    None when two seeds start at the same vertex or a part gets no faces."""
    verts = cand.vertices
    tri = np.asarray(mesh.faces)
    if len(seeds) < 2 or len(verts) < 2:
        return None
    pts = mesh.vertices[verts]
    start = [int(np.linalg.norm(pts - np.asarray(s, float), axis=1).argmin()) for s in seeds]
    if len(set(start)) < len(start):
        return None
    remap = -np.ones(len(mesh.vertices), np.int64)
    remap[verts] = np.arange(len(verts))
    e = np.asarray(mesh.edges_unique)
    e = e[(remap[e[:, 0]] >= 0) & (remap[e[:, 1]] >= 0)]
    n = np.asarray(mesh.vertex_normals)
    crease = 1.0 - np.clip((n[e[:, 0]] * n[e[:, 1]]).sum(1), -1.0, 1.0)
    w = np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1)
    dz = np.abs(mesh.vertices[e[:, 0], 2] - mesh.vertices[e[:, 1], 2])
    w = w * (1.0 + cfg.split_crease_weight * crease) + cfg.split_height_weight * dz + 1e-9
    a, b = remap[e[:, 0]], remap[e[:, 1]]
    g = sparse.coo_matrix((np.r_[w, w], (np.r_[a, b], np.r_[b, a])), shape=(len(verts), len(verts))).tocsr()
    dist, _, src = sparse.csgraph.dijkstra(g, indices=start, min_only=True, return_predecessors=True)
    seed_of = -np.ones(len(verts), np.int64)
    seed_of[start] = np.arange(len(start))
    owner = -np.ones(len(verts), np.int64)
    reached = np.isfinite(dist)
    owner[reached] = seed_of[src[reached]]
    vowner = -np.ones(len(mesh.vertices), np.int64)
    vowner[verts] = owner
    fo = vowner[tri[cand.faces]]
    fl = np.where(fo[:, 0] == fo[:, 1], fo[:, 0], np.where(fo[:, 1] == fo[:, 2], fo[:, 1], fo[:, 0]))
    areas = np.asarray(mesh.area_faces)
    parts = []
    for k in range(len(seeds)):
        faces = cand.faces[fl == k]
        if not len(faces):
            return None
        pv = np.unique(tri[faces])
        fw = areas[faces][:, None]
        centroid = (mesh.triangles_center[faces] * fw).sum(0) / max(fw.sum(), 1e-12)
        p = mesh.vertices[pv]
        parts.append(
            Candidate(
                -1,
                cand.kind,
                faces,
                pv,
                centroid,
                np.stack([p.min(0), p.max(0)]),
                float(fw.sum()),
                cand.best_view,
            )
        )
    return parts


def grow_from_point(
    point, info: MeshInfo, candidates: list[Candidate], renders: list[Render], cfg: SegmentConfig
) -> tuple[Candidate | None, dict]:
    """A candidate grown from a click that no candidate lies near: (candidate or None, detail).

    The seed is the vertex nearest ``point`` within ``point_max_distance`` that stands above the
    table (``min_height``, raised on a noisy table) and belongs to no candidate; the candidate is
    the mesh around it above ``grow_height`` (edge-connected, not in another candidate, within
    ``point_grow_radius`` of ``point``), its largest face-connected part, kept when it passes the
    size filters of :func:`clean_labels`. ``detail`` says what grew it, or why nothing was grown
    (the click lands on bare table, or what grew is too small); its candidate has kind 'grown'
    and index -1."""
    mesh = info.mesh
    v = np.asarray(mesh.vertices)
    p = np.asarray(point, float)
    d = np.linalg.norm(v - p, axis=1)
    taken = np.zeros(len(v), bool)
    for c in candidates:
        taken[c.vertices] = True
    detail: dict = {
        "from": "click",
        "min_height_m": float(info.min_height),
        "grow_height_m": float(info.grow_height),
        "radius_m": float(cfg.point_grow_radius),
    }
    seeds = np.nonzero((d <= cfg.point_max_distance) & (info.vertex_height > info.min_height) & ~taken)[0]
    if not len(seeds):
        detail["failed"] = (
            f"nothing above the table within {cfg.point_max_distance * 100:.0f} cm of it to grow one "
            "from (the click lands on bare table)"
        )
        return None, detail
    seed = int(seeds[d[seeds].argmin()])
    detail["seed_distance_m"] = float(d[seed])
    allowed = (info.vertex_height > info.grow_height) & ~taken & (d <= cfg.point_grow_radius)
    e = np.asarray(mesh.edges_unique)
    e = e[allowed[e[:, 0]] & allowed[e[:, 1]]]
    g = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(len(v), len(v)))
    _, comp = sparse.csgraph.connected_components(g, directed=False)
    region = allowed & (comp == comp[seed])
    faces_taken = np.zeros(len(info.faces), bool)
    for c in candidates:
        faces_taken[c.faces] = True
    sel = (region[info.faces].sum(1) >= 2) & ~faces_taken
    faces = np.nonzero(sel)[0]
    if len(faces):
        adj, keep = _face_graph(mesh, sel)
        adj = adj[keep]
        remap = -np.ones(len(sel), np.int64)
        remap[faces] = np.arange(len(faces))
        fg = sparse.coo_matrix(
            (np.ones(len(adj)), (remap[adj[:, 0]], remap[adj[:, 1]])), shape=(len(faces), len(faces))
        )
        _, fcomp = sparse.csgraph.connected_components(fg, directed=False)
        faces = faces[fcomp == np.bincount(fcomp).argmax()]
    verts = np.unique(info.faces[faces]) if len(faces) else np.zeros(0, np.int64)
    extent = float(np.ptp(v[verts], axis=0).max()) if len(verts) else 0.0
    detail.update(faces=int(len(faces)), extent_m=extent)
    if len(faces) < cfg.min_candidate_faces or extent < cfg.min_candidate_size:
        detail["failed"] = (
            f"what grows from it above the table is too small ({len(faces)} faces, {extent * 100:.1f} cm; "
            f"segment.min_candidate_faces {cfg.min_candidate_faces}, min_candidate_size "
            f"{cfg.min_candidate_size * 100:.1f} cm)"
        )
        return None, detail
    detail["reached_radius"] = bool(d[verts].max() > 0.95 * cfg.point_grow_radius)
    areas = np.asarray(mesh.area_faces)[faces]
    centroid = (mesh.triangles_center[faces] * areas[:, None]).sum(0) / max(areas.sum(), 1e-12)
    pts = v[verts]
    best_view = -1
    if renders:
        mine = np.zeros(len(info.faces) + 1, bool)
        mine[faces + 1] = True
        best_view = int(np.argmax([mine[r.face.ravel() + 1].sum() for r in renders]))
    cand = Candidate(
        -1, "grown", faces, verts, centroid, np.stack([pts.min(0), pts.max(0)]), float(areas.sum()), best_view
    )
    return cand, detail


def add_floor(cand: Candidate, info: MeshInfo, candidates: list[Candidate], cfg: SegmentConfig) -> int:
    """Extend ``cand`` in place by its floor; returns how many faces were added.

    For a candidate a click names by its footprint (a basket clicked in its middle,
    :func:`pwtf.segment.naming.nearest_candidate`): its floor was taken for table where the TSDF
    joined it to the table through a gap at a wall's foot (the local table surface was fitted onto
    it), so the candidate is its walls. The floor: the faces inside the convex hull of its vertices
    in the table plane standing more than ``min_height`` above the fitted plane itself, in no
    other candidate, face-connected to it."""
    from scipy.spatial import Delaunay, QhullError

    mesh = info.mesh
    plane = info.table.plane
    v = np.asarray(mesh.vertices)
    e1, e2 = plane.basis()
    pts = v[cand.vertices]
    try:
        tri = Delaunay(np.stack([pts @ e1, pts @ e2], 1))
    except (QhullError, ValueError):
        return 0
    centres = mesh.triangles_center
    inside = tri.find_simplex(np.stack([centres @ e1, centres @ e2], 1)) >= 0
    taken = np.zeros(len(info.faces), bool)
    for c in candidates:
        taken[c.faces] = True
    floor = inside & ~taken & (plane.height(v)[info.faces].min(1) > info.min_height)
    if not floor.any():
        return 0
    mine = floor.copy()
    mine[cand.faces] = True
    adj, keep = _face_graph(mesh, mine)
    adj = adj[keep]
    idx = np.nonzero(mine)[0]
    remap = -np.ones(len(mine), np.int64)
    remap[idx] = np.arange(len(idx))
    g = sparse.coo_matrix(
        (np.ones(len(adj)), (remap[adj[:, 0]], remap[adj[:, 1]])), shape=(len(idx), len(idx))
    )
    _, comp = sparse.csgraph.connected_components(g, directed=False)
    joined = np.isin(comp, np.unique(comp[remap[cand.faces]]))
    added = idx[joined & floor[idx]]
    if len(added):
        faces = np.union1d(cand.faces, added)
        verts = np.unique(info.faces[faces])
        areas = np.asarray(mesh.area_faces)[faces]
        cand.faces, cand.vertices = faces, verts
        cand.centroid = (centres[faces] * areas[:, None]).sum(0) / max(areas.sum(), 1e-12)
        cand.bounds = np.stack([v[verts].min(0), v[verts].max(0)])
        cand.area = float(areas.sum())
    return int(len(added))
