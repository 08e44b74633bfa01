"""The segment stage: scene mesh + instruction -> named object meshes and a patched background.

:func:`segment` does the work in memory (the twin stage calls it too); :func:`main` reads the
inputs, runs it and writes ``out_dir`` atomically:

* ``objects.json`` — the table plane, every candidate, the named objects (name, role, candidate,
  mesh file, how it was named) and the labels file;
* ``labels.npz`` — per-vertex and per-face labels of the scene mesh (0 background, k object k);
* ``objects/<name>.ply`` — each object's part of the scene mesh (open: the table side is unseen);
* ``background.ply`` — the rest, with a table-plane patch filling the never-seen table under each
  object;
* ``segmentation.png`` — the scene mesh coloured per object from a few orbit views;
* ``metrics.json`` — counts and timings (plus accuracy against ground truth when given).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from pwtf import schemas
from pwtf.io import StageError, atomic_path, write_json
from pwtf.segment import naming, proposals
from pwtf.segment.config import SegmentConfig
from pwtf.segment.plane import Plane, fit_plane
from pwtf.segment.proposals import Candidate, MeshInfo, split_candidate
from pwtf.segment.render import MeshRenderer, Render, orbit_views

STAGE = "segment"
PALETTE = np.array(
    [
        [230, 25, 75],
        [60, 180, 75],
        [0, 130, 200],
        [245, 130, 48],
        [145, 30, 180],
        [70, 240, 240],
        [240, 50, 230],
        [210, 245, 60],
        [250, 190, 212],
        [0, 128, 128],
    ],
    np.uint8,
)


@dataclass
class Segmentation:
    mesh: trimesh.Trimesh
    plane: Plane
    candidates: list[Candidate]
    objects: list[Candidate]
    """The named candidates, in the order of the names (movable first, then targets)."""
    face_labels: np.ndarray
    """(F,) 0 = background, k = objects[k-1]."""
    vertex_labels: np.ndarray
    renders: list[Render] = field(default_factory=list)
    naming: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)

    def object_mesh(self, k: int) -> trimesh.Trimesh:
        """Object ``k`` (0-based) as a submesh of the scene mesh."""
        return self.mesh.submesh([np.nonzero(self.face_labels == k + 1)[0]], append=True)

    def background_mesh(self, cfg: SegmentConfig, patch: bool = True) -> trimesh.Trimesh:
        bg = self.mesh.submesh([np.nonzero(self.face_labels == 0)[0]], append=True)
        if not patch or not self.objects:
            return bg
        patches = [
            table_patch(self.mesh, self.plane, self.object_mesh(k).vertices, bg, cfg)
            for k in range(len(self.objects))
            if self.objects[k].kind != "color"  # a spill hides no table
        ]
        return trimesh.util.concatenate([bg] + [p for p in patches if p is not None])


def load_mesh(path) -> trimesh.Trimesh:
    path = Path(path)
    if not path.is_file():
        raise StageError(STAGE, "the scene mesh is missing", path, "run the mesh stage first")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # noqa: BLE001
        raise StageError(
            STAGE, f"the scene mesh cannot be read: {exc}", path, "re-run the mesh stage"
        ) from exc
    check_mesh(mesh, path)
    return mesh


def check_mesh(mesh, path=None) -> None:
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise StageError(
            STAGE,
            "the scene mesh is empty (no triangles)",
            path,
            "re-run the mesh stage; check its workspace box, depth truncation and input depth",
        )


def table_patch(
    mesh: trimesh.Trimesh,
    plane: Plane,
    obj_vertices: np.ndarray,
    background: trimesh.Trimesh,
    cfg: SegmentConfig,
) -> trimesh.Trimesh | None:
    """A flat grid on the table plane over an object's footprint (grown by ``patch_margin``),
    coloured like the table around it: the table there was never seen."""
    from matplotlib.path import Path as MPath
    from scipy.spatial import ConvexHull, Delaunay, QhullError

    if len(obj_vertices) < 3:
        return None
    e1, e2 = plane.basis()
    origin = -plane.offset * plane.normal
    xy = np.stack([(obj_vertices - origin) @ e1, (obj_vertices - origin) @ e2], 1)
    try:
        hull = xy[ConvexHull(xy).vertices]
    except QhullError:
        return None
    c = hull.mean(0)
    d = hull - c
    hull = hull + cfg.patch_margin * d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    lo, hi = hull.min(0), hull.max(0)
    gx, gy = np.meshgrid(
        np.arange(lo[0], hi[0], cfg.patch_spacing), np.arange(lo[1], hi[1], cfg.patch_spacing)
    )
    grid = np.stack([gx.ravel(), gy.ravel()], 1)
    poly = MPath(hull)
    pts2 = np.concatenate([hull, grid[poly.contains_points(grid)]])
    try:
        tri = Delaunay(pts2).simplices
    except QhullError:
        return None
    tri = tri[poly.contains_points(pts2[tri].mean(1), radius=1e-9)]
    verts = origin + pts2[:, :1] * e1 + pts2[:, 1:] * e2
    # The table's colour in a ring around the footprint.
    colors = getattr(background.visual, "vertex_colors", None)
    rgb = np.array([200, 200, 200], np.uint8)
    if colors is not None and len(background.vertices):
        bv = background.vertices
        bxy = np.stack([(bv - origin) @ e1, (bv - origin) @ e2], 1)
        near = (np.abs(plane.height(bv)) < 0.004) & (
            np.linalg.norm(bxy - c, axis=1) < np.linalg.norm(d, axis=1).max() + 0.04
        )
        near &= ~poly.contains_points(bxy)
        if near.sum() > 10:
            rgb = np.median(np.asarray(colors)[near, :3], 0).astype(np.uint8)
    vc = np.tile(np.append(rgb, 255).astype(np.uint8), (len(verts), 1))
    # Orient the triangles up.
    n = np.cross(verts[tri[:, 1]] - verts[tri[:, 0]], verts[tri[:, 2]] - verts[tri[:, 0]])
    flip = n @ plane.normal < 0
    tri[flip] = tri[flip][:, ::-1]
    return trimesh.Trimesh(verts, tri, vertex_colors=vc, process=False)


def orbit_for(mesh: trimesh.Trimesh, plane: Plane, cfg: SegmentConfig):
    h = plane.height(mesh.vertices)
    above = mesh.vertices[h > cfg.min_height]
    pts = above if len(above) >= 10 else mesh.vertices
    lo, hi = pts.min(0), pts.max(0)
    centre = (lo + hi) / 2
    centre = centre - plane.height(centre[None])[0] * plane.normal  # on the table
    radius = max(cfg.min_radius, cfg.radius_factor * float(np.linalg.norm(hi[:2] - lo[:2]) / 2))
    return orbit_views(centre, radius, cfg.views, cfg.elevations_deg, cfg.width, cfg.height, cfg.fov_deg)


def front_image(renderer: MeshRenderer, renders: list[Render], cameras, cfg: SegmentConfig) -> np.ndarray:
    """What the critic sees to name objects: the first keyframe's pose if known, else orbit view 1."""
    if cameras is not None:
        from pwtf.segment.render import View

        K = np.asarray(cameras.K, float)
        s = cfg.width / cameras.width
        Ks = K.copy()
        Ks[:2] *= s
        Ks[:2, 2] = K[:2, 2] * s
        h = int(round(cameras.height * s))
        return renderer.render(View(Ks, np.asarray(cameras.frames[0].c2w, float), cfg.width, h)).rgb
    return renders[min(1, len(renders) - 1)].rgb


def default_proposers(cfg: SegmentConfig) -> list[proposals.MaskProposer]:
    """Geometry above the table. Flat colour regions (``cfg.color_regions``) come from the mesh's
    vertex colours (:func:`proposals.color_regions`), not from per-view masks:
    :func:`proposals.color_masks` remains a proposer one can pass."""
    return [proposals.geometry_masks]


def find_candidates(
    mesh: trimesh.Trimesh,
    cfg: SegmentConfig,
    path=None,
    proposers: list[proposals.MaskProposer] | None = None,
):
    """Table plane, object candidates (unnamed), the orbit renders, the renderer, timings and the
    :class:`~pwtf.segment.proposals.MeshInfo` (heights over the table).

    ``proposers`` make the 2-D masks of each view (default :func:`default_proposers`); a 2-D
    segmenter (SAM2-like) is one more proposer whose masks have kind ``'object'``."""
    proposers = default_proposers(cfg) if proposers is None else proposers
    t = {}
    t0 = time.perf_counter()
    plane = fit_plane(
        mesh.vertices, cfg.ransac_iterations, cfg.ransac_threshold, cfg.max_tilt_deg, cfg.seed, path
    )
    info = MeshInfo(mesh, plane, cfg)
    t["plane_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    renderer = MeshRenderer(mesh)
    views = orbit_for(mesh, plane, cfg)
    renders = [renderer.render(v) for v in views]
    t["render_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    masks = []
    for i, r in enumerate(renders):
        masks.append([m for propose in proposers for m in propose(r, info, cfg, i)])
    tracks = proposals.track_masks(masks, len(mesh.faces), cfg, info)
    kinds = [tr.kind for tr in tracks]
    vlabels = proposals.vote(renders, tracks, info, cfg)
    vlabels = proposals.grow_labels(vlabels, info, cfg)
    flabels = proposals.clean_labels(proposals.face_labels(vlabels, info), info, kinds, cfg)
    if cfg.color_regions:
        flabels, kinds = proposals.color_regions(flabels, kinds, info, cfg)
    candidates = proposals.candidates_from_labels(flabels, info, kinds, renders, cfg)
    t["proposals_s"] = time.perf_counter() - t0
    return plane, candidates, renders, renderer, t, info


def segment(
    mesh: trimesh.Trimesh,
    instruction: str,
    critic,
    cfg: SegmentConfig | None = None,
    cameras: schemas.Cameras | None = None,
    path=None,
    proposers: list[proposals.MaskProposer] | None = None,
) -> Segmentation:
    """Find, label and name the task's objects in ``mesh`` (see the module docstring of
    :mod:`pwtf.segment.proposals` for the steps; ``proposers`` as in :func:`find_candidates`)."""
    cfg = cfg or SegmentConfig()
    try:
        cfg.validate()
    except ValueError as exc:
        raise StageError(STAGE, str(exc), None, "fix the segment config") from exc
    check_mesh(mesh, path)
    plane, candidates, renders, renderer, t, info = find_candidates(mesh, cfg, path, proposers)
    t0 = time.perf_counter()
    movable, targets = naming.object_names(
        instruction, critic, front_image(renderer, renders, cameras, cfg), cfg
    )
    if not movable and not targets:
        if not cfg.allow_no_objects:
            raise StageError(
                STAGE,
                "no objects to segment: the critic named none",
                path,
                "set segment.movable, or check the critic's answer to list_movable_objects",
            )
        warnings.warn("segment: no objects named; the whole mesh stays background", stacklevel=2)
    points = {k: np.asarray(v, float) for k, v in cfg.points.items()}
    for name, px in cfg.pixels.items():
        points[name] = naming.keyframe_point(px, cameras, renderer, name, path)
    names = [(n, "movable") for n in movable] + [(n, "target") for n in targets]
    grown, not_grown = grow_unmatched([n for n, _ in names], candidates, points, info, renders, cfg)
    if cfg.split_touching:
        candidates = split_shared(candidates, [n for n, _ in names], points, mesh, cfg)
    how = naming.assign_names(
        names,
        candidates,
        renders,
        mesh.vertices,
        critic,
        cfg,
        points,
        path,
        notes={n: d["failed"] for n, d in not_grown.items()},
    )
    for name, g in grown.items():
        if name in how and how[name].get("how") == "point":
            how[name][g["how"]] = g["detail"]
    t["naming_s"] = time.perf_counter() - t0
    objects = [candidates[how[n]["candidate"]] for n, _ in names]
    out_f = np.zeros(len(mesh.faces), np.int64)
    for k, c in enumerate(objects):
        out_f[c.faces] = k + 1
    out_v = np.zeros(len(mesh.vertices), np.int64)
    for k, c in enumerate(objects):
        out_v[c.vertices] = k + 1
    return Segmentation(mesh, plane, candidates, objects, out_f, out_v, renders, how, t)


def grow_unmatched(
    names: list[str],
    candidates: list[Candidate],
    points: dict,
    info: MeshInfo,
    renders: list[Render],
    cfg: SegmentConfig,
) -> tuple[dict[str, dict], dict[str, dict]]:
    """For each of ``names`` with a point / click, when ``cfg.point_grow``:

    * no candidate names it within ``point_max_distance`` (:func:`naming.nearest_candidate`):
      grow one from it (:func:`proposals.grow_from_point`) and append it to ``candidates``;
    * a candidate names it by its footprint (no vertex within ``naming.NEAR_VERTEX``, the click
      inside it) and none of it lies over the click (:func:`open_over`: a basket clicked in its
      middle, not a drum or a power strip clicked at its centre): extend it by its floor
      (:func:`proposals.add_floor`).

    ``candidates`` change in place. Returns (name -> {candidate, how: 'grown' | 'enclosed',
    detail}, name -> why nothing was grown)."""
    grown: dict[str, dict] = {}
    not_grown: dict[str, dict] = {}
    if not cfg.point_grow:
        return grown, not_grown
    v = info.mesh.vertices
    for name in names:
        if name not in points:
            continue
        p = np.asarray(points[name], float)
        idx, dist = naming.nearest_candidate(p, candidates, v)
        if idx >= 0 and dist <= cfg.point_max_distance:
            cand = candidates[idx]
            vertex = float(np.linalg.norm(v[cand.vertices] - p, axis=1).min())
            if dist == 0.0 and vertex > naming.NEAR_VERTEX and open_over(p, v[cand.vertices]):
                # Named by its footprint, and nothing of it over the click: an open container.
                n = proposals.add_floor(cand, info, candidates, cfg)
                detail = {"from": "footprint", "nearest_vertex_m": vertex, "floor_faces": n}
                grown[name] = {"candidate": idx, "how": "enclosed", "detail": detail}
                if n:
                    warnings.warn(
                        f"segment: the click of '{name}' lies inside candidate {idx}, {vertex * 100:.1f} cm "
                        f"from its nearest vertex; its floor added ({n} faces)",
                        stacklevel=2,
                    )
            continue
        nearest = f" (nearest {dist * 100:.1f} cm)" if idx >= 0 else ""
        cand, detail = proposals.grow_from_point(p, info, candidates, renders, cfg)
        detail["nearest_candidate_m"] = float(dist) if idx >= 0 else None
        if cand is None:
            not_grown[name] = detail
            continue
        cand.index = len(candidates)
        candidates.append(cand)
        grown[name] = {"candidate": cand.index, "how": "grown", "detail": detail}
        warnings.warn(
            f"segment: no candidate near the click of '{name}'{nearest}; grew one from it "
            f"({detail['faces']} faces, {detail['extent_m'] * 100:.1f} cm)",
            stacklevel=2,
        )
    return grown, not_grown


def open_over(point, vertices: np.ndarray, radius: float = 0.01) -> bool:
    """Whether no vertex lies higher than ``point`` within ``radius`` of it in the table plane
    (table frame, z up): the click is in an open container, not inside a solid object's top."""
    p = np.asarray(point, float)
    near = np.linalg.norm(vertices[:, :2] - p[:2], axis=1) < radius
    return not bool((vertices[near, 2] > p[2]).any())


def split_shared(
    candidates: list[Candidate], names: list[str], points: dict, mesh: trimesh.Trimesh, cfg: SegmentConfig
) -> list[Candidate]:
    """Candidates with each one that is nearest the clicks of two or more ``names`` (within
    ``point_max_distance``) split between them (:func:`proposals.split_candidate`); the parts
    replace it, renumbered. One that cannot be split stays (naming then says both matched it)."""
    claims: dict[int, list[str]] = {}
    for name in names:
        if name in points:
            idx, dist = naming.nearest_candidate(points[name], candidates, mesh.vertices)
            if idx >= 0 and dist <= cfg.point_max_distance:
                claims.setdefault(idx, []).append(name)
    shared = {i: ns for i, ns in claims.items() if len(ns) > 1}
    if not shared:
        return candidates
    out = []
    for c in candidates:
        parts = (
            split_candidate(c, [points[n] for n in shared[c.index]], mesh, cfg) if c.index in shared else None
        )
        if parts:
            warnings.warn(
                f"segment: candidate {c.index} split between {', '.join(shared[c.index])} (touching objects)",
                stacklevel=2,
            )
        out.extend(parts or [c])
    for i, c in enumerate(out):
        c.index = i
    return out


def picture(seg: Segmentation, count: int = 3) -> np.ndarray:
    """Orbit renders side by side, pixels of object k tinted with palette colour k."""
    if not seg.renders:
        return np.zeros((8, 8, 3), np.uint8)
    idx = np.linspace(0, len(seg.renders), count, endpoint=False).astype(int)
    tiles = []
    lab = np.append(seg.face_labels, 0)  # face -1 -> background
    for i in idx:
        r = seg.renders[i]
        k = lab[r.face]
        img = r.rgb.astype(float)
        sel = k > 0
        img[sel] = 0.45 * img[sel] + 0.55 * PALETTE[(k[sel] - 1) % len(PALETTE)]
        tiles.append(img.astype(np.uint8))
    return np.concatenate(tiles, 1)


def write_segmentation(
    seg: Segmentation, out_dir, cfg: SegmentConfig, extra_metrics: dict | None = None
) -> Path:
    """Write the stage outputs (see the module docstring) into ``out_dir`` atomically."""
    from PIL import Image

    out_dir = Path(out_dir)
    with atomic_path(out_dir, STAGE) as tmp:
        (tmp / "objects").mkdir(parents=True)
        objs = []
        for k, c in enumerate(seg.objects):
            seg.object_mesh(k).export(tmp / "objects" / f"{naming.slug(c.name)}.ply")
            objs.append(
                {
                    "name": c.name,
                    "role": c.role,
                    "candidate": c.index,
                    "label": k + 1,
                    "mesh": f"objects/{naming.slug(c.name)}.ply",
                    "naming": seg.naming.get(c.name, {}),
                    **{k2: v for k2, v in c.summary().items() if k2 not in ("name", "role", "index")},
                }
            )
        seg.background_mesh(cfg).export(tmp / "background.ply")
        np.savez_compressed(
            tmp / "labels.npz",
            vertex=seg.vertex_labels.astype(np.int32),
            face=seg.face_labels.astype(np.int32),
        )
        Image.fromarray(picture(seg, cfg.preview_views)).save(tmp / "segmentation.png")
        write_json(
            tmp / "objects.json",
            {
                "schema": "pwtf.objects",
                "version": 1,
                "plane": seg.plane.to_dict(),
                "labels": "labels.npz",
                "background": "background.ply",
                "objects": objs,
                "candidates": [c.summary() for c in seg.candidates],
            },
            STAGE,
        )
        metrics = {
            "objects": len(seg.objects),
            "candidates": len(seg.candidates),
            "timings_s": seg.timings,
            **(extra_metrics or {}),
        }
        write_json(tmp / "metrics.json", metrics, STAGE)
    return out_dir / "objects.json"


def load_segmentation(objects_json, mesh: trimesh.Trimesh | None = None) -> Segmentation:
    """Read what :func:`write_segmentation` wrote (with the scene mesh it was made from; None
    reads nothing else and needs the mesh later) back into a :class:`Segmentation` (no renders)."""
    from pwtf.io import read_json

    objects_json = Path(objects_json)
    data = read_json(objects_json, STAGE)
    if not isinstance(data, dict) or data.get("schema") != "pwtf.objects" or data.get("version") != 1:
        raise StageError(STAGE, "not a pwtf.objects version 1 file", objects_json, "re-run the segment stage")
    labels_path = objects_json.parent / data["labels"]
    if not labels_path.is_file():
        raise StageError(STAGE, "the labels file is missing", labels_path, "re-run the segment stage")
    labels = np.load(labels_path)
    face, vertex = labels["face"].astype(np.int64), labels["vertex"].astype(np.int64)
    if mesh is not None and (len(face) != len(mesh.faces) or len(vertex) != len(mesh.vertices)):
        raise StageError(
            STAGE,
            f"labels are for a mesh with {len(vertex)} vertices / {len(face)} faces, the "
            f"scene mesh has {len(mesh.vertices)} / {len(mesh.faces)}",
            labels_path,
            "re-run the segment stage on the current scene mesh",
        )
    pl = data["plane"]
    plane = Plane(np.asarray(pl["normal"], float), float(pl["offset"]), int(pl.get("inliers", 0)))
    objects = []
    for k, o in enumerate(data["objects"]):
        faces = np.nonzero(face == k + 1)[0]
        verts = np.nonzero(vertex == k + 1)[0]
        objects.append(
            Candidate(
                int(o["candidate"]),
                o.get("kind", "geometry"),
                faces,
                verts,
                np.asarray(o["centroid"], float),
                np.asarray(o["bounds"], float),
                float(o["area_m2"]),
                int(o.get("best_view", -1)),
                o["name"],
                o["role"],
            )
        )
    naming_ = {o["name"]: o.get("naming", {}) for o in data["objects"]}
    return Segmentation(mesh, plane, objects, objects, face, vertex, [], naming_, {})


def main(
    scene_mesh_ply,
    cameras_json,
    instruction: str,
    critic,
    out_dir,
    cfg: SegmentConfig | None = None,
    ground_truth_world=None,
) -> Path:
    """Segment ``scene_mesh_ply`` for ``instruction``; write ``out_dir`` (see module docstring).

    ``ground_truth_world``: a synthetic world.json, read **only** for metrics.json."""
    cfg = cfg or SegmentConfig()
    mesh = load_mesh(scene_mesh_ply)
    cams = schemas.load(cameras_json, schemas.Cameras, stage=STAGE) if cameras_json else None
    seg = segment(mesh, instruction, critic, cfg, cams, path=scene_mesh_ply)
    extra = None
    if ground_truth_world is not None:
        from pwtf.segment.metrics import segment_metrics

        extra = {"ground_truth": segment_metrics(seg, ground_truth_world)}
    return write_segmentation(seg, out_dir, cfg, extra)
